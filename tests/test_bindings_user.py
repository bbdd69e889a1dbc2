"""The bindings with a user's own arrays: smartbeam._firmware.user_controller / user_plant / user_closed_loop.

Every controller of a fresh discretisation, passed as the contract's arrays, closed with the truth plant passed
the same way, must reproduce the package's reference loop (smartbeam.discrete.reference) sample by sample; bad
shapes and values are refused with a ValueError that names the array.

Tolerance: double within 1e-12 of the record's largest value, the bound of tests/test_firmware.py for the
compiled-in headers (the same firmware types; the folded form's products are associated differently from the
reference's literal ones, a few ulps amplified by the loop's slow decay).
"""

from __future__ import annotations

import numpy as np
import pytest

from smartbeam.discrete.reference import run_loop, run_scenario
from smartbeam.ids import CONTROLLER_IDS
from smartbeam.control.noise import held_force

fw = pytest.importorskip("smartbeam._firmware")
N = 2000


# Its module fixtures are expensive: the whole file on one xdist worker (--dist loadgroup), so they are made once.
pytestmark = pytest.mark.xdist_group("test_bindings_user")


@pytest.fixture(scope="module")
def dset(shipped):
    return shipped      # smartbeam.discrete_set(smartbeam.build()), the session's (tests/conftest.py)


def _ctrl(c, dtype="float64", **kw):
    args = dict(u_max_v=c.u_max_v, y_max_v=c.y_max_v, rate_hz=c.rate_hz, law=c.law, amplitude_v=c.amplitude_v,
                on_start_step=c.on_start_step, on_stop_step=c.on_stop_step, dtype=dtype, name=c.id)
    args.update(kw)
    return fw.user_controller(c.F, c.G, c.H, c.J, c.P, c.Q, c.S, c.z0, **args)


def _plant(p, dtype="float64"):
    return fw.user_plant(p.blocks_A, p.blocks_B, p.C, p.D, rate_hz=p.rate_hz, dtype=dtype)


@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_user_arrays_reproduce_the_reference_loop(dset, cid):
    c = dset.controllers[cid]
    k, p = _ctrl(c), _plant(dset.truth)
    p.reset(dset.x0_truth, held_f=dset.initial_force_n)   # w_{-1} = [0, F_0]: the initial field's release
    t, tip, sensor, u, fault = fw.user_closed_loop(k, p, N)
    ref = run_scenario(dset, cid, "initial", N)
    assert np.array_equal(fault, ref.fault)
    assert np.max(np.abs(tip - ref.tip)) <= 1e-12 * np.max(np.abs(ref.tip))
    assert np.max(np.abs(u - ref.u)) <= 1e-12 * max(np.max(np.abs(ref.u)), 1.0)
    assert np.allclose(t, ref.t, rtol=0, atol=1e-15)
    assert k.nz == c.nz and k.name == cid


def test_user_loop_with_forces_and_float(dset):
    c = dset.controllers["lqg_x_white_noise"]
    f = held_force(9, N, dset.noise_hold_steps, dset.noise_std_n)
    k, p = _ctrl(c), _plant(dset.design)
    p.reset()
    _, tip, _, u, _ = fw.user_closed_loop(k, p, N, forces=f)
    ref = run_loop(dset.design, c, N, force=f)
    assert np.max(np.abs(tip - ref.tip)) <= 1e-12 * np.max(np.abs(ref.tip))
    # float: the same loop in single precision follows it to float accuracy (u within 1e-3 of its largest value;
    # tests/test_firmware.py derives the bound u_f (kappa + 4) for this loop, ~1e-5 relative)
    kf, pf = _ctrl(c, dtype="float32"), _plant(dset.design, dtype="float32")
    pf.reset()
    _, tipf, _, uf, _ = fw.user_closed_loop(kf, pf, N, forces=f.astype(np.float32))
    assert tipf.dtype == np.float32
    assert np.max(np.abs(uf - ref.u)) <= 1e-3 * np.max(np.abs(ref.u))


