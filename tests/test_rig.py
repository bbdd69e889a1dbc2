"""The rig truth plant (smartbeam.rig): the [rig] table, the electronics against their closed forms, the block
form's ZOH against expm of the whole augmented system, and rig.md's margins of the ladder designs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla

from smartbeam.analysis import loops as Lp
from smartbeam.analysis import margins as Mg
from smartbeam.discrete import rig as R
from smartbeam.errors import CaseError


@pytest.fixture(scope="module")
def rt(model):
    bm, _ = model
    return R.rig_truth(bm, 1e4)


def test_builtin_rig_table_has_the_issue_defaults(model):
    bm, _ = model
    assert R.rig_config(bm.case) == R.Rig(amplifier_gain=1.0, amplifier_hz=2000.0, highpass_hz=0.5,
                                         antialias_hz=2000.0, truth_modes_hz=50_000.0, adc_bits=12, dac_bits=12)


@pytest.mark.parametrize("table, field", [({"amplifier_hz": -1.0}, "rig.amplifier_hz"),
                                          ({"highpass_hz": "x"}, "rig.highpass_hz"),
                                          ({"adc_bits": 1}, "rig.adc_bits"),
                                          ({"amplifier_gain": 0.0}, "rig.amplifier_gain"),
                                          ({"antialias": 2000.0}, "rig.antialias"),
                                          ({"truth_modes_hz": math.inf}, "rig.truth_modes_hz")])
def test_bad_rig_fields_are_named(model, table, field):
    bm, _ = model
    case = bm.case.with_changes(extra={**bm.case.extra, "rig": table})
    with pytest.raises(CaseError) as e:
        R.rig_config(case)
    assert e.value.field == field


def test_electronics_against_closed_forms():
    """python-control's TFs of the electronics at a few frequencies against the formulas written out: the
    amplifier's -3 dB and -45 deg at its corner, the high-pass's +45 deg at its corner, the Butterworth's
    1/sqrt(2) and -90 deg at its corner."""
    rig = R.Rig(amplifier_gain=2.0)
    act, sen = R.electronics_tf(rig)
    for f in (0.1, 0.5, 11.6, 594.0, 2000.0, 3297.0, 20_000.0):
        s = 2j * math.pi * f
        wa, wh, wf = 2 * math.pi * 2000.0, 2 * math.pi * 0.5, 2 * math.pi * 2000.0
        assert abs(complex(act(s)) - 2.0 * wa / (s + wa)) < 1e-12 * 2.0
        want = s / (s + wh) * wf ** 2 / (s * s + math.sqrt(2.0) * wf * s + wf ** 2)
        assert abs(complex(sen(s)) - want) < 1e-12 * max(1.0, abs(want))
    assert abs(abs(complex(act(2j * math.pi * 2000.0))) - 2.0 / math.sqrt(2.0)) < 1e-12
    assert abs(np.angle(complex(sen(2j * math.pi * 2000.0))) - (-math.pi / 2 + math.atan(0.5 / 2000.0))) < 1e-9


def test_augmented_response_is_electronics_times_modes(rt):
    """The continuous augmented system's sensor response is amplifier x (modes + static residual) x sensor chain,
    at frequencies from below the high-pass to beyond the anti-alias corner (relative 1e-9: a linear solve on a
    cascade whose entries span omega^2 ~ 1e11)."""
    aug = rt.augmented()
    act, sen = R.electronics_tf(rt.rig)
    mm = rt.mm
    for f in (0.2, 5.0, 11.64, 300.0, 3297.06, 8000.0, 30_000.0):
        s = 2j * math.pi * f
        x = np.linalg.solve(s * np.eye(aug.A.shape[0]) - aug.A, aug.B[:, 0])
        got = aug.C[0] @ x + aug.D[0, 0]
        modal = np.sum(mm.c_sens * (-mm.b_act) / (s * s + 2 * mm.zeta * mm.omega * s + mm.omega ** 2)) + rt.D_static[0, 0]
        want = complex(act(s)) * modal * complex(sen(s))
        assert abs(got - want) <= 1e-9 * abs(want)


def test_block_form_is_the_exact_zoh_of_the_whole(rt):
    """The block plant (the cascade basis, each 2x2 block sampled alone) against expm of the whole augmented
    system: the discrete responses agree to 1e-8 relative over the band (sensor from u and tip from F)."""
    aug = rt.augmented()
    plant, T = R.to_blocks(aug, 1e4)
    n = aug.A.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n], M[:n, n:] = aug.A, aug.B
    E = sla.expm(M * 1e-4)
    Ad, Bd = E[:n, :n], E[:n, n:]
    th = np.linspace(0.01, math.pi, 37)
    got = Lp.plant_response(plant, th)
    want = np.array([aug.C[0] @ np.linalg.solve(np.exp(1j * t) * np.eye(n) - Ad, Bd[:, 0]) for t in th])
    assert np.max(np.abs(got - want) / np.abs(want)) < 1e-8
    # the sampled sensor has no feedthrough (amplifier and anti-alias filter make it strictly proper)
    assert plant.D[0, 0] == 0.0 and plant.D[0, 1] == 0.0


def test_ideal_rig_at_5khz_is_the_old_truth_plant(model):
    """No electronics, cut-off 5 kHz: the same plant as discrete.plants.truth_plant (bit for bit in its response:
    the cascade basis of a block-diagonal system is the identity)."""
    from smartbeam.discrete.contract import Options
    from smartbeam.discrete.plants import truth_plant

    bm, _ = model
    old = truth_plant(bm, Options())
    new = R.rig_truth(bm, 1e4, R.Rig.ideal(5000.0)).plant()
    th = np.linspace(1e-3, math.pi, 200)
    assert np.max(np.abs(Lp.plant_response(old, th) - Lp.plant_response(new, th))) == 0.0


# rig.md, sections 1 and 3 (the ladder designs, codegen's defaults before issue 15): disk alpha / delay margin
# [samples] at the actuator input.  Tolerances: alpha 0.005 and delay 3 % (rig.md rounds, and its frequency grid
# was not ours); None: unstable there.
RIG_MD_IDEAL = {  # every FE mode to 50 kHz + static residual, no electronics: (0.5 %, 0.1 %)
    "lqg_x_initial": ((0.437, 94.9), (0.386, 92.9)),
    "lqg_x_white_noise": ((0.331, 9.5), (0.042, 0.12)),
    "lqg_y_initial": ((0.306, 11.3), (0.306, 5.2)),
    "lqg_y_white_noise": ((0.304, 18.2), (0.304, 5.9)),
    "cgvf_initial": ((0.458, 10.3), (0.066, 0.28)),
}
RIG_MD_ELECTRONICS = {"cgvf_initial": 0.445, "lqg_x_initial": 0.389, "lqg_x_white_noise": 0.286,
                      "lqg_y_initial": 0.290, "lqg_y_white_noise": 0.287}


@pytest.mark.parametrize("cid", sorted(RIG_MD_IDEAL))
def test_rig_md_margins_of_the_ladder_designs(model, ladder, cid):
    bm, _ = model
    ctrl = ladder.controllers[cid]
    ideal = R.rig_truth(bm, 1e4, R.Rig.ideal(50_000.0))
    for z, (a, d) in zip((0.005, 0.001), RIG_MD_IDEAL[cid]):
        m = Mg.loop_margins(ideal.plant(z), ctrl)
        assert m.stable
        assert abs(m.disk_alpha - a) < 0.005 + 0.01 * a, (z, m.disk_alpha, a)
        assert abs(m.delay_margin_samples - d) < 0.03 * d + 0.01, (z, m.delay_margin_samples, d)
    rig = R.rig_truth(bm, 1e4)
    m = Mg.loop_margins(rig.plant(0.005), ctrl)
    assert abs(m.disk_alpha - RIG_MD_ELECTRONICS[cid]) < 0.003
    if cid == "lqg_x_white_noise":     # rig.md: unstable at 0.1 % with the electronics
        assert not Mg.loop_margins(rig.plant(0.001), ctrl).stable


def test_the_study_runs_with_slycot_installed(model):
    """slycot is a dependency (issue 15: python-control's H-infinity and balanced truncation need it).  With it
    installed python-control's lqe would pick SLICOT's SB02MD, which refuses this model's Kalman-Bucy Riccati
    equation (SlycotArithmeticError, the study's old exit 70); the designs name scipy's solver, and the study
    runs (a short record: every design path, the metrics finite)."""
    import control
    from dataclasses import replace

    slycot = pytest.importorskip("slycot")
    from smartbeam.studies.study import run_study

    bm, cfg = model
    ss = bm.ss
    W = cfg.plant_noise * (ss.B_u @ ss.B_u.T)
    with pytest.raises(slycot.exceptions.SlycotArithmeticError):
        control.lqe(ss.A, np.eye(ss.n_states), ss.C[0:1], 0.5 * (W + W.T), np.array([[cfg.sensor_noise]]),
                    method="slycot")
    res = run_study(bm, replace(cfg.with_duration(0.3), seeds=1), ambiguities=False)
    for name, m in res.metrics.items():
        assert math.isfinite(m["tip_std_mm"]) and m["tip_std_mm"] > 0, name


def test_robustness_scatters_the_piezo_constant_and_the_amplifier_gain(model):
    """The two issue-15 draws: per patch a factor on d31 = d32 (5 % sd), one on the amplifier gain (10 % sd), both
    truncated at 3 sd; drawn after the others, so the earlier draws of a sample are the same numbers; the
    perturbed case carries the factor on d31 and d32 only (d33, d15 as built); the zero scatter draws 1."""
    from smartbeam.studies import robustness as Rb
    from smartbeam.studies.robustness.scatter import _truncated_normal as _tn

    bm, _ = model
    sc = Rb.Scatter()
    p = Rb.draw(sc, 1, 7, 2)
    assert len(p.piezo_d) == 2 and all(abs(f - 1) <= 0.15 for f in p.piezo_d) and abs(p.amplifier_gain - 1) <= 0.3
    assert len({*p.piezo_d, p.amplifier_gain}) == 3
    z = Rb.draw(Rb.Scatter.zero(), 1, 7, 2)
    assert z.piezo_d == (1.0, 1.0) and z.amplifier_gain == 1.0
    # the layers' draws are the first numbers of the same stream: unchanged by the longer draw
    u = np.random.default_rng(np.random.SeedSequence(1, spawn_key=(7,)).spawn(2)[0]).random(3)
    assert p.core[0] == 1.0 + sc.core_modulus * _tn(u, sc.truncation)[0]
    case = Rb.apply(bm.case, p, Rb.Scatter(position_m=0.0))
    for q, q0, f in zip(case.patches, bm.case.patches, p.piezo_d):
        d, d0 = q.material.d, q0.material.d
        assert np.allclose(d[2, :2], f * d0[2, :2], rtol=1e-15) and d[2, 2] == d0[2, 2] and d[0, 4] == d0[0, 4]
