"""The discrete set in one call: both plants, every discrete design, their checks and gate results.

Designs on the design plant (:mod:`smartbeam.discrete.paper`, :mod:`smartbeam.discrete.robust`), judged on the
truth plant (:mod:`smartbeam.analysis.gate`); ``enforce`` refuses a set below the gate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from .analysis.gate import PlantVariants, gate
from .analysis.stability import check, continuous_truth_growth
from .control.designs import actuation_sign, design_scenario
from .control.studyconfig import StudyConfig
from .discrete.contract import DiscretePlant, Options
from .discrete.paper import discrete_cavf, discrete_cgvf, discrete_lqg
from .discrete.plants import (
    discrete_plant,
    sensor_range,
    truth_model,
    with_residual_damping,
)
from .discrete.robust import (
    DETUNE_LADDER,
    corrected_lqr_gain,
    estimator_cgvf_row,
    robust_cavf,
    robust_controller,
)
from .errors import CaseError, OptionError
from .ids import CONTROLLER_IDS, ID_PARTS, LAW_SIGN
from .model.modal import ModalModel

if TYPE_CHECKING:  # for the annotation only: discretise_rig imports discrete.rig when it is used
    from .discrete.rig import RigTruth


@dataclass(frozen=True)
class DiscreteSet:
    """Everything :func:`discretise` makes: the two plants, the controllers, their checks and gate results.

    Parameters
    ----------
    options : Options
        The options it was made with.
    design : DiscretePlant
        The design plant (the controllers' modes).
    truth : DiscretePlant
        The truth plant (every FE mode below the cut-off, statically corrected).
    controllers : dict
        Id -> DiscreteController, in CONTROLLER_IDS order.
    checks : dict
        Id -> (StabilityCheck with the design plant, StabilityCheck with the truth plant).
    x0_truth : numpy.ndarray
        The initial field on the truth modes, interleaved.
    x0_design : numpy.ndarray
        The initial field on the design modes, interleaved.
    initial_tip_m : float
        C_tip x0_truth [m].
    noise_std_n : float
        The white-noise force's standard deviation [N].
    noise_hold_steps : int
        The steps each noise sample is held.
    sensor_range : dict
        How Y_MAX was chosen.
    continuous_truth : dict, optional
        Id -> max Re s of the continuous design with the continuous truth plant [1/s] (linear designs only).
    initial_force_n : float, optional
        The tip force that holds the initial field, released at t = 0 [N].
    truth_modal : ModalModel, optional
        The truth plant's modal model (re-damping, reports).
    gates : dict, optional
        Id -> GateResult on the truth plant.
    paper : dict, optional
        Id -> the paper's design discretised (robust sets).
    rig : RigTruth, optional
        Rig designs: the :class:`smartbeam.discrete.rig.RigTruth` of ``truth``.
    gate_truth : DiscretePlant, optional
        Rig designs: the full rig truth the gate judged on (FE modes to [rig] truth_modes_hz).
    x0_gate_truth : numpy.ndarray, optional
        Rig designs: the initial field on ``gate_truth``.
    gate_plants : PlantVariants, optional
        Rig designs: the gate's plant variants (smartbeam.analysis.gate.plant_cache over ``rig``), kept so that
        a later judgement on the same plants (the report's PPF reference) does not build them again.
    """

    options: Options
    design: DiscretePlant
    truth: DiscretePlant
    controllers: dict            # id -> DiscreteController (CONTROLLER_IDS order)
    checks: dict                 # id -> (design check, truth check)
    x0_truth: np.ndarray         # initial field on the truth modes, interleaved
    x0_design: np.ndarray        # initial field on the design modes, interleaved
    initial_tip_m: float         # C_tip x0_truth
    noise_std_n: float
    noise_hold_steps: int
    sensor_range: dict           # how Y_MAX was chosen
    continuous_truth: dict = field(default_factory=dict)   # id -> max Re s of the continuous design with the
                                                           # continuous truth plant [1/s] (linear designs only)
    initial_force_n: float = 0.0  # the tip force that holds the initial field, released at t = 0 [N]
    truth_modal: ModalModel | None = None                  # the truth plant's modal model (re-damping, reports)
    gates: dict = field(default_factory=dict)              # id -> margins.GateResult on the truth plant
    paper: dict = field(default_factory=dict)              # id -> the paper's design discretised (robust sets)
    rig: RigTruth | None = None                            # rig designs: the discrete.rig.RigTruth of `truth`
    gate_truth: DiscretePlant | None = None                # rig designs: the full rig truth the gate judged on
    x0_gate_truth: np.ndarray | None = None                # (FE modes to [rig] truth_modes_hz), its initial field
    gate_plants: PlantVariants | None = None               # rig designs: the gate's plant variants

    def truth_at(self, zeta: float) -> DiscretePlant:
        """The truth plant with another residual damping (the design modes keep theirs).

        Parameters
        ----------
        zeta : float
            The damping ratio of every mode that is not a design mode.

        Returns
        -------
        DiscretePlant
            The re-damped truth plant.
        """
        if self.rig is not None:
            return self.rig.plant(zeta)
        assert self.truth_modal is not None, "discretise() keeps the truth plant's modal model in every set"
        return with_residual_damping(self.truth, self.truth_modal, zeta)



def _paper_controller(bm, c, name, design, cfg, opts, cid, scenario, y_max):
    if name.startswith("LQG"):
        return discrete_lqg(bm.ss, c, design, cfg, opts, cid, scenario, y_max)
    if name == "CGVF":
        return discrete_cgvf(bm.ss, c, design, cfg, opts, cid, scenario, y_max)
    return discrete_cavf(bm.ss, c, design, cfg, opts, cid, scenario, y_max)



def _robust_controller(bm, c, name, design, cfg, opts, cid, scenario, y_max, params, detune):
    if name.startswith("LQG"):
        K, linfo = corrected_lqr_gain(bm.ss, c, design, params)
        return robust_controller(bm.ss, name, -K[0], design, cfg, opts, cid, scenario, y_max, detune,
                                 info={**linfo, "K_continuous": np.asarray(c.K)})
    if name == "CGVF":
        gain = float(c.weights["G"])
        return robust_controller(
            bm.ss, "CGVF", estimator_cgvf_row(bm.ss, gain), design, cfg, opts, cid, scenario, y_max, detune,
            extra_desc=(f"CGVF on the estimated sensor velocity: u = -s G c' eta^', G = {gain:g} V/(V/s), "
                        f"s = {actuation_sign(bm.ss):+g} (the paper's differentiated sensor is unstable on the real "
                        "beam: its 3297 Hz extensional mode is anti-collocated).",),
            info={"gain": gain, "velocity_source": "estimator"})
    if c.filter != "ideal":
        # a band-pass on the sensor: no estimator to correct; the paper's discretisation
        return discrete_cavf(bm.ss, c, design, cfg, opts, cid, scenario, y_max)
    return robust_cavf(bm.ss, c, design, cfg, opts, cid, scenario, y_max, detune)



def _continuous_designs(bm, cfg: StudyConfig, ids):
    """(id, loop name, scenario, continuous design) of each id of ``ids`` in CONTROLLER_IDS order, each
    scenario's designs made once, when its first id comes."""
    designs: dict = {}
    for cid in CONTROLLER_IDS:
        if cid not in ids:
            continue
        name, scenario = ID_PARTS[cid]
        if scenario not in designs:
            designs[scenario] = design_scenario(bm.ss, cfg.designs[scenario], cfg)
        yield cid, name, scenario, designs[scenario][name]


def discretise(bm, cfg: StudyConfig, opts: Options, ids=CONTROLLER_IDS) -> DiscreteSet:
    """Every discrete design of ``ids`` (controller ids), both plants, their checks and their gate results.

    ``opts.designs == "robust"`` (default): the shipped designs on the statically corrected model, each
    estimator at the smallest sensor-noise factor of :data:`DETUNE_LADDER` whose loop passes the margin gate on
    the truth plant (or at ``opts.kalman_detune``); the paper's designs, discretised, are kept beside them in
    ``paper`` for the reports.  ``"paper"``: the paper's designs only (lqrd/kalmd of the continuous ones, CGVF on
    the differentiated sensor).

    Parameters
    ----------
    bm : BeamModel
        The model (:func:`smartbeam.build`).
    cfg : StudyConfig
        The study configuration (the designs' parameters, the initial field, the noise).
    opts : Options
        The discretisation options (validated here).
    ids : iterable of str, optional
        The controller ids to make; default all.

    Returns
    -------
    DiscreteSet
        The set; nothing refused here (:func:`enforce` does that).

    Raises
    ------
    CaseError
        A case the truth plant cannot be built for (no residual damping).
    OptionError
        An option out of range.
    """
    from .model.statics import static_correction, static_tip_force_shape

    opts = opts.validate()
    if not bm.case.residual_damping > 0:
        raise CaseError("modal.residual_damping", bm.case.residual_damping,
                        "must be > 0 for the truth plant: undamped residual modes have no stationary response and "
                        "every loop would be marginal on them")
    hold = cfg.noise_hold * opts.rate_hz
    if abs(hold - round(hold)) > 1e-6 or round(hold) < 1:
        raise OptionError("--rate", opts.rate_hz,
                          f"must make the noise hold study.noise_hold = {cfg.noise_hold:g} s a whole number of steps")
    unknown = [i for i in ids if i not in CONTROLLER_IDS]
    if unknown:
        raise OptionError("--controllers", ",".join(unknown), f"unknown; allowed: {', '.join(CONTROLLER_IDS)}")
    if opts.designs == "rig":
        return discretise_rig(bm, cfg, opts, ids)
    # The design plant is the model the designs are made on: the statically corrected one for the robust designs,
    # the paper's own (uncorrected) 4-mode model for the paper's designs.
    design = discrete_plant(bm.modal, opts.rate_hz, "design",
                            D=static_correction(bm.fe, bm.modal) if opts.designs != "paper" else None)
    tmm, index = truth_model(bm.case, bm.fe, bm.modes, bm.modal, opts.truth_cutoff_hz)
    truth = discrete_plant(tmm, opts.rate_hz, "truth", design_index=index, D=static_correction(bm.fe, tmm))
    q, f0 = static_tip_force_shape(bm.fe, cfg.initial_tip)
    Mq = bm.fe.M @ q
    x0t = np.zeros(truth.nx)
    x0t[0::2] = tmm.shapes.T @ Mq
    x0t[2 * np.flatnonzero(index >= 0)] = bm.modal.shapes.T @ Mq    # design modes: exactly the study's projection
    x0d = np.zeros(design.nx)
    x0d[0::2] = bm.modal.shapes.T @ Mq
    rng = sensor_range(truth, x0t, cfg, f0)
    y_max = rng["y_max_v"]

    from .model.statespace import state_space

    ss_truth = state_space(tmm)
    plants = {}

    def truth_at(z):
        if z not in plants:
            plants[z] = with_residual_damping(truth, tmm, z)
        return plants[z]

    paper_design = discrete_plant(bm.modal, opts.rate_hz, "design")
    zeta_case = float(bm.case.residual_damping)
    ctrls, checks, cont, gates, paper = {}, {}, {}, {}, {}
    for cid, name, scenario, c in _continuous_designs(bm, cfg, ids):
        pc = _paper_controller(bm, c, name, design if opts.designs == "paper" else paper_design, cfg, opts, cid,
                               scenario, y_max)
        if opts.designs == "paper":
            dc = pc
            g = gate(truth_at, dc, zeta_case, delay_samples=opts.delay_samples)
        else:
            paper[cid] = pc
            ladder = DETUNE_LADDER if opts.kalman_detune is None else (float(opts.kalman_detune),)
            for detune in ladder:
                dc = _robust_controller(bm, c, name, design, cfg, opts, cid, scenario, y_max,
                                        cfg.designs[scenario], detune)
                g = gate(truth_at, dc, zeta_case, delay_samples=opts.delay_samples)
                if g.passed:
                    break
        ctrls[cid] = dc
        gates[cid] = g
        checks[cid] = (check(design, dc), check(truth, dc, opts.delay_samples))
        gc = continuous_truth_growth(ss_truth, c, float(truth.D[0, 0]))
        if gc is not None:
            cont[cid] = gc
    return DiscreteSet(options=opts, design=design, truth=truth, controllers=ctrls, checks=checks, x0_truth=x0t,
                       x0_design=x0d, initial_tip_m=float(truth.C[1] @ x0t + truth.D[1, 1] * f0),
                       noise_std_n=math.sqrt(cfg.noise_variance), noise_hold_steps=int(round(hold)),
                       sensor_range=rng, continuous_truth=cont, initial_force_n=float(f0), truth_modal=tmm,
                       gates=gates, paper=paper)



def enforce(dset: DiscreteSet, override_gate: bool = False) -> None:
    """Refuse a set with a loop unstable with the design plant, or below the margin gate on the truth plant.

    Parameters
    ----------
    dset : DiscreteSet
        The set.
    override_gate : bool, optional
        Accept loops below the gate (never an unstable design loop).

    Raises
    ------
    StabilityError
        Naming the margin that fails, by how much and where.
    """
    from .errors import StabilityError

    bad_design = [d for d, _ in dset.checks.values() if not d.stable]
    if bad_design:
        raise StabilityError(f"refused: unstable with the design plant (the {dset.design.n_modes}-mode model):\n" +
                             "\n".join("  - " + c.verdict() for c in bad_design), bad_design)
    bad = [g for g in dset.gates.values() if not g.passed]
    if bad and not override_gate:
        where = ("the rig truth plant (discrete.rig: FE modes, static residual, electronics" if dset.rig is not None
                 else f"the truth plant (every FE mode below {dset.options.truth_cutoff_hz:g} Hz, statically corrected")
        raise StabilityError(
            f"refused: below the margin gate on {where}; gate: disk margin alpha >= "
            f"{bad[0].spec.min_disk_alpha:g}, delay margin >= {bad[0].spec.min_delay_samples:g} samples, stable for "
            f"residual damping {min(bad[0].spec.damping):g} to {max(bad[0].spec.damping):g}); pass --override-gate "
            "to generate anyway (the headers then say so):\n" +
            "\n".join(f"  - {g.controller}: " + "; ".join(g.failures) for g in bad), bad)


# --------------------------------------------------------------------------------------------------------------
# The rig designs (issue 15): the first candidate of each id passing the rig gate
# --------------------------------------------------------------------------------------------------------------

def pick(bm, cfg, rig, rate_hz: float, cid: str, continuous, y_max: float, plant_at, case_damping: float,
         candidates=None):
    """The first candidate for ``cid`` passing the rig gate, else the last one tried with its failing gate.

    Codegen then refuses a candidate with a failing gate.

    Parameters
    ----------
    bm : BeamModel
        The model (:func:`smartbeam.build`).
    cfg : StudyConfig
        The study configuration.
    rig : Rig
        The rig's configuration (:func:`smartbeam.discrete.rig.rig_config`).
    rate_hz : float
        The sample rate [Hz].
    cid : str
        The controller id.
    continuous : LinearController
        The study's continuous design of that id, for its weights.
    y_max : float
        The sensor's range [V].
    plant_at : callable
        ``plant_at(zeta, scale)`` -> the rig truth plant (:func:`smartbeam.analysis.gate.plant_cache`).
    case_damping : float
        The case's residual damping ratio [-].
    candidates : sequence of ShapedSpec, optional
        The candidates to try, in order; default ``CANDIDATES[cid]``.

    Returns
    -------
    ctrl : DiscreteController
        The controller.
    gate : RigGateResult
        Its gate result.
    tried : tuple
        [(spec, passed)] for every candidate tried.
    """
    from .analysis.gate import rig_gate
    from .discrete.shaped import CANDIDATES, build

    tried = []
    ctrl = g = None
    for spec in (candidates or CANDIDATES[cid]):
        ctrl = build(bm, cfg, rig, rate_hz, cid, spec, continuous, y_max)
        g = rig_gate(plant_at, ctrl, case_damping)
        tried.append((spec, g.passed))
        if g.passed:
            break
    assert ctrl is not None, f"{cid}: no rig candidate to try"  # CANDIDATES has some for every id
    ctrl.info["candidates_tried"] = tuple(tried)
    return ctrl, g, tuple(tried)


def initial_field(bm, cfg, rt):
    """The initial field of a rig plant and the tip force that holds it.

    The beam held by the tip force f0 that gives the case's initial tip displacement, released at t = 0
    (smartbeam.discretise's initial field), the electronics at rest on it (the sensor's DC block has blocked
    the static voltage).

    Parameters
    ----------
    bm : BeamModel
        The model (:func:`smartbeam.build`).
    cfg : StudyConfig
        The study configuration (its initial tip displacement).
    rt : RigTruth
        The rig plant whose block coordinates ``x0`` is in.

    Returns
    -------
    x0 : numpy.ndarray
        The initial state in the block plant's coordinates of ``rt``.
    f0 : float
        The tip force [N].
    """
    from .model.statics import static_tip_force_shape

    q, f0 = static_tip_force_shape(bm.fe, cfg.initial_tip)
    Mq = bm.fe.M @ q
    x0 = np.zeros(2 * rt.mm.n_modes)
    x0[0::2] = rt.mm.shapes.T @ Mq
    sel = np.flatnonzero(rt.design_index >= 0)
    x0[2 * sel] = bm.modal.shapes[:, rt.design_index[sel]].T @ Mq    # the design modes: the study's projection
    return rt.initial_block_state(x0, f0), float(f0)


def discretise_rig(bm, cfg, opts, ids, progress=None):
    """The DiscreteSet of the rig designs.

    ``gate_truth`` = the rig truth plant (discrete.rig: the FE modes to the [rig] table's truth_modes_hz, the
    static residual, the electronics) at the case's damping, which the gate judges (``rig.plant(zeta)`` at
    other dampings); ``truth`` = the plant the headers, the firmware and the reference loop carry: the same rig
    truth with the FE modes to FIRMWARE_TRUTH_HZ and the static residual of the rest (16 blocks; the same
    margins within 0.01, tests/test_rig_gate.py); ``design`` = the rig design plant (the design modes, the
    static residual of the rest, the electronics); each id's first candidate passing the gate (:func:`pick`),
    the paper's designs beside them.

    Parameters
    ----------
    bm : BeamModel
        The model (:func:`smartbeam.build`).
    cfg : StudyConfig
        The study configuration (the designs' parameters, the initial field, the noise).
    opts : Options
        The discretisation options.
    ids : collection of str
        The controller ids to make.
    progress : callable, optional
        Called with a one-line message as each id is judged.

    Returns
    -------
    DiscreteSet
        The rig designs, their checks and gate results.
    """
    import math

    from .analysis.gate import plant_cache, rig_gate
    from .discrete.plants import discrete_plant, sensor_range
    from .discrete.rig import RigTruth, rig_config, rig_truth
    from .discrete.shaped import CANDIDATES
    from .model.statics import static_correction

    rig = rig_config(bm.case)
    rt = rig_truth(bm, opts.rate_hz, rig)
    plant_at = plant_cache(rt)
    full = plant_at(float(bm.case.residual_damping))
    dm = RigTruth(mm=bm.modal, D_static=static_correction(bm.fe, bm.modal), design_index=np.arange(bm.modal.n_modes),
                  rig=rig, rate_hz=float(opts.rate_hz), zeta_case=float(bm.case.residual_damping))
    design = dm.plant(name="design")
    from dataclasses import replace as _replace
    fw_rig = _replace(rig, truth_modes_hz=min(rig.truth_modes_hz, FIRMWARE_TRUTH_HZ))
    fw = rig_truth(bm, opts.rate_hz, fw_rig)
    truth = fw.plant(name="truth")
    x0g, f0 = initial_field(bm, cfg, rt)
    x0d, _ = initial_field(bm, cfg, dm)
    x0t, _ = initial_field(bm, cfg, fw)
    rng = sensor_range(full, x0g, cfg, f0)
    y_max = rng["y_max_v"]
    paper_design = discrete_plant(bm.modal, opts.rate_hz, "design")
    ladder_design = discrete_plant(bm.modal, opts.rate_hz, "design", D=static_correction(bm.fe, bm.modal))
    zc = float(bm.case.residual_damping)
    ctrls, checks, gates, paper = {}, {}, {}, {}
    for cid, name, scenario, c in _continuous_designs(bm, cfg, ids):
        paper[cid] = _paper_controller(bm, c, name, paper_design, cfg, opts, cid, scenario, y_max)
        if cid in CANDIDATES:
            dc, g, _ = pick(bm, cfg, rig, opts.rate_hz, cid, c, y_max, plant_at, zc)
        else:   # CAVF: the ladder's estimator, the sign law
            dc = _robust_controller(bm, c, name, ladder_design, cfg, opts, cid, scenario, y_max,
                                    cfg.designs[scenario], 1.0)
            if rig.highpass_hz > 0 and dc.law == LAW_SIGN and dc.on_start_step == 0:
                # A DC-blocked sensor reads 0 V in the held initial field (the high-pass has settled on it), so the
                # sign law has nothing to act on at step 0: in exact arithmetic v_0 = 0 and u_0 = 0.  In floating
                # point v_0 is a rounding residue (1e-15 V of +-19 V terms) whose sign, and so a full +-A step,
                # depends on the summation order.  The window opens at the first sample that carries the motion (for
                # the white-noise design too: it may be run from the initial field, and from rest v_0 = 0 anyway).
                dc = replace(dc, on_start_step=1, description=dc.description + (
                    "On from step 1: the DC-blocked sensor's first sample of the held initial field is 0 V.",))
            g = rig_gate(plant_at, dc, zc)
        ctrls[cid] = dc
        gates[cid] = g
        checks[cid] = (check(design, dc), check(truth, dc, opts.delay_samples))
        if progress:
            progress(f"rig designs: {cid} {'passes' if g.passed else 'FAILS'} the gate")
    hold = cfg.noise_hold * opts.rate_hz
    return DiscreteSet(options=opts, design=design, truth=truth, controllers=ctrls, checks=checks, x0_truth=x0t,
                       x0_design=x0d, initial_tip_m=float(truth.C[1] @ x0t + truth.D[1, 1] * f0),
                       noise_std_n=math.sqrt(cfg.noise_variance), noise_hold_steps=int(round(hold)),
                       sensor_range=rng, continuous_truth={}, initial_force_n=float(f0), truth_modal=rt.mm,
                       gates=gates, paper=paper, rig=rt, gate_truth=full, x0_gate_truth=x0g, gate_plants=plant_at)


# The compiled plant (smartbeam_plant.h) keeps the FE modes up to this frequency, with the static residual of the
# rest and the electronics: 14 modes + 2 electronics blocks = 16 blocks, the size of the firmware's plant so far.
FIRMWARE_TRUTH_HZ = 5_000.0


