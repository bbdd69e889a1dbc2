"""One as-built beam: its draw, its FE model, its truth plant, every nominal controller closed around it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...analysis.margins import batch_margins
from ...analysis.stability import check
from ...discrete.plants import truth_plant
from ...ids import LAW_SIGN
from ...model.case import Case
from .scatter import Scatter, apply, draw, mc_elements


@dataclass(frozen=True)
class Payload:
    """What every sample needs (picklable, sent once per worker): the nominal case, the scatter, the seed, the
    discretisation options and the nominal controllers (id -> DiscreteController)."""

    case: Case
    scatter: Scatter
    seed: int
    opts: object
    controllers: dict


def perturbed_truth_plant(bm, opts, factors=None, amplifier_gain: float = 1.0):
    """The discrete truth plant of ``bm`` (:func:`smartbeam.discrete.plants.truth_plant`: every FE mode up to
    ``opts``' cut-off, statically corrected, at its rate) with each mode's damping ratio multiplied by
    ``factors(n_modes)`` (None: the case's ratios), in one modal solve.  For the rig designs (``opts.designs ==
    "rig"``) the rig truth (:mod:`smartbeam.discrete.rig`: the FE modes to the [rig] table's cut-off, the
    electronics) with the amplifier gain times ``amplifier_gain``, as the gate judges it."""
    if opts.designs == "rig":
        from dataclasses import replace

        from ...discrete.rig import rig_config, rig_truth

        rig = rig_config(bm.case)
        rt = rig_truth(bm, opts.rate_hz, replace(rig, amplifier_gain=rig.amplifier_gain * amplifier_gain))
        if factors is not None:
            rt = replace(rt, mm=replace(rt.mm, zeta=np.asarray(rt.mm.zeta, dtype=float) * factors(rt.mm.n_modes)))
        return rt.plant(name="truth")
    return truth_plant(bm, opts, damping_factors=factors)


def _finite(v):
    return float(v) if v is not None and math.isfinite(v) else None


def close_loops(plant, controllers: dict) -> dict:
    """id -> verdict record of every controller closed around ``plant``.  A linear law
    (:func:`smartbeam.analysis.margins.batch_margins`): ``stable``, ``max_radius`` (the largest closed-loop pole
    radius), ``disk_alpha`` (balanced, at the actuator input; 0 for an unstable loop), ``disk_freq_hz``,
    ``delay_margin_samples`` (0 for an unstable loop, JSON null for infinite: no gain crossover); an unstable
    loop also names its worst pole (``unstable_pole_hz``) and the open-loop pole nearest to it.  The sign law:
    ``stable`` of its linear parts only (``linear_parts_only``), no margins."""
    linear = {cid: c for cid, c in controllers.items() if c.law != LAW_SIGN}
    lin = batch_margins(plant, linear)
    out: dict[str, dict] = {}
    for cid, ctrl in controllers.items():
        if ctrl.law == LAW_SIGN:
            chk = check(plant, ctrl)
            out[cid] = {"stable": bool(chk.stable), "max_radius": float(chk.max_radius), "linear_parts_only": True}
            continue
        m = lin[cid]
        if not m.stable:
            worst = check(plant, ctrl).unstable[0]     # which pole, near which mode: the report's diagnosis
            out[cid] = {"stable": False, "max_radius": m.max_radius, "disk_alpha": 0.0, "disk_freq_hz": None,
                        "delay_margin_samples": 0.0, "unstable_pole_hz": float(worst.freq_hz),
                        "nearest_open_loop_pole": worst.nearest}
        else:
            out[cid] = {"stable": True, "max_radius": m.max_radius, "disk_alpha": m.disk_alpha,
                        "disk_freq_hz": m.disk_freq_hz, "delay_margin_samples": _finite(m.delay_margin_samples)}
    return out


def evaluate(payload: Payload, index: int) -> dict:
    """Sample ``index``: draw, build the beam, its truth plant, close every controller.  index = -1 is the
    nominal beam on the run's mesh (no draw)."""
    from ...model.build import build

    case, sc = payload.case, payload.scatter
    if index < 0:
        pcase = case.with_changes(elements=mc_elements(case, sc))
        pert = None
    else:
        pert = draw(sc, payload.seed, index, len(case.patches))
        pcase = apply(case, pert, sc)
    bm = build(pcase)
    drawn = []

    def factors(n):
        f = np.ones(n) if pert is None or sc.damping_log == 0.0 else pert.damping_factors(n, sc)
        drawn.append(f)
        return f

    plant = perturbed_truth_plant(bm, payload.opts, factors, 1.0 if pert is None else pert.amplifier_gain)
    rec = {"index": index, "elements": pcase.elements, "truth_modes": int(plant.n_modes),
           "f1_hz": float(plant.freq_hz[0]), "loops": close_loops(plant, payload.controllers)}
    if pert is not None:
        rec["draw"] = {"core": {"E": pert.core[0], "rho": pert.core[1], "thickness": pert.core[2]},
                       "patches": {p.name: {"cE": d[0], "rho": d[1], "thickness": d[2],
                                            "offset_m": q.start - p.start, "offset_drawn_m": d[3]}
                                   for p, q, d in zip(case.patches, pcase.patches, pert.patches)},
                       "damping": drawn[0].tolist(),
                       "piezo_d": {p.name: f for p, f in zip(case.patches, pert.piezo_d)},
                       "amplifier_gain": pert.amplifier_gain}
    return rec


def evaluate_chunk(payload: Payload, indices) -> list:
    """The records of ``indices`` (one task of the executor: smartbeam.studies.executor)."""
    return [evaluate(payload, int(i)) for i in indices]


def nominal_set(case=None, opts=None):
    """The nominal beam and its discrete set (the default controllers, codegen's)."""
    from ...control.studyconfig import study_config
    from ...discrete.contract import Options
    from ...model.build import build
    from ...pipeline import discretise

    bm = build(case)
    cfg = study_config(bm.case)
    return bm, discretise(bm, cfg, opts or Options())
