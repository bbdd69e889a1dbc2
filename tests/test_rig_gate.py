"""The rig gate (smartbeam.analysis.gate) and the rig designs (smartbeam.pipeline.discretise_rig, codegen's default) on the rig truth
plant: the margins against python-control's disk_margins and a complex-gain eigenvalue check, the gate's verdicts,
the compiled plant's margins, and the designs' performance against the continuous study (issue 15)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smartbeam.analysis import gate as RG
from smartbeam.analysis import loops as Lp
from smartbeam.analysis import margins as Mg
from smartbeam.analysis import stability as St

LINEAR = ("lqg_x_initial", "lqg_x_white_noise", "lqg_y_initial", "lqg_y_white_noise", "cgvf_initial",
          "cgvf_white_noise")


@pytest.mark.parametrize("cid", LINEAR)
def test_disk_margin_against_python_control_and_a_complex_gain(shipped, cid):
    """alpha against control.disk_margins on the same loop (python-control's discrete systems from the plant and
    controller, L = -K P, skew 0) on our grid: within 0.5 % (its grid is ours unrefined, so it can only be at or
    above our refined peak's alpha).  Then the complex gain f* = -1/L at the worst frequency, which lies on the
    disk's boundary: the closed loop with f* at the actuator has a pole on the unit circle there (to 1e-6), and
    with the disk shrunk to 0.98 alpha every gain on its boundary leaves the loop stable."""
    import control

    plant, ctrl = shipped.gate_truth, shipped.controllers[cid]
    m = Mg.loop_margins(plant, ctrl)
    P = plant.to_control()[0, 0]
    K = ctrl.to_control()
    L = -K * P
    th = Lp.grid(plant, [ctrl])
    dm, _, _ = control.disk_margins(L, th / plant.ts_s, skew=0.0, returnall=False)
    assert m.disk_alpha <= dm * (1 + 1e-9)
    assert dm == pytest.approx(m.disk_alpha, rel=5e-3)
    tc = 2 * math.pi * m.disk_freq_hz * plant.ts_s
    f_star = -1.0 / Lp.loop_response(plant, ctrl, np.array([tc]))[0]
    delta = 2 * (f_star - 1) / (m.disk_alpha * (f_star + 1))
    assert abs(abs(delta) - 1.0) < 1e-6
    lam = np.linalg.eigvals(Lp.closed_loop(plant, ctrl, gain=f_star)[0])
    k = int(np.argmin(np.abs(np.abs(lam) - 1.0)))
    assert abs(abs(lam[k]) - 1.0) < 1e-6
    assert abs(abs(np.angle(lam[k])) - tc) < 1e-6 * max(1.0, tc) + 1e-9
    a = 0.98 * m.disk_alpha
    for d in np.exp(1j * np.linspace(0, 2 * np.pi, 48, endpoint=False)):
        f = (1 + d * a / 2) / (1 - d * a / 2)
        assert St.is_stable(plant, ctrl, gain=f)


@pytest.mark.parametrize("cid", LINEAR)
def test_every_default_design_passes_the_rig_gate(shipped, cid):
    g = shipped.gates[cid]
    assert isinstance(g, RG.RigGateResult)
    assert g.passed, "\n".join(g.lines())
    sp = g.spec
    nom = g.points[0]
    assert nom.margins.disk_alpha >= sp.case_alpha and nom.margins.delay_margin_samples >= sp.case_delay_samples
    assert all(nom.gains_stable.values())
    assert [p.zeta for p in g.points if p.freq_scale == 1.0][1:] == list(RG.RIG_DAMPING)
    # the gain interval says the same as the eigenvalues at x0.5 and x2
    lo, hi = nom.margins.gain_interval
    assert lo < 0.5 and hi > 2.0


def test_the_ladder_designs_fail_the_rig_gate_naming_where(model, ladder):
    """The issue's evidence: the detune-ladder designs (the old defaults) fail it, LQG-x white noise unstable at
    0.1 %, every one unstable at actuator gain x2; failures name the point and the frequency."""
    from smartbeam.discrete import rig as R

    bm, _ = model
    plant_at = RG.plant_cache(R.rig_truth(bm, 1e4))
    g = RG.rig_gate(plant_at, ladder.controllers["lqg_x_white_noise"], 0.005)
    assert not g.passed
    assert any("residual damping 0.1 %: unstable" in f for f in g.failures)
    assert any("actuator gain x2" in f for f in g.failures)
    g = RG.rig_gate(plant_at, ladder.controllers["lqg_y_initial"], 0.005)
    assert any("disk margin alpha 0.290 < 0.5" in f and "Hz" in f for f in g.failures)


def test_where_a_margin_is_lost_at_dc_is_said_so():
    assert RG.where_hz(1.6e-6) == "0 Hz (static)"
    assert RG.where_hz(594.0) == "594.0 Hz"


@pytest.mark.parametrize("cid", LINEAR)
def test_compiled_plant_gives_the_same_margins(shipped, cid):
    """The plant header's 16-block plant (FE modes to 5 kHz + static residual + electronics) against the rig
    truth to 50 kHz: disk alpha within 0.01 (issue 15) and delay margin within 1 %."""
    ctrl = shipped.controllers[cid]
    a = Mg.loop_margins(shipped.gate_truth, ctrl)
    b = Mg.loop_margins(shipped.truth, ctrl)
    assert shipped.truth.n_modes == 16 and shipped.gate_truth.n_modes == 51
    assert abs(a.disk_alpha - b.disk_alpha) < 0.01
    assert b.delay_margin_samples == pytest.approx(a.delay_margin_samples, rel=1e-2)


# The continuous study (issue 15): 5 % settling of the initial-field designs [s] and the white-noise designs' tip
# std over the open loop's; and what the rig designs reach on the rig truth at 0.5 % (measured, rounded up by
# 0.005: a bound that fails if a change loses performance).  Every shipped design is within the 25 % of
# the study (LQG-x: 0.354 s, +16 %; 0.4946, +24 %).
STUDY = {"lqg_x_initial": 0.304, "lqg_y_initial": 0.551, "cgvf_initial": 0.683,
         "lqg_x_white_noise": 0.40, "lqg_y_white_noise": 0.53, "cgvf_white_noise": 0.54}
RIG_BOUND = {"lqg_x_initial": 0.359, "lqg_y_initial": 0.44, "cgvf_initial": 0.695,
             "lqg_x_white_noise": 0.4996, "lqg_y_white_noise": 0.53, "cgvf_white_noise": 0.60}


@pytest.mark.parametrize("cid", LINEAR)
def test_performance_on_the_rig_truth_against_the_study(model, shipped, cid):
    from smartbeam.studies.realbeam import performance

    bm, cfg = model
    p = performance(shipped, cfg, shipped.controllers[cid])
    v = p["settling_5pct_s"] if cid.endswith("initial") else p["tip_std_ratio"]
    assert v <= RIG_BOUND[cid]
    assert v <= 1.25 * STUDY[cid]


def test_actuator_gain_verdicts_are_the_eigenvalues(shipped, model, ladder):
    """The gate calls a gain inside the gain interval stable by its crossings (gate._gain_stable) and leaves the
    others to the eigenvalues: at every point with gain checks, of the shipped designs (all stable) and of two
    ladder designs (x2 unstable where the loop is stable, LQG-x white noise unstable at 0.05-0.2 %), each verdict
    is the closed loop's eigenvalues' with the gain at the actuator (St.is_stable, an independent build).  At a
    point whose nominal loop is unstable the gate calls every gain unstable (it has failed there already)."""
    from smartbeam.discrete import rig as R

    bm, _ = model
    cases = [(RG.plant_cache(shipped.rig), shipped.controllers[c], shipped.gates[c]) for c in LINEAR]
    lad_at = RG.plant_cache(R.rig_truth(bm, 1e4))
    cases += [(lad_at, ladder.controllers[c], RG.rig_gate(lad_at, ladder.controllers[c], 0.005))
              for c in ("lqg_x_white_noise", "lqg_y_initial")]
    n_unstable = 0
    for plant_at, ctrl, g in cases:
        for p in g.points:
            plant = plant_at(p.zeta, p.freq_scale)
            for k, s in p.gains_stable.items():
                if not p.margins.stable:
                    assert not s
                    continue
                assert s == St.is_stable(plant, ctrl, gain=k), (ctrl.id, p.label, k)
                n_unstable += not s
    assert n_unstable >= 8          # the ladder's x2 where its loops are stable


def test_shared_plant_grid_gives_the_grid_and_the_margins(shipped):
    """loops.PlantGrid (P on the plant's part of the grid, shared by the gate's controllers): the grid is
    grid(plant, [ctrl]) exactly, P on it the per-loop evaluation's to rounding (1e-14 relative: the same
    arithmetic on differently sized blocks), and the margins those without it to 1e-12 (rounding moved through
    the refinements); another plant's grid is refused."""
    from smartbeam.errors import InputError

    plant = shipped.gate_truth
    pg = Lp.PlantGrid(plant)
    for cid in LINEAR:
        ctrl = shipped.controllers[cid]
        th, P = pg.on_grid(ctrl)
        assert np.array_equal(th, Lp.grid(plant, [ctrl]))
        ref = Lp.plant_response(plant, th)
        assert np.max(np.abs(P - ref) / np.abs(ref)) < 1e-14
        a, b = Mg.loop_margins(plant, ctrl), Mg.loop_margins(plant, ctrl, plant_grid=pg)
        for x, y in ((a.disk_alpha, b.disk_alpha), (a.delay_margin_samples, b.delay_margin_samples),
                     *zip(a.gain_interval, b.gain_interval)):
            assert y == pytest.approx(x, rel=1e-12, abs=1e-15), cid
    with pytest.raises(InputError, match="another plant"):
        Mg.loop_margins(shipped.truth, shipped.controllers["lqg_x_initial"], plant_grid=pg)


