"""Robust on the real beam (issue 7): the static correction of the truncated modes, the ladder designs on the
truth plant, their verdicts against the cut-off, their cost against the study, and CGVF on the differentiated
sensor.  The margins themselves are checked against independent computations in test_margins.py."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from smartbeam.studies import realbeam as RB
from smartbeam.model.statespace import state_space
from smartbeam.model.statics import fe_static_gains, modal_static_gains, static_correction, static_tip_force_shape
from smartbeam.analysis.gate import GATE_DAMPING, GATE_MIN_DISK_ALPHA
from smartbeam.analysis.loops import closed_loop, plant_matrices
from smartbeam.analysis.margins import loop_margins
from smartbeam.analysis.stability import is_stable
from smartbeam.discrete.contract import Options
from smartbeam.discrete.plants import discrete_plant, stacked_order, static_gains, truth_model, truth_plant
from smartbeam.errors import OptionError
from smartbeam.pipeline import discretise, enforce

LINEAR = ("lqg_x_initial", "lqg_x_white_noise", "lqg_y_initial", "lqg_y_white_noise", "cgvf_initial",
          "cgvf_white_noise")


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    with threadpool_limits(limits=1):
        yield


# Its module fixtures are expensive: the whole file on one xdist worker (--dist loadgroup), so they are made once.
pytestmark = pytest.mark.xdist_group("test_robust")


@pytest.fixture(scope="module")
def study(model):
    from smartbeam.studies.study import run_study

    bm, cfg = model
    return run_study(bm, cfg, ambiguities=False)


# ------------------------------------------------------------------------------------------- static correction

@pytest.mark.parametrize("cutoff", [5_000.0, 10_000.0, 20_000.0])
def test_static_gains_equal_the_fe_static_solve_for_any_cutoff(model, cutoff):
    """Both the continuous sum (modal statics + D) and the discrete plant's C (I - Ad)^-1 Bd + D equal the FE
    static solve for every input/output pair, to 1e-9 relative (the discrete path goes through 2x2 solves of
    (I - Ad) whose conditioning is 1/(omega T)^2 ~ 2e5 for mode 1: a few 1e-11 of rounding)."""
    bm, _ = model
    G = fe_static_gains(bm.fe)
    tmm, index = truth_model(bm.case, bm.fe, bm.modes, bm.modal, cutoff)
    D = static_correction(bm.fe, tmm)
    assert np.allclose(modal_static_gains(tmm) + D, G, rtol=1e-12, atol=0)
    plant = discrete_plant(tmm, 10_000.0, "truth", design_index=index, D=D)
    assert np.allclose(static_gains(plant), G, rtol=1e-9, atol=0)
    # Without the correction the sensor's static coupling misses or overshoots (robustness.md section 1).
    unc = modal_static_gains(tmm)[0, 0] / G[0, 0]
    assert (0.6 < unc < 0.7) if cutoff == 5_000.0 else (unc > 1.5)


def test_design_plant_is_corrected_too(model, ladder):
    bm, _ = model
    assert np.allclose(static_gains(ladder.design), fe_static_gains(bm.fe), rtol=1e-9, atol=0)
    assert np.array_equal(ladder.design.D, static_correction(bm.fe, bm.modal))
    # the 4-mode model carries 39 % of the FE static coupling of the patch pair; D the rest
    assert modal_static_gains(bm.modal)[0, 0] / fe_static_gains(bm.fe)[0, 0] == pytest.approx(0.393, abs=0.001)


def test_the_first_sample_of_the_initial_field_is_the_fe_static_state(model, ladder):
    """Sampling order: at t_0 the force that held the beam is still the held input, so y_0 = C x_0 + D [0, F_0]
    is the FE static solve's sensor voltage and tip (smartbeam.pipeline's docstring)."""
    bm, cfg = model
    q, f0 = static_tip_force_shape(bm.fe, cfg.initial_tip)
    assert ladder.initial_force_n == f0
    y_fe = np.array([bm.fe.electrode("sensor").c @ q, bm.fe.force_vector() @ q])
    for plant, x0 in ((ladder.truth, ladder.x0_truth), (ladder.design, ladder.x0_design)):
        y0 = plant.C @ x0 + plant.D @ np.array([0.0, f0])
        assert np.allclose(y0, y_fe, rtol=1e-9, atol=0)
    assert ladder.initial_tip_m == pytest.approx(cfg.initial_tip, rel=1e-12)


def test_truth_plant_function_matches_the_set(model, ladder):
    bm, _ = model
    tp = truth_plant(bm, Options(designs="ladder"))
    assert np.array_equal(tp.D, ladder.truth.D) and np.array_equal(tp.blocks_A, ladder.truth.blocks_A)
    z = np.full(tp.n_modes, 0.01)
    assert np.array_equal(truth_plant(bm, Options(designs="ladder"), damping=z).zeta, z)
    with pytest.raises(ValueError, match="one per|truth plant has"):
        truth_plant(bm, Options(designs="ladder"), damping=z[:3])


# ------------------------------------------------------------------------------------------ the ladder designs

def test_every_default_design_passes_the_gate(ladder):
    for cid, g in ladder.gates.items():
        assert g.passed, (cid, g.failures)
        if cid in LINEAR:
            m = g.margins
            assert m.stable and m.disk_alpha >= GATE_MIN_DISK_ALPHA and m.delay_margin_samples >= 2.0
            assert [z for z, _, _ in g.damping_sweep] == list(GATE_DAMPING)
            assert all(s for _, s, _ in g.damping_sweep)
    enforce(ladder)      # no override needed


def _blind(ctrl, n):
    F = ctrl.F.copy()
    F[:n, n] = 0.0          # the estimator without the correction
    return replace(ctrl, F=F)


def test_the_estimator_carries_the_correction(model, ladder):
    """Open loop on the corrected design plant, an arbitrary voltage: the ladder estimator's state converges to
    the plant's modal state (its innovation subtracts D u_{k-1}); with the correction ignored it does not."""
    ctrl = ladder.controllers["lqg_x_white_noise"]
    plant = ladder.design
    Ap, Bp, Cp = plant_matrices(plant)
    perm = stacked_order(plant.n_modes)
    rng = np.random.default_rng(3)
    u = 50.0 * rng.standard_normal(30000)

    def run(c):
        x = np.zeros(Ap.shape[0])
        x[:plant.nx] = 1e-4 * rng.standard_normal(plant.nx)
        z = np.zeros(c.nz)
        for k in range(u.size):
            y = Cp[0] @ x
            zc = c.F @ z + c.G * y
            z = c.P @ zc + c.Q * u[k] + c.S * y
            x = Ap @ x + Bp[:, 0] * u[k]
        xhat = c.P[:plant.nx, :plant.nx] @ zc[:plant.nx] + c.Q[:plant.nx] * u[-1]     # x^[k+1|k]
        return np.linalg.norm(xhat - x[:plant.nx][perm]) / np.linalg.norm(x[:plant.nx])

    # 3 s: the detuned filter's slowest error mode (the first mode's) has decayed by 1e-6 and more; the blind
    # one is left with the voltage's quasi-static share as a persistent error.
    e, e_blind = run(ctrl), run(_blind(ctrl, plant.nx))
    assert e < 1e-6 and e_blind > 1e-2, (e, e_blind)


