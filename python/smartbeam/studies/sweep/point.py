"""One design point of a sweep: the beam with the patch pair moved, its model metrics, the shipped designs at
that placement, their margins on the truth plant and their performance, optionally an as-built Monte Carlo.

Per point (one record; the columns of the table are its keys, nested ones joined by '.'):

* the model: ``f1_hz`` .. ``f4_hz``; the static coupling from the FE static solve (``static_sensor_v_per_v``:
  sensor voltage per actuator volt, ``static_tip_m_per_v``: tip displacement per actuator volt, the truth
  plant's static gains, which equal the FE model's for any cut-off); ``modes``: modes 1-4's Gramians, Hankel
  singular values and modal H2 norms; ``spillover_index`` (smartbeam.studies.sweep.placement);
* per controller id (the shipped robust design re-made for this placement: ``smartbeam.pipeline.discretise``
  as ``smartbeam codegen`` runs it, so a point's controller is the one that would ship for that beam):
  ``gate`` (passed), ``disk_alpha``, ``delay_margin_samples`` (the gate's margins,
  smartbeam.analysis.margins.loop_margins, on the truth plant at the case's residual damping), ``detune``
  (the Kalman sensor-noise factor of the ladder it took), and the white-noise performance on the truth plant:
  ``tip_std_mm`` and ``voltage_std_v`` (stationary, the force held as in the study) and ``reduction_db`` =
  20 log10(open-loop tip std / closed-loop tip std);
* with ``beams`` > 0, ``as_built``: the controller designed on this point's nominal beam closed around
  ``beams`` perturbed beams (smartbeam.studies.robustness, its scatter and seeds): fraction stable, alpha p5,
  fraction that meets the gate.

A point whose beam or design is refused (a case check, the gate's own errors) gets ``error`` instead of the
numbers: one bad corner of a grid does not stop the sweep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ...analysis.loops import stationary_std
from ...discrete.contract import Options
from ...discrete.plants import static_gains
from ...errors import SmartbeamError
from ...model.case import Case
from ..robustness.beam import Payload as BeamPayload
from ..robustness.beam import evaluate as evaluate_beam
from ..robustness.scatter import Scatter
from ..robustness.statistics import summarise
from .grid import Point
from .placement import modal_metrics, spillover_index


@dataclass(frozen=True)
class SweepPayload:
    """What every design point needs (sent once per worker): the base case, the controller ids, the options,
    the Monte Carlo's beams per point, seed and scatter."""

    case: Case
    controllers: tuple
    opts: Options
    beams: int = 0
    seed: int = 1
    scatter: Scatter = Scatter()


def placed_case(case: Case, start_m: float, length_m: float) -> Case:
    """``case`` with every patch (the collocated pair) at ``start_m`` with ``length_m`` (validated)."""
    return case.with_changes(patches=tuple(replace(p, start=start_m, length=length_m) for p in case.patches))


def _open_loop(ctrl):
    """``ctrl`` with its output gains zeroed: u = 0 always, the open loop on exactly the closed loop's plant."""
    return replace(ctrl, H=np.zeros_like(ctrl.H), J=np.zeros_like(ctrl.J))


def evaluate_point(payload: SweepPayload, point: Point) -> dict:
    """The record of ``point`` (module docstring)."""
    from ...control.studyconfig import study_config
    from ...model.build import build
    from ...pipeline import discretise

    rec: dict[str, Any] = {"index": point.index, "start_m": point.start_m, "length_m": point.length_m}
    try:
        case = placed_case(payload.case, point.start_m, point.length_m)
        bm = build(case)
        cfg = study_config(bm.case)
        dset = discretise(bm, cfg, payload.opts, ids=payload.controllers)
    except (SmartbeamError, RuntimeError) as exc:
        rec["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
        return rec
    f = bm.modal.frequencies_hz
    for i in range(min(4, f.size)):
        rec[f"f{i + 1}_hz"] = float(f[i])
    G = static_gains(dset.truth)
    rec["static_sensor_v_per_v"] = float(G[0, 0])
    rec["static_tip_m_per_v"] = float(G[1, 0])
    rec["modes"] = modal_metrics(bm.modal, 4)
    # the truth's modal model and its design index: the rig truth's (every FE mode to its cut-off) when the set
    # is the rig designs', whose compiled plant (dset.truth) also holds the electronics' blocks
    index = dset.rig.design_index if dset.rig is not None else dset.truth.design_index
    rec["spillover_index"] = spillover_index(dset.truth_modal, index)
    hold = dset.noise_hold_steps
    for cid in payload.controllers:
        ctrl, g = dset.controllers[cid], dset.gates[cid]
        m = g.margins
        c = {"gate": bool(g.passed), "stable": bool(m.stable),
             "disk_alpha": float(m.disk_alpha), "delay_margin_samples": _finite(m.delay_margin_samples),
             "detune": float(ctrl.info.get("detune", math.nan))}
        if m.stable:
            s_tip, s_u, _ = stationary_std(dset.truth, ctrl, hold, cfg.noise_variance)
            s_open = stationary_std(dset.truth, _open_loop(ctrl), hold, cfg.noise_variance)[0]
            c.update(tip_std_mm=float(s_tip * 1e3), voltage_std_v=float(s_u),
                     reduction_db=float(20.0 * math.log10(s_open / s_tip)))
        rec[cid] = c
    if payload.beams > 0:
        bp = BeamPayload(case=bm.case, scatter=payload.scatter, seed=payload.seed, opts=payload.opts,
                         controllers={cid: dset.controllers[cid] for cid in payload.controllers})
        summ = summarise([evaluate_beam(bp, i) for i in range(payload.beams)], bp.controllers)
        rec["as_built"] = {cid: {"beams": s["samples"], "fraction_stable": s["fraction_stable"],
                                 "alpha_p05": s.get("disk_alpha", {}).get("p05"),
                                 "fraction_meets_gate": s.get("fraction_meets_gate")} for cid, s in summ.items()}
    return rec


def _finite(v):
    return float(v) if v is not None and math.isfinite(v) else None


def evaluate_points(payload: SweepPayload, points) -> list:
    """The records of ``points`` (one task of the executor)."""
    return [evaluate_point(payload, p) for p in points]
