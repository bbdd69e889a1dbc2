"""python-control interop (smartbeam.interop and the to_control() methods) against the package's own numbers.

Every discrete controller closed with the discrete plants in python-control must reproduce the package's
simulation of the firmware loop (smartbeam.discrete.reference, the reference the C++ firmware is tested against)
and its stability verdicts; the continuous model and designs must give the study's closed-loop poles.

Tolerances, each with its reason:
* records (python-control against the reference loop): 1e-9 of the record's largest value.  Both are double
  precision on the same matrices; python-control multiplies the dense interleaved A (and the folded LTI form
  of the controller), the reference goes mode by mode with the contract's two products, so they differ by
  rounding only, amplified at most by the loop's own decay (observed 1e-14 on stable loops).
* poles: 1e-9 absolute on |z| <= 1 (eigenvalues of the same matrix built two ways; observed 4e-14).
* continuous poles: 1e-9 relative to the largest pole magnitude (~6e3 rad/s).
"""

from __future__ import annotations

import control
import numpy as np
import pytest

import smartbeam
from smartbeam.discrete.reference import run_loop, run_scenario
from smartbeam.ids import CONTROLLER_IDS, LAW_LINEAR
from smartbeam.analysis.loops import closed_loop
from smartbeam.control.metrics import settling_time, slowest_period_s
from smartbeam.control.noise import held_force

N = 2000  # 0.2 s at 10 kHz: long enough for CGVF's truth-plant divergence and CAVF's switching to show


# Its module fixtures are expensive: the whole file on one xdist worker (--dist loadgroup), so they are made once.
pytestmark = pytest.mark.xdist_group("test_interop")


@pytest.fixture(scope="module")
def bm():
    return smartbeam.build()


@pytest.fixture(scope="module")
def dset(bm):
    return smartbeam.discrete_set(bm)


def _x0(dset, plant, ctrl, initial: bool, z0_start: bool = False):
    """X0 of a python-control loop: the plant's state (the initial field or rest), then the inputs held before
    step 0 where the plant carries the static correction D (w_{-1} = [0, F_0] for the initial field), then the
    controller's state (Z0 y_0 for the LTI form's first sample, else 0)."""
    x = (dset.x0_truth if plant is dset.truth else dset.x0_design) if initial else np.zeros(plant.nx)
    f0 = dset.initial_force_n if initial else 0.0
    held = [0.0, f0] if plant.to_control().nstates > plant.nx else []
    y0 = float(plant.C[0] @ x + plant.D[0, 1] * f0)
    z = ctrl.z0 * y0 if z0_start else np.zeros(ctrl.nz)
    return np.concatenate([x, held, z])


def _poles_match(a, b):
    a, b = np.sort_complex(np.asarray(a)), np.sort_complex(np.asarray(b))
    return a.shape == b.shape and np.max(np.abs(a - b)) < 1e-9


def test_named_signals_and_sample_period(dset):
    pl = dset.truth.to_control()
    assert pl.dt == pytest.approx(1e-4) and pl.input_labels == ["phi_a", "F"]
    assert pl.output_labels == ["phi_s", "w_tip"] and pl.state_labels[:4] == ["eta1", "deta1", "eta2", "deta2"]
    # the compiled rig truth's 16 blocks (14 FE modes to 5 kHz, the electronics), then the inputs held over the
    # previous interval (the tip's static correction acts on the force's)
    assert pl.nstates == dset.truth.nx + 2 == 34 and pl.state_labels[-2:] == ["phi_a_prev", "F_prev"]
    for cid, c in dset.controllers.items():
        k = c.to_control()
        assert k.dt == pytest.approx(1e-4) and k.input_labels == ["phi_s"] and k.output_labels == ["phi_a"]
        assert k.name == cid and k.nstates == c.nz
        assert isinstance(k, control.StateSpace) == (c.law == LAW_LINEAR)