def test_plant_response_against_extended_precision(shipped):
    """plant_fr on the rig truth (51 blocks, the DC-blocking high-pass's pole 3e-4 from z = 1) against the same
    closed form in numpy's extended precision (x87, 64-bit mantissa) at every grid point: within 1e-11 relative,
    at theta = 1e-9 too (the complex form it replaced was 5e-10 off there)."""
    if np.finfo(np.longdouble).eps > 1e-18:
        pytest.skip("no extended precision long double on this platform")
    plant = shipped.gate_truth
    th = Lp.grid(plant, [shipped.controllers["lqg_y_initial"]])
    got = Lp.plant_response(plant, th)
    ld = np.longdouble
    A, B = plant.blocks_A.astype(ld), plant.blocks_B.astype(ld)
    c1, c2 = plant.C[0, 0::2].astype(ld), plant.C[0, 1::2].astype(ld)
    t = th.astype(ld)[:, None]
    z = (ld(1) - 2 * np.sin(t / 2) ** 2) + 1j * np.sin(t)
    det = (z - A[:, 0, 0]) * (z - A[:, 1, 1]) - A[:, 0, 1] * A[:, 1, 0]
    num = (c1 * ((z - A[:, 1, 1]) * B[:, 0, 0] + A[:, 0, 1] * B[:, 1, 0])
           + c2 * (A[:, 1, 0] * B[:, 0, 0] + (z - A[:, 0, 0]) * B[:, 1, 0]))
    ref = (num / det).sum(axis=1) + ld(plant.D[0, 0]) / z[:, 0]
    rel = np.abs(got - ref) / np.abs(ref)
    assert th[0] == 1e-9 and float(rel.max()) < 1e-11, (float(rel.max()), th[int(np.argmax(rel))])
