#!/usr/bin/env python3
"""What the discrete firmware loops do against the truth plant, beside the continuous study, per controller.

    python3 tools/firmware_vs_study.py [--seeds 10] [--json build/firmware_vs_study.json]

For each controller of both scenarios: the continuous study's figure (smartbeam.studies.study, 4-mode design plant),
the discrete loop at the codegen rate on the same design plant (smartbeam.discrete.reference), and the compiled
firmware (smartbeam._firmware, double) on the truth plant (every FE mode below the cut-off, residual modes at the
case's residual damping).  Initial field: 5 % settling time and peak voltage; white noise: tip and voltage
standard deviations over the records after their first tenth (as smartbeam-loop reports them), mean over seeds.
Then the truth-plant verdict of each loop (the same controllers) as the residual damping (an assumed number)
varies.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from benchutil import write_json  # tools/benchutil.py beside this script
from smartbeam import _firmware
from smartbeam.discrete.reference import run_scenario
from smartbeam.discrete.contract import Options
from smartbeam.pipeline import discretise
from smartbeam.control.metrics import settling_time, slowest_period_s
from smartbeam.model.build import build
from smartbeam.studies.study import run_study
from smartbeam.control.studyconfig import study_config

NAMES = {"LQG-x": "lqg_x", "LQG-y": "lqg_y", "CGVF": "cgvf", "CAVF": "cavf"}
SCEN = {"initial": "initial", "white-noise": "white_noise"}


def figures(t, tip, u, scenario, quiet_s):
    if scenario == "initial":
        return {"settling_5pct_s": settling_time(t, tip, 0.05, quiet_s=quiet_s),
                "peak_voltage_v": float(np.max(np.abs(u)))}
    k = tip.size // 10
    return {"tip_std_mm": float(tip[k:].std() * 1e3), "voltage_std_v": float(u[k:].std())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--json", default="build/firmware_vs_study.json")
    args = ap.parse_args(argv)

    bm = build(None)
    quiet = slowest_period_s(bm.ss.omega)  # settled: inside the band for a period of the slowest mode
    cfg = study_config(bm.case)
    study = run_study(bm, cfg, ambiguities=False).metrics
    dset = discretise(bm, cfg, Options().validate())
    n = int(round(2.0 * dset.truth.rate_hz))
    rows = []
    for name, base in NAMES.items():
        for sc, sid in SCEN.items():
            cid = f"{base}_{sid}"
            seeds = [1] if sc == "initial" else list(range(1, args.seeds + 1))
            des, fw = [], []
            for s in seeds:
                r = run_scenario(dset, cid, sc, n, seed=s, plant="design")
                des.append(figures(r.t, r.tip, r.u, sc, quiet))
                t, tip, sensor, u, fault = _firmware.closed_loop(name, sc, seed=s if sc != "initial" else None,
                                                                 n_steps=n, dtype="float64")
                fw.append(figures(np.asarray(t), np.asarray(tip), np.asarray(u), sc, quiet))
            keys = des[0].keys()
            row = {"controller": name, "scenario": sc, "truth_stable": bool(dset.checks[cid][1].stable)}
            for k in keys:
                row[k] = {"study": study[name].get(k), "discrete_design": float(np.mean([d[k] for d in des])),
                          "firmware_truth": float(np.mean([f[k] for f in fw]))}
            rows.append(row)
    print(f"{'loop':6s} {'scenario':12s} {'figure':16s} {'study':>10s} {'discrete':>10s} {'firmware':>10s}  truth plant")
    for r in rows:
        for k, v in r.items():
            if isinstance(v, dict):
                print(f"{r['controller']:6s} {r['scenario']:12s} {k:16s} {v['study']:10.3f} {v['discrete_design']:10.3f} "
                      f"{v['firmware_truth']:10.3f}  {'stable' if r['truth_stable'] else 'UNSTABLE'}")

    from smartbeam.analysis.stability import check

    sens = []
    for zr in (0.001, 0.002, 0.005, 0.01, 0.02):  # 0 is refused: no stationary response
        pl = dset.truth_at(zr)
        chk = {cid: check(pl, c) for cid, c in dset.controllers.items()}
        sens.append({"residual_damping": zr, **{cid: {"stable": bool(c.stable), "radius": float(c.max_radius)}
                                                 for cid, c in chk.items()}})
    print("\ntruth-plant verdicts against the residual modes' damping (largest closed-loop pole radius):")
    ids = list(dset.checks)
    print("zeta_res " + " ".join(f"{c:>18s}" for c in ids))
    for srow in sens:
        print(f"{srow['residual_damping']:8.3f} " + " ".join(
            f"{('ok ' if srow[c]['stable'] else 'BAD ') + format(srow[c]['radius'], '.6f'):>18s}" for c in ids))
    out = write_json(args.json, {"rows": rows, "residual_damping": sens})
    print(f"\nwritten {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