def test_lti_plant_is_the_package_plant(dset):
    """Three steps of the python-control plant are the reference plant's (x_{k+1} = Ad x + Bd u, the sample
    y_k = C x_k + D w_{k-1}), the initial field's held force included."""
    pl = dset.truth.to_control()
    x0 = dset.x0_truth
    ref = run_loop(dset.truth, None, 3, x0=x0, force=[0.1, 0.0, 0.2])  # open loop: u = 0, w_{-1} = 0
    X0 = np.concatenate([x0, np.zeros(pl.nstates - x0.size)])
    r = control.forced_response(pl, np.arange(3) * pl.dt, np.array([[0.0] * 3, [0.1, 0.0, 0.2]]), X0=X0)
    assert np.allclose(r.outputs[1], ref.tip, rtol=0, atol=1e-12 * np.max(np.abs(ref.tip)))
    # the sensor sample of the rig truth is a difference of large terms (the DC block's state holds the initial
    # field's static voltage, ~19 V, against a sample of ~1e-7 V): 1e-12 of the largest term
    big = np.max(np.abs(dset.truth.C[0] * x0))
    assert np.allclose(r.outputs[0], ref.sensor, rtol=0, atol=1e-12 * big)


@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_every_controller_closes_the_loop_as_the_firmware_reference(dset, cid):
    """The contract's whole step (nonlinear=True: window, law, saturation, Z0 start) closed with the truth
    plant in python-control, sample by sample against the package's loop (initial field)."""
    c = dset.controllers[cid]
    loop = smartbeam.closed_loop(dset.truth, c, nonlinear=True)
    T = np.arange(N) * c.ts_s
    r = control.input_output_response(loop, T, np.zeros(N), X0=_x0(dset, dset.truth, c, True))
    ref = run_scenario(dset, cid, "initial", N)
    tip, u = r.outputs[0], r.outputs[1]
    assert np.all(np.isfinite(ref.tip))
    assert np.max(np.abs(tip - ref.tip)) <= 1e-9 * np.max(np.abs(ref.tip))
    assert np.max(np.abs(u - ref.u)) <= 1e-9 * max(np.max(np.abs(ref.u)), 1.0)


@pytest.mark.parametrize("cid", [i for i in CONTROLLER_IDS if not i.startswith("cavf")])
def test_lti_controllers_give_the_package_poles_and_verdicts(dset, cid):
    """The LTI controller closed with each plant: the poles of margins.closed_loop, hence the same stability
    verdicts as the checks that codegen enforces (CGVF and LQG-y unstable with the truth plant)."""
    c = dset.controllers[cid]
    for plant, chk in zip((dset.design, dset.truth), dset.checks[cid]):
        loop = smartbeam.closed_loop(plant, c)
        assert isinstance(loop, control.StateSpace)
        p = control.poles(loop)
        assert _poles_match(p, np.linalg.eigvals(closed_loop(plant, c)[0]))
        assert (np.max(np.abs(p)) < 1.0) == chk.stable
        assert np.max(np.abs(p)) == pytest.approx(chk.max_radius, abs=1e-9)


@pytest.mark.parametrize("cid", ["lqg_x_initial", "lqg_x_white_noise", "cgvf_white_noise"])
def test_lti_loop_reproduces_the_reference_records(dset, cid):
    """Where the loop stays below the voltage limit, the LTI loop in python-control (forced_response, X0 with
    the controller's Z0 start) is the reference loop: initial field on the design plant, and white noise."""
    c = dset.controllers[cid]
    loop = smartbeam.closed_loop(dset.design, c)
    T = np.arange(N) * c.ts_s
    if cid.endswith("initial"):
        r = control.forced_response(loop, T, np.zeros(N), X0=_x0(dset, dset.design, c, True, z0_start=True))
        ref = run_scenario(dset, cid, "initial", N, plant="design")
    else:
        f = held_force(5, N, dset.noise_hold_steps, dset.noise_std_n)
        r = control.forced_response(loop, T, f)
        ref = run_loop(dset.design, c, N, force=f)
    assert np.max(np.abs(ref.u)) < c.u_max_v  # unsaturated: the LTI form applies
    assert np.max(np.abs(r.outputs[0] - ref.tip)) <= 1e-9 * np.max(np.abs(ref.tip))
    assert np.max(np.abs(r.outputs[1] - ref.u)) <= 1e-9 * np.max(np.abs(ref.u))


