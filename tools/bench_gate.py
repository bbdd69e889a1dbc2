#!/usr/bin/env python3
"""Benchmark of the margin gate (smartbeam.analysis.gate.gate) on the eight default controllers of the built-in case.

Command (from the repository root, the package installed with ``bash tools/setup.sh``)::

    python3 tools/bench_gate.py                       # table on stdout, JSON in build/bench/bench_gate.json
    python3 tools/bench_gate.py --repeats 5 --out FILE.json

Measured, BLAS pinned to one thread (threadpoolctl: these are 10-40-state problems, where a second BLAS thread
only costs), each the median of ``--repeats`` runs, on a truth plant and a set designed once beforehand::

    PYTHONPATH=python OPENBLAS_NUM_THREADS=1 OPENBLAS_CORETYPE=Haswell python3 tools/bench_gate.py

* ``rig gate`` (issue 15, codegen's default): ``analysis.gate.rig_gate`` for all eight controllers on the rig truth
  plant (disk margin, gain interval, delay margin and the actuator gains x0.5/x2 at the case's damping and at six
  residual dampings 0.05-2 %, frequencies x0.95/x1.05: nine plants, built once beforehand; each run starts from a
  fresh ``PlantVariants`` holding those plants, so the plants' grid responses, which the gate shares between the
  controllers, are made inside the timed run, as ``discretise`` makes them once);
* ``rig margins``: ``margins.loop_margins`` alone for the six linear loops on the rig truth at the case's
  damping (one of the gate's nine plants), each with its own grid response;
* ``python-control, rig``: ``control.disk_margins`` (0.10.2) of those six loops on the same frequency grids, the
  loop built as a python-control discrete StateSpace (``series`` of plant and controller), for the disk margin
  alone: the obvious library alternative for the most expensive of the gate's margins (at most three runs: 0.7 s
  a loop);
* ``gate``: ``margins.gate`` (issue 7's) for all eight controllers (six linear: disk margin, gain interval, delay margin at
  the case's residual damping and stability over the nine residual dampings of the sweep; two sign laws: their
  linear parts), the plants of the sweep built once and shared, as ``discretise`` shares them;
* ``margins`` and ``python-control``: the same pair as on the rig, on the 16-block truth plant the headers carry.
"""

from __future__ import annotations

import argparse
import platform
import sys

import numpy as np
from threadpoolctl import threadpool_limits

from benchutil import median_time, write_json  # tools/benchutil.py beside this script
from smartbeam.analysis.gate import GATE_DAMPING, PlantVariants, RigGateSpec, gate, plant_cache, rig_gate
from smartbeam.analysis.loops import controller_matrices, grid, plant_matrices
from smartbeam.analysis.margins import loop_margins
from smartbeam.discrete.contract import Options
from smartbeam.ids import LAW_LINEAR
from smartbeam.pipeline import discretise


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default="build/bench/bench_gate.json")
    args = ap.parse_args(argv)

    import control

    from smartbeam.model.build import build
    from smartbeam.control.studyconfig import study_config

    with threadpool_limits(limits=1):
        bm = build()
        cfg = study_config(bm.case)
        ds = discretise(bm, cfg, Options())
        zeta = float(bm.case.residual_damping)
        ctrls = list(ds.controllers.values())
        linear = [c for c in ctrls if c.law == LAW_LINEAR]
        plants = {}

        def truth_at(z):
            if z not in plants:
                plants[z] = ds.truth_at(z)
            return plants[z]

        for z in (*GATE_DAMPING, zeta):
            truth_at(z)

        t_gate, gates = median_time(lambda: [gate(truth_at, c, zeta) for c in ctrls], args.repeats)
        sp = RigGateSpec()
        rig_at = plant_cache(ds.rig)
        for z in (zeta, *sp.damping):
            rig_at(z, 1.0)
        for f in sp.freq_scales:
            rig_at(sp.freq_damping, f)
        built = rig_at.plants

        def rig_all():
            fresh = PlantVariants(ds.rig, built)      # the plants built, their grid responses not yet
            return [rig_gate(fresh, c, zeta) for c in ctrls]

        t_rig, rgates = median_time(rig_all, args.repeats)
        t_marg, margins = median_time(lambda: [loop_margins(ds.truth, c) for c in linear], args.repeats)
        rig_plant = rig_at(zeta, 1.0)
        t_rmarg, rmargins = median_time(lambda: [loop_margins(rig_plant, c) for c in linear], args.repeats)

        def pc_loops(plant):
            Ap, Bp, Cp = plant_matrices(plant)
            P = control.ss(Ap, Bp[:, 0:1], Cp[0:1], np.zeros((1, 1)), plant.ts_s)
            out = []
            for c in linear:
                Ak, Bk, Ck, Dk = controller_matrices(c)
                K = control.ss(Ak, Bk, Ck, Dk, plant.ts_s)
                out.append((control.series(P, -K), grid(plant, [c]) / plant.ts_s))   # L = -K P
            return out

        loops, rloops = pc_loops(ds.truth), pc_loops(rig_plant)

        def pc(ls):
            return [control.disk_margins(L, w, skew=0.0)[0] for L, w in ls]

        t_pc, dms = median_time(lambda: pc(loops), args.repeats)
        t_rpc, rdms = median_time(lambda: pc(rloops), min(args.repeats, 3))

    def agree(ms, ds_):
        return max(abs(m.disk_alpha - float(np.min(d))) / m.disk_alpha for m, d in zip(ms, ds_))

    rows = {"rig_gate_all_eight_s": t_rig, "rig_all_passed": all(g.passed for g in rgates),
            "rig_loop_margins_six_s": t_rmarg, "rig_python_control_disk_margins_six_s": t_rpc,
            "rig_ratio_python_control_over_ours": t_rpc / t_rmarg, "rig_disk_margin_relative_difference":
            agree(rmargins, rdms), "gate_all_eight_s": t_gate, "loop_margins_six_s": t_marg,
            "python_control_disk_margins_six_s": t_pc, "ratio_python_control_over_ours": t_pc / t_marg,
            "disk_margin_relative_difference": agree(margins, dms), "all_passed": all(g.passed for g in gates),
            "repeats": args.repeats, "grid_points": [int(w.size) for _, w in loops],
            "rig_grid_points": [int(w.size) for _, w in rloops], "python": sys.version.split()[0],
            "control": control.__version__, "machine": platform.machine(), "blas_threads": 1}
    print(f"rig gate, all eight controllers:            {t_rig * 1e3:8.1f} ms (all passed: {rows['rig_all_passed']})")
    print(f"rig loop_margins, six linear loops:         {t_rmarg * 1e3:8.1f} ms")
    print(f"python-control disk_margins, same loops:    {t_rpc * 1e3:8.1f} ms  "
          f"({t_rpc / t_rmarg:.1f}x ours; disk margins agree to {rows['rig_disk_margin_relative_difference']:.1e} "
          f"relative: ours refine the peak)")
    print(f"issue-7 gate, all eight controllers:        {t_gate * 1e3:8.1f} ms (all passed: {rows['all_passed']})")
    print(f"loop_margins, six linear loops:             {t_marg * 1e3:8.1f} ms")
    print(f"python-control disk_margins, same loops:    {t_pc * 1e3:8.1f} ms  "
          f"({t_pc / t_marg:.1f}x ours; disk margins agree to {rows['disk_margin_relative_difference']:.1e} "
          f"relative)")
    print(f"written {write_json(args.out, rows)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