def test_user_controller_refuses_bad_arrays(dset):
    c = dset.controllers["lqg_x_initial"]
    good = dict(F=c.F, G=c.G, H=c.H, J=c.J, P=c.P, Q=c.Q, S=c.S)
    kw = dict(u_max_v=300.0, y_max_v=100.0, rate_hz=1e4)

    def call(**over):
        a = dict(good, **over)
        return fw.user_controller(a["F"], a["G"], a["H"], a["J"], a["P"], a["Q"], a["S"], **dict(kw, **over.get("kw", {})))

    nz = c.nz
    assert call().nz == nz
    for name, bad in (("G", c.G[:3]), ("H", np.ones((2, nz))), ("P", np.eye(nz - 1)), ("Q", np.ones(nz + 1)),
                      ("S", np.ones((nz, 2))), ("J", np.ones(2))):
        with pytest.raises(ValueError, match=rf"^{name} has shape"):
            call(**{name: bad})
    with pytest.raises(ValueError, match="F must be a square"):
        call(F=np.ones((nz, nz - 1)))
    with pytest.raises(ValueError, match="G has a non-finite value at index 2"):
        g = c.G.copy()
        g[2] = np.nan
        call(G=g)
    with pytest.raises(ValueError, match="NZ = 13"):
        fw.user_controller(np.eye(13), np.ones(13), np.ones(13), 0.0, np.eye(13), np.ones(13), np.ones(13), **kw)
    for bad_kw, msg in ((dict(u_max_v=0.0), "u_max_v"), (dict(rate_hz=-1.0), "rate_hz"), (dict(law=2), "law"),
                        (dict(on_start_step=5, on_stop_step=3), "on window"), (dict(law=1), "amplitude_v"),
                        (dict(dtype="int8"), "dtype"), (dict(form="literal"), "folded")):
        with pytest.raises(ValueError, match=msg):
            fw.user_controller(c.F, c.G, c.H, c.J, c.P, c.Q, c.S, **dict(kw, **bad_kw))


def test_user_plant_refuses_bad_arrays(dset):
    p = dset.truth
    with pytest.raises(ValueError, match="Ad must be the per-mode 2x2 blocks"):
        fw.user_plant(p.Ad, p.blocks_B, p.C, rate_hz=1e4)
    with pytest.raises(ValueError, match=r"^Bd has shape"):
        fw.user_plant(p.blocks_A, p.blocks_B[:3], p.C, rate_hz=1e4)
    with pytest.raises(ValueError, match=r"^C has shape"):
        fw.user_plant(p.blocks_A, p.blocks_B, p.C.T, rate_hz=1e4)
    with pytest.raises(ValueError, match="N_MODES = 17"):
        fw.user_plant(np.zeros((17, 2, 2)), np.zeros((17, 2, 2)), np.zeros((2, 34)), rate_hz=1e4)
    pl = fw.user_plant(p.blocks_A, p.blocks_B, p.C, rate_hz=1e4)
    with pytest.raises(ValueError, match=r"^x0 has shape"):
        pl.reset(np.zeros(3))
    assert pl.nx == 32 and pl.ts_s == pytest.approx(1e-4)


# ---------------------------------------------------------------- issue 14: the bindings' argument traps


def _user_pair(shipped, rate_hz=None, F=None):
    c, p = shipped.controllers["lqg_x_initial"], shipped.truth
    ctrl = fw.user_controller(c.F if F is None else F, c.G, c.H, c.J, c.P, c.Q, c.S, c.z0, u_max_v=c.u_max_v,
                              y_max_v=c.y_max_v, rate_hz=c.rate_hz if rate_hz is None else rate_hz, law=c.law)
    return ctrl, fw.user_plant(p.blocks_A, p.blocks_B, p.C, p.D, rate_hz=p.rate_hz)


def test_user_closed_loop_refuses_a_controller_of_another_rate(shipped):
    ctrl, plant = _user_pair(shipped, rate_hz=100.0)
    with pytest.raises(ValueError, match="runs at 100.* Hz but the plant at 10000"):
        fw.user_closed_loop(ctrl, plant, 10)
    ctrl, plant = _user_pair(shipped)
    assert len(fw.user_closed_loop(ctrl, plant, 10)[0]) == 10


def test_complex_arrays_are_refused_not_truncated(shipped):
    c = shipped.controllers["lqg_x_initial"]
    with pytest.raises(ValueError, match="F must be real, not complex"):
        _user_pair(shipped, F=np.asarray(c.F, complex) + 1e-3j)
    ctrl, plant = _user_pair(shipped)
    with pytest.raises(ValueError, match="forces must be real"):
        fw.user_closed_loop(ctrl, plant, 10, np.ones(10, complex))


def test_step_counts_and_seeds_take_numpy_integers_and_refuse_fractions(shipped):
    ctrl, plant = _user_pair(shipped)
    assert len(fw.user_closed_loop(ctrl, plant, np.int64(7))[0]) == 7
    with pytest.raises(ValueError, match="n_steps must be a whole number, got 1.5"):
        fw.user_closed_loop(ctrl, plant, 1.5)
    if fw.has_generated:
        a = fw.closed_loop("LQG-x", "white-noise", seed=np.uint64(5), n_steps=50)
        b = fw.closed_loop("LQG-x", "white-noise", seed=5, n_steps=50)
        np.testing.assert_array_equal(a[3], b[3])
        with pytest.raises(ValueError, match="n_steps must be a whole number"):
            fw.closed_loop("LQG-x", "initial", n_steps=1.5)
        with pytest.raises(ValueError, match="seed must be a whole number"):
            fw.closed_loop("LQG-x", "white-noise", seed=5.0, n_steps=5)
