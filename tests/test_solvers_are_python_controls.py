"""The continuous LQR/Kalman gains and the ZOH are scipy's calls written out as python-control makes them
(control/designs.py, control/lti.py): equal to python-control's bit for bit, so that leaving python-control off
the study's import path changed no number."""

from __future__ import annotations

import subprocess
import sys

import control
import numpy as np

from smartbeam.control import designs as D
from smartbeam.control import lti


def test_lqr_and_kalman_equal_python_controls(model):
    bm, cfg = model
    ss = bm.ss
    n = 0
    for sc in cfg.designs:
        for name, c in D.design_scenario(ss, cfg.designs[sc], cfg).items():
            if "P" in getattr(c, "weights", {}):
                K0, P0, _ = control.lqr(ss.A, ss.B_phi, c.weights["Q"], np.array([[c.weights["R"]]]), method="scipy")
                np.testing.assert_array_equal(np.asarray(K0), c.K, err_msg=f"{sc} {name}")
                np.testing.assert_array_equal(np.asarray(P0), c.weights["P"], err_msg=f"{sc} {name}")
                n += 1
    assert n >= 4
    W = cfg.plant_noise * (ss.B_u @ ss.B_u.T)
    W = 0.5 * (W + W.T)
    L0, M0, _ = control.lqe(ss.A, np.eye(ss.n_states), ss.C[0:1], W, np.array([[cfg.sensor_noise]]), method="scipy")
    L1, M1 = D.kalman(ss, cfg.plant_noise, cfg.sensor_noise)
    np.testing.assert_array_equal(np.asarray(L0), L1)
    np.testing.assert_array_equal(np.asarray(M0), M1)


def test_zoh_equals_python_controls_sample_system():
    rng = np.random.default_rng(20261217)
    for _ in range(40):
        n, m = int(rng.integers(1, 9)), int(rng.integers(1, 3))
        A, B = rng.normal(size=(n, n)), rng.normal(size=(n, m))
        dt = float(10 ** rng.uniform(-5, -2))
        d = control.sample_system(control.ss(A, B, np.zeros((1, n)), np.zeros((1, m))), dt, method="zoh")
        P, G = lti.zoh(A, B, dt)
        np.testing.assert_array_equal(np.asarray(d.A), P)
        np.testing.assert_array_equal(np.asarray(d.B), G)


def test_the_discrete_set_does_not_import_python_control():
    code = ("import sys; import smartbeam; from smartbeam.control.studyconfig import study_config; "
            "bm = smartbeam.build(); cfg = study_config(bm.case); "
            "from smartbeam.control.designs import design_scenario; design_scenario(bm.ss, cfg.designs['initial'], cfg); "
            "print('control' in sys.modules, 'scipy.signal' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["False", "False"], p.stdout