def test_verdicts_and_margins_do_not_move_with_the_cutoff(model, ladder):
    """With the static correction the truth plant's low-frequency coupling is complete at any cut-off, so every
    verdict agrees and the disk margins move by less than 0.01 (observed 0.002) between 5, 10 and 20 kHz."""
    bm, _ = model
    res = {}
    for fc in RB.CUTOFFS_HZ:
        pl = truth_plant(bm, ladder.options, cutoff_hz=fc)
        res[fc] = {cid: loop_margins(pl, ladder.controllers[cid]) for cid in LINEAR}
        for cid in ("lqg_x_initial", "lqg_y_white_noise", "cgvf_initial"):
            assert not is_stable(pl, ladder.paper[cid])          # the paper's designs: unstable at every cut-off
    for cid in LINEAR:
        a = [res[fc][cid].disk_alpha for fc in RB.CUTOFFS_HZ]
        assert all(res[fc][cid].stable for fc in RB.CUTOFFS_HZ)
        assert max(a) - min(a) < 0.01, (cid, a)


def test_shipped_performance_within_15_percent_of_the_study(model, ladder, study):
    """On the design plant, every ladder design's figures are no worse than 15 % of the continuous study's (the
    paper's designs on the paper's model): 5 % settling and peak voltage of the initial-field designs, tip std of
    the white-noise designs.  One-sided: a lower peak voltage (LQG-y: the paper's 599 V is twice the actuator's
    limit) or a faster settling is no cost."""
    bm, cfg = model
    rb = RB.evaluate(bm, cfg, ladder, study.metrics)
    checked = 0
    for r in rb["rows"]:
        if r["design"] != "shipped":
            continue
        for k, v in r["vs_study"].items():
            assert v is not None and v <= 0.15, (r["id"], k, v)
            checked += 1
    assert checked == 12       # 4 controllers x (settling, peak voltage | tip std) over the two scenarios
    # and the report's evidence is complete: the paper's linear designs are unstable on the truth plant
    paper = [r for r in rb["rows"] if r["design"] == "paper" and r["id"] in LINEAR]
    assert len(paper) == 6 and not any(r["truth"]["stable"] for r in paper)


