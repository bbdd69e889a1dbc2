"""The report's fast simulators against the reference loops they replace (issue 17).

* simulate_linear of an unforced record (50-step lifted blocks) against the per-step ZOH recursion;
* simulate_switched's compiled sign law (the firmware switches, a lifted recursion computes the outputs) against
  its numpy step loop: identical voltages, outputs within 1e-12 of the largest value;
* lifted_response against a per-step loop with inputs that change every step;
* h1_estimate (numpy FFT of all segments at once) against scipy.signal.csd / welch summed record by record;
* the real beam's sign_law_records (firmware) and initial_response (lifted) against the numpy step loops.

Tolerances: float64 rounding of recursions that differ only in how the products are associated; the bound
N eps max_k ||Phi^k|| of tests/test_simulate.py is ~1e-9 for these records, the observed differences are
~1e-14, so 1e-12 of the record's largest value is a bound with margin that a wrong block or index still
breaks by orders of magnitude.  The voltages of the sign law are +-A or 0: one switching instant wrong would
differ by 2A, so they are compared exactly.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig

from smartbeam.control.lti import zoh
from smartbeam.control.metrics import h1_estimate
from smartbeam.control.noise import held_force
from smartbeam.control.simulate import lifted_response, simulate_linear, simulate_switched
from smartbeam.studies.study import design_scenario, initial_field, loops_of

REL = 1e-12


def _rel(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b))


@pytest.fixture(scope="module")
def loops(model):
    bm, cfg = model
    x0, _, _ = initial_field(bm, cfg)
    return {sc: loops_of(bm.ss, design_scenario(bm.ss, cfg.designs[sc], cfg), cfg)
            for sc in ("initial", "white-noise")}, x0


@pytest.mark.parametrize("name", ["open", "CGVF", "LQG-y", "LQR-x"])
def test_unforced_record_in_blocks_equals_the_step_recursion(model, loops, name):
    bm, cfg = model
    ls, x0 = loops
    loop = ls["initial"][name]
    xs = np.concatenate([x0, np.zeros(loop.A.shape[0] - x0.size)])
    N = 3037                                # not a multiple of the block: the padded tail is cut
    rec = simulate_linear(loop, cfg.dt, N, x0=xs)
    Phi, _ = zoh(loop.A, loop.B_F, cfg.dt)
    x, Y = xs.copy(), np.empty((N, 3))
    for k in range(N):
        Y[k] = loop.C_out @ x
        x = Phi @ x
    assert rec.tip.shape == (1, N)
    assert _rel(rec.tip[0], Y[:, 0]) <= REL
    if name != "open":
        assert _rel(rec.voltage[0], Y[:, 1]) <= REL


@pytest.mark.parametrize("scenario", ["initial", "white-noise"])
def test_compiled_sign_law_equals_the_numpy_loop(model, loops, scenario):
    pytest.importorskip("smartbeam._firmware")
    bm, cfg = model
    ls, x0 = loops
    loop = ls[scenario]["CAVF"]
    F = np.stack([held_force(40 + s, 6000, cfg.hold_steps, 0.02) for s in range(3)])
    for kw in (dict(x0=x0), dict(force=F)):
        fast = simulate_switched(loop, cfg.dt, 6000, compiled=True, **kw)
        ref = simulate_switched(loop, cfg.dt, 6000, compiled=False, **kw)
        np.testing.assert_array_equal(fast.voltage, ref.voltage)
        assert np.any(ref.voltage != 0.0)
        assert _rel(fast.tip, ref.tip) <= REL and _rel(fast.sensor, ref.sensor) <= REL


def test_lifted_response_with_inputs_changing_every_step():
    rng = np.random.default_rng(5)
    n, m, p, S, N = 6, 2, 3, 2, 523
    A = rng.standard_normal((n, n))
    Phi = 0.9 * A / np.max(np.abs(np.linalg.eigvals(A)))   # stable
    Gam, C = rng.standard_normal((n, m)), rng.standard_normal((p, n))
    x0, W = rng.standard_normal((n, S)), rng.standard_normal((S, N, m))
    Y = lifted_response(Phi, Gam, C, x0, W, block=50)
    ref = np.empty((S, N, p))
    for s in range(S):
        x = x0[:, s].copy()
        for k in range(N):
            ref[s, k] = C @ x
            x = Phi @ x + Gam @ W[s, k]
    assert _rel(Y, ref) <= REL


@pytest.mark.parametrize("nperseg, window, noverlap", [(4000, "boxcar", 0), (1024, "hann", None), (1500, "hann", 700)])
def test_h1_estimate_equals_scipy_summed_over_records(nperseg, window, noverlap):
    F = np.stack([held_force(3 + s, 4000, 10, 1.0) for s in range(4)])
    X = np.cumsum(F, axis=1) * 1e-4 + 0.01 * np.roll(F, 3, axis=1)
    fs = 1e4
    Pxy = Pxx = 0.0
    for a, b in zip(F, X):
        f, pxy = sig.csd(a, b, fs=fs, window=window, nperseg=nperseg, noverlap=noverlap, detrend=False)
        _, pxx = sig.welch(a, fs=fs, window=window, nperseg=nperseg, noverlap=noverlap, detrend=False)
        Pxy, Pxx = Pxy + pxy, Pxx + pxx
    f2, H, _ = h1_estimate(F, X, 1e-4, nperseg, window, noverlap)
    np.testing.assert_allclose(f2, f, rtol=1e-15)
    sel = f < 900.0   # below the held force's first zero (1 kHz), where scipy's Pxx is rounding noise
    assert np.max(np.abs(H[sel] - Pxy[sel] / Pxx[sel]) / np.abs(Pxy[sel] / Pxx[sel])) <= 1e-11


def test_real_beam_records_equal_the_numpy_step_loop(shipped):
    pytest.importorskip("smartbeam._firmware")
    from smartbeam.ids import LAW_LINEAR
    from smartbeam.studies import realbeam as rb

    ds = shipped
    F = np.stack([held_force(7_000_003 + s, 3000, ds.noise_hold_steps, ds.noise_std_n) for s in range(2)])
    for cid in ("cavf_initial", "cavf_white_noise", "lqg_x_white_noise", "cgvf_initial"):
        c = ds.controllers[cid]
        for plant, x0 in ((ds.design, ds.x0_design), (ds.truth, ds.x0_truth)):
            a = rb.sign_law_records(plant, c, 3000, x0=x0, f0=ds.initial_force_n)
            b = rb.sign_law_records_python(plant, c, 3000, x0=x0, f0=ds.initial_force_n)
            a2, b2 = rb.sign_law_records(plant, c, 3000, force=F), rb.sign_law_records_python(plant, c, 3000, force=F)
            for (ta, ua), (tb, ub) in ((a, b), (a2, b2)):
                assert _rel(ta, tb) <= REL
                if c.law == LAW_LINEAR:
                    assert _rel(ua, ub) <= REL
                else:
                    np.testing.assert_array_equal(ua, ub)
    c = ds.controllers["cgvf_initial"]       # unsaturated over this record: the linear loop's response
    tip, u = rb.initial_response(ds.truth, c, ds.x0_truth, ds.initial_force_n, 3000)
    tb, ub = rb.sign_law_records_python(ds.truth, c, 3000, x0=ds.x0_truth, f0=ds.initial_force_n)
    assert np.max(np.abs(ub)) < c.u_max_v
    assert _rel(tip, tb[0]) <= REL and _rel(u, ub[0]) <= REL