def test_lqg_x_settling_in_python_control_is_the_package_figure(bm):
    """The paper's LQG-x, initial field, design plant, 2 s: python-control's 5 % settling time is the package's
    (README, the firmware against the study: 0.304 s for the discrete loop on the design plant)."""
    dset = smartbeam.discrete_set(bm, controllers="lqg_x_initial", designs="paper")
    c = dset.controllers["lqg_x_initial"]
    n = 20000
    T = np.arange(n) * c.ts_s
    r = control.forced_response(smartbeam.closed_loop(dset.design, c), T, np.zeros(n),
                                X0=_x0(dset, dset.design, c, True))
    ref = run_scenario(dset, "lqg_x_initial", "initial", n, plant="design")
    quiet = slowest_period_s(dset.design.freq_hz * 2 * np.pi)
    ts_pc = settling_time(T, r.outputs[0], 0.05, quiet_s=quiet)
    assert ts_pc == settling_time(ref.t, ref.tip, 0.05, quiet_s=quiet)
    assert ts_pc == pytest.approx(0.304, abs=0.0015)


def test_lti_refused_for_the_sign_law(dset):
    with pytest.raises(ValueError, match="sign law"):
        dset.controllers["cavf_initial"].to_control(nonlinear=False)


def test_continuous_model_and_designs(bm):
    """The continuous plant's static tip compliance is the modal model's (README: 25.121 mm/N), and every
    continuous linear design closed with it in python-control has the study's closed-loop poles."""
    from smartbeam.control.closedloop import linear_loop
    from smartbeam.model.statics import modal_statics

    G = bm.ss.to_control()
    assert G.input_labels == ["phi_a", "F"] and G.output_labels == ["phi_s", "dphi_s", "w_tip"]
    dc = control.dcgain(G)
    assert dc[2, 1] == pytest.approx(modal_statics(bm.modal).tip_compliance, rel=1e-9)
    assert dc[2, 1] * 1e3 == pytest.approx(25.121, abs=5e-4)
    Gf = bm.ss.to_control(full_state=True)
    for scenario in ("initial", "white-noise"):
        for name, ctrl in smartbeam.design(bm, scenario).items():
            if name == "CAVF":
                continue
            K = ctrl.to_control()
            loop = control.interconnect([Gf, K], inplist=["F"], outlist=["w_tip", "phi_a"], check_unused=False)
            want = linear_loop(bm.ss, ctrl).eigenvalues()
            got = control.poles(loop)
            scale = np.max(np.abs(want))
            assert np.sort_complex(got).shape == want.shape
            assert np.max(np.abs(np.sort_complex(got) - np.sort_complex(want))) <= 1e-9 * scale, name


def test_closed_loop_refuses_mismatched_rates(bm):
    a = smartbeam.discrete_set(bm, controllers="lqg_x_initial")
    b = smartbeam.discrete_set(bm, rate_hz=20_000, controllers="lqg_x_initial")
    with pytest.raises(ValueError, match="20000 Hz"):
        smartbeam.closed_loop(a.truth, b.controllers["lqg_x_initial"])


def test_api_exports_and_module_entry():
    import subprocess
    import sys

    import ast
    import importlib
    import inspect

    exports = smartbeam._EXPORTS
    assert smartbeam.__all__ == ["__version__", *exports]
    # The names type checkers see (the TYPE_CHECKING imports of __init__) are the names exported at run time,
    # each from the module that defines it.
    tree = ast.parse(inspect.getsource(smartbeam))
    block = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    static = {a.name: imp.module for imp in block.body for a in imp.names}
    assert static == exports
    for name, mod in exports.items():
        value = getattr(smartbeam, name)
        assert value is getattr(importlib.import_module(f"smartbeam.{mod}"), name), name
        if hasattr(value, "__module__"):  # a class or function: defined where the table says, not re-exported
            assert value.__module__ == f"smartbeam.{mod}", (name, value.__module__)
    with pytest.raises(AttributeError):
        smartbeam.no_such_name  # noqa: B018
    p = subprocess.run([sys.executable, "-m", "smartbeam", "--version"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == f"smartbeam {smartbeam.__version__}"
    from importlib.resources import files

    assert files("smartbeam").joinpath("py.typed").is_file()