# ---------------------------------------------------------------------------------------------------- CGVF

def test_differentiator_cgvf_is_unstable_at_any_useful_gain(model, ladder):
    """The 3297 Hz extensional mode is anti-collocated: the paper's CGVF on the differentiated sensor is stable
    on the truth plant only for G three orders of magnitude below the case's 0.4 (robustness.md section 3)."""
    ss_t = state_space(ladder.truth_modal)
    d = float(ladder.truth.D[0, 0])
    g_c = RB.largest_stable_gain(lambda g: RB.continuous_cgvf_stable(ss_t, d, g))
    assert 5e-5 < g_c < 5e-4
    pc = ladder.paper["cgvf_white_noise"]
    g_d = RB.largest_stable_gain(lambda g: is_stable(ladder.truth, replace(pc, H=pc.H * g / 0.4, J=pc.J * g / 0.4)))
    assert 1e-4 < g_d < 1e-3 and g_d < 0.4 / 300
    # bracketing: stable just below, unstable just above (bisection to 1e-4 relative)
    assert is_stable(ladder.truth, replace(pc, H=pc.H * 0.999 * g_d / 0.4, J=pc.J * 0.999 * g_d / 0.4))
    assert not is_stable(ladder.truth, replace(pc, H=pc.H * 1.01 * g_d / 0.4, J=pc.J * 1.01 * g_d / 0.4))
    mm = ladder.truth_modal
    res = mm.c_sens * -mm.b_act
    anti = mm.frequencies_hz[np.sign(res) != np.sign(res[0])]
    assert anti.size == 1 and anti[0] == pytest.approx(3297.06, abs=0.1)
    assert mm.kinds[int(np.argmin(np.abs(mm.frequencies_hz - anti[0])))] != "flexural"


def test_shipped_cgvf_keeps_the_first_mode_damping_of_g_04(model, ladder):
    """The ladder CGVF (estimated velocity, same G) damps the first mode as the paper's continuous CGVF does
    on the paper's model, within 15 % (the estimator's lag)."""
    from smartbeam.control.closedloop import linear_loop
    from smartbeam.control.designs import cgvf

    bm, cfg = model
    lam = linear_loop(bm.ss, cgvf(bm.ss, 0.4)).eigenvalues()
    w1 = bm.modal.omega[0]
    p = lam[np.argmin(np.abs(np.abs(lam) - w1))]
    zeta_c = -p.real / abs(p)
    A = closed_loop(ladder.design, ladder.controllers["cgvf_white_noise"])[0]
    z = np.linalg.eigvals(A).astype(complex)
    s = np.log(z[np.abs(z) > 1e-9]) * ladder.design.rate_hz
    q = s[np.argmin(np.abs(np.abs(s) - w1) + 1e3 * (s.imag < 0))]
    zeta_d = -q.real / abs(q)
    assert zeta_d == pytest.approx(zeta_c, rel=0.15), (zeta_d, zeta_c)


# -------------------------------------------------------------------------------------------- options and gate

def test_detune_option_and_its_refusal(model):
    bm, cfg = model
    ds = discretise(bm, cfg, Options(designs="ladder", kalman_detune=2.0), ids=("lqg_y_white_noise",))
    g = ds.gates["lqg_y_white_noise"]
    assert not g.passed and any("disk margin alpha" in f and "short by" in f for f in g.failures)
    with pytest.raises(OptionError, match="--kalman-detune"):
        Options(designs="ladder", kalman_detune=0.0).validate()
    with pytest.raises(OptionError, match="--designs"):
        Options(designs="magic").validate()
    with pytest.raises(OptionError, match="--delay-samples"):
        Options(designs="ladder", delay_samples=-1).validate()


def test_the_gate_judges_the_delay_it_is_given(model):
    """--delay-samples N: the margins are those of the loop with N samples of computation delay."""
    bm, cfg = model
    ds = discretise(bm, cfg, Options(designs="ladder", delay_samples=3), ids=("lqg_x_white_noise",))
    g = ds.gates["lqg_x_white_noise"]
    m0 = loop_margins(ds.truth, ds.controllers["lqg_x_white_noise"])
    assert g.margins.delay_samples == 3
    assert g.margins.delay_margin_samples == pytest.approx(m0.delay_margin_samples - 3, abs=1e-6)
    assert math.isfinite(g.margins.disk_alpha)
