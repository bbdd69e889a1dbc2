"""The rig designs (codegen's default, ``Options.designs = "rig"``): per controller id a short list of candidate
designs, each a stated method, and the rule that picks the one to ship.

Methods (smartbeam.shaped, smartbeam.resonant):

* LQG-x, LQG-y: frequency-shaped LQG on a design model with the rig's electronics, the first ``modes`` design
  modes and the static residual of the rest; the study's cost (its Q, its R times ``r_factor``), the controller's
  output through a washout (no feedback at DC: the static coupling cannot close a positive loop) and a
  2-pole Butterworth roll-off (the residual modes are gain-stabilised at any damping and frequency); Kalman
  estimator with the case's noises, sensor noise x ``detune``.
* CGVF: the paper's law u = -s G c' eta', G of the case (its mode-1 damping), with the modal sensor velocity
  from a reduced observer of the first ``modes`` modes and the electronics (the raw sensor is 90 % static
  coupling: differentiated, it is mostly the controller's own voltage), shaped like the LQG designs.
* CAVF: the ladder's design (its sign law is judged by its linear parts only).

Rule: the candidates of an id are ordered by their performance on the built-in case (the initial-field designs
by 5 % settling time, the white-noise designs by the stationary tip std; ``tools/tune_rig.py`` measured them,
scratch grids over roll-off 40-100 Hz, washout 1-8 Hz, detune 1-100, r_factor 0.5-4, modes 1-4); the first that
passes the rig gate (smartbeam.rig_gate) ships.  The later candidates trade performance for margin (more R,
more detune), so a user's case that fails the first has somewhere to go before codegen refuses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ShapedSpec:
    """One candidate: frequency-shaped LQG (``law`` "lqr") or CGVF on the reduced observer (``law`` "cgvf")."""

    modes: int
    rolloff_hz: float
    washout_hz: float
    detune: float
    r_factor: float = 1.0
    rolloff_order: int = 2
    law: str = "lqr"

    def label(self) -> str:
        what = "frequency-shaped LQG" if self.law == "lqr" else "CGVF on a reduced observer"
        return (f"{what}: {self.modes} mode(s) + electronics + static residual, {self.rolloff_order}-pole "
                f"roll-off {self.rolloff_hz:g} Hz, washout {self.washout_hz:g} Hz, sensor-noise x{self.detune:g}"
                + (f", R x{self.r_factor:g}" if self.law == "lqr" else ""))


_CG = dict(law="cgvf")
CANDIDATES = {
    "lqg_x_initial": (ShapedSpec(1, 60.0, 3.0, 15.0, 1.05), ShapedSpec(1, 60.0, 4.0, 10.0, 1.1),
                      ShapedSpec(1, 60.0, 3.0, 10.0, 2.0), ShapedSpec(1, 60.0, 3.0, 10.0, 4.0)),
    "lqg_x_white_noise": (ShapedSpec(2, 60.0, 2.0, 30.0, 1.5), ShapedSpec(2, 60.0, 3.0, 30.0, 1.5),
                          ShapedSpec(2, 60.0, 6.0, 10.0, 3.0),
                          ShapedSpec(1, 60.0, 3.0, 30.0, 2.0), ShapedSpec(1, 60.0, 3.0, 10.0, 4.0)),
    "lqg_y_initial": (ShapedSpec(1, 60.0, 3.0, 10.0, 0.6), ShapedSpec(1, 60.0, 3.0, 10.0, 0.8),
                      ShapedSpec(1, 60.0, 3.0, 10.0, 2.0)),
    "lqg_y_white_noise": (ShapedSpec(1, 60.0, 3.0, 10.0, 1.0), ShapedSpec(1, 60.0, 3.0, 10.0, 2.0),
                          ShapedSpec(1, 60.0, 3.0, 30.0, 2.0)),
    "cgvf_initial": (ShapedSpec(1, 60.0, 3.0, 1.0, **_CG), ShapedSpec(1, 60.0, 3.0, 10.0, **_CG),
                     ShapedSpec(1, 60.0, 0.0, 10.0, **_CG)),
}
CANDIDATES["cgvf_white_noise"] = CANDIDATES["cgvf_initial"]


def build(bm, cfg, rig, rate_hz: float, cid: str, spec: ShapedSpec, continuous, y_max: float):
    """The DiscreteController of candidate ``spec`` for ``cid`` (``continuous``: the study's continuous design
    of that id, for its weights)."""
    from .discretise import ID_PARTS, estimator_cgvf_row
    from .shaped import shaped_lqg

    name, scenario = ID_PARTS[cid]
    common = dict(rolloff_order=spec.rolloff_order, rolloff_hz=spec.rolloff_hz, detune=spec.detune,
                  modes=spec.modes, washout_hz=spec.washout_hz, cid=cid, name=name, scenario=scenario,
                  y_max=y_max)
    if spec.law == "cgvf":
        G = float(continuous.weights["G"])
        n = bm.ss.n_states
        ctrl = shaped_lqg(bm, cfg, rig, rate_hz, np.zeros((n, n)), 1.0, law_row=estimator_cgvf_row(bm.ss, G),
                          **common)
        ctrl.info["gain"] = G
    else:
        ctrl = shaped_lqg(bm, cfg, rig, rate_hz, np.asarray(continuous.weights["Q"], dtype=float),
                          float(continuous.weights["R"]) * spec.r_factor, **common)
    ctrl.info["spec"] = spec
    ctrl.info["method"] = spec.label()
    return ctrl


def pick(bm, cfg, rig, rate_hz: float, cid: str, continuous, y_max: float, plant_at, case_damping: float,
         candidates=None):
    """(controller, gate result, tried) for ``cid``: the first candidate passing the rig gate, else the last one
    tried with its failing gate (codegen then refuses it); ``tried``: [(spec, passed)]."""
    from .rig_gate import rig_gate

    tried = []
    ctrl = g = None
    for spec in (candidates or CANDIDATES[cid]):
        ctrl = build(bm, cfg, rig, rate_hz, cid, spec, continuous, y_max)
        g = rig_gate(plant_at, ctrl, case_damping)
        tried.append((spec, g.passed))
        if g.passed:
            break
    ctrl.info["candidates_tried"] = tuple(tried)
    return ctrl, g, tuple(tried)


def initial_field(bm, cfg, rt):
    """(x0 in the block plant's coordinates of ``rt`` (a RigTruth), f0 [N]): the beam held by the tip force
    f0 that gives the case's initial tip displacement, released at t = 0 (smartbeam.discretise's initial
    field), the electronics at rest on it (the sensor's DC block has blocked the static voltage)."""
    from .statics import static_tip_force_shape

    q, f0 = static_tip_force_shape(bm.fe, cfg.initial_tip)
    Mq = bm.fe.M @ q
    x0 = np.zeros(2 * rt.mm.n_modes)
    x0[0::2] = rt.mm.shapes.T @ Mq
    sel = np.flatnonzero(rt.design_index >= 0)
    x0[2 * sel] = bm.modal.shapes[:, rt.design_index[sel]].T @ Mq    # the design modes: the study's projection
    return rt.initial_block_state(x0, f0), float(f0)


def discretise_rig(bm, cfg, opts, ids, progress=None):
    """The DiscreteSet of the rig designs (module docstring): truth = the rig truth plant (smartbeam.rig),
    design = the rig design plant (the design modes, the static residual of the rest, the electronics),
    the compiled plant for the headers (``firmware_truth``: the rig truth with the FE modes to 5 kHz and the
    static residual of the rest, checked to give the same margins within 0.01 in tests/test_rig.py), each
    id's first candidate passing the gate, the paper's designs beside them."""
    import math

    from .designs import design_scenario
    from .discretise import (CONTROLLER_IDS, ID_PARTS, LAW_LINEAR, DiscreteSet, _paper_controller, _robust_controller,
                             discrete_plant, sensor_range)
    from . import margins as Mg
    from .rig import RigTruth, rig_config, rig_truth
    from .rig_gate import plant_cache, rig_gate
    from .statics import static_correction

    rig = rig_config(bm.case)
    rt = rig_truth(bm, opts.rate_hz, rig)
    plant_at = plant_cache(rt)
    truth = plant_at(float(bm.case.residual_damping))
    dm = RigTruth(mm=bm.modal, D_static=static_correction(bm.fe, bm.modal), design_index=np.arange(bm.modal.n_modes),
                  rig=rig, rate_hz=float(opts.rate_hz), zeta_case=float(bm.case.residual_damping))
    design = dm.plant(name="design")
    from dataclasses import replace as _replace
    fw_rig = _replace(rig, truth_modes_hz=min(rig.truth_modes_hz, FIRMWARE_TRUTH_HZ))
    fw = rig_truth(bm, opts.rate_hz, fw_rig)
    firmware_truth = fw.plant(name="truth")
    x0t, f0 = initial_field(bm, cfg, rt)
    x0d, _ = initial_field(bm, cfg, dm)
    x0f, _ = initial_field(bm, cfg, fw)
    rng = sensor_range(truth, x0t, cfg, f0)
    y_max = rng["y_max_v"]
    paper_design = discrete_plant(bm.modal, opts.rate_hz, "design")
    ladder_design = discrete_plant(bm.modal, opts.rate_hz, "design", D=static_correction(bm.fe, bm.modal))
    zc = float(bm.case.residual_damping)
    ctrls, checks, gates, paper = {}, {}, {}, {}
    designs = {}
    for cid in CONTROLLER_IDS:
        if cid not in ids:
            continue
        name, scenario = ID_PARTS[cid]
        if scenario not in designs:
            designs[scenario] = design_scenario(bm.ss, cfg.designs[scenario], cfg)
        c = designs[scenario][name]
        paper[cid] = _paper_controller(bm, c, name, paper_design, cfg, opts, cid, scenario, y_max)
        if cid in CANDIDATES:
            dc, g, _ = pick(bm, cfg, rig, opts.rate_hz, cid, c, y_max, plant_at, zc)
        else:   # CAVF: the ladder's estimator, the sign law
            dc = _robust_controller(bm, c, name, ladder_design, cfg, opts, cid, scenario, y_max,
                                    cfg.designs[scenario], 1.0)
            g = rig_gate(plant_at, dc, zc)
        ctrls[cid] = dc
        gates[cid] = g
        checks[cid] = (Mg.check(design, dc), Mg.check(truth, dc, opts.delay_samples))
        if progress:
            progress(f"rig designs: {cid} {'passes' if g.passed else 'FAILS'} the gate")
    hold = cfg.noise_hold * opts.rate_hz
    return DiscreteSet(options=opts, design=design, truth=truth, controllers=ctrls, checks=checks, x0_truth=x0t,
                       x0_design=x0d, initial_tip_m=float(truth.C[1] @ x0t + truth.D[1, 1] * f0),
                       noise_std_n=math.sqrt(cfg.noise_variance), noise_hold_steps=int(round(hold)),
                       sensor_range=rng, continuous_truth={}, initial_force_n=float(f0), truth_modal=rt.mm,
                       gates=gates, paper=paper, rig=rt, firmware_truth=firmware_truth, x0_firmware=x0f)


# The compiled plant (smartbeam_plant.h) keeps the FE modes up to this frequency, with the static residual of the
# rest and the electronics: 14 modes + 2 electronics blocks = 16 blocks, the size of the firmware's plant so far.
FIRMWARE_TRUTH_HZ = 5_000.0


SETTLING_RECORD_S = 5.0


def _open_loop(rate_hz: float):
    from .discretise import LAW_LINEAR, DiscreteController

    z = np.zeros(1)
    return DiscreteController(id="open", name="open", scenario="", rate_hz=rate_hz, law=LAW_LINEAR, amplitude_v=0.0,
                              on_start_step=0, on_stop_step=-1, u_max_v=1.0, y_max_v=1.0, F=np.eye(1), G=z, H=z,
                              J=z, P=np.zeros((1, 1)), Q=z, S=z)


def performance(dset, cfg, ctrl, plant=None, x0=None) -> dict:
    """The figures issue 15 compares with the continuous study, of the linear ``ctrl`` on ``plant`` (default the
    set's truth, at the case's damping): the 5 % settling time of the tip released from the initial field
    (unsaturated, as the study), its peak voltage, and the stationary tip std under the white-noise force over
    the open loop's (exact: the held-noise Lyapunov equation)."""
    from . import margins as Mg
    from .discretise import stationary_std
    from .metrics import settling_time
    from .realbeam import initial_response

    plant = dset.truth if plant is None else plant
    x0 = dset.x0_truth if x0 is None else x0
    if not Mg.is_stable(plant, ctrl):
        return {"stable": False}
    n = int(round(SETTLING_RECORD_S * plant.rate_hz))
    tip, u = initial_response(plant, ctrl, x0, dset.initial_force_n, n)
    s = stationary_std(plant, ctrl, dset.noise_hold_steps, cfg.noise_variance)
    s0 = stationary_std(plant, _open_loop(plant.rate_hz), dset.noise_hold_steps, cfg.noise_variance)
    if not (np.isfinite(s[0]) and np.isfinite(s0[0])):
        raise FloatingPointError(f"{ctrl.id}: the held-noise Lyapunov equation gave no finite tip std")
    return {"stable": True, "settling_5pct_s": settling_time(np.arange(n) * plant.ts_s, tip, 0.05),
            "peak_voltage_v": float(np.max(np.abs(u))), "tip_std_mm": float(s[0] * 1e3),
            "open_tip_std_mm": float(s0[0] * 1e3), "tip_std_ratio": float(s[0] / s0[0]), "voltage_std_v": float(s[1])}
