#!/usr/bin/env python3
"""Grid search of shaped-design candidates (smartbeam.discrete.shaped) on the rig gate, as CANDIDATES was tuned.

    python3 tools/tune_rig.py --id lqg_x_white_noise --washout 0.1,1.5,3 --detune 10,30 --r-factor 1.5,1.7,2 \
        [--rolloff 60] [--order 2] [--modes 1] [--case FILE] [--out rows.tsv]

Every combination of the lists is built with ``shaped.build`` (the case's continuous design of that id for its
weights), judged by ``analysis.gate.rig_gate`` on the rig truth's plant variants and measured by
``studies.realbeam.performance`` (5 % settling from the initial field, stationary tip std over the open loop's),
the calls the pipeline and tests/test_rig_gate.py make.  One row per candidate on stdout (and in --out, tab
separated): the verdict, NZ, disk alpha at the case's damping and the worst over the damping sweep and over the
frequency scalings, the upper gain limit, the delay margin, settling, tip std ratio, peak voltage, and the
ShapedSpec to paste into CANDIDATES (ordered by performance: the first that passes ships).  BLAS pinned to one
thread (threadpoolctl: 10-60-state problems); about 0.5 s per candidate on one core.
"""

from __future__ import annotations

import argparse
import itertools
import sys

from threadpoolctl import threadpool_limits


def _floats(text: str) -> list:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: a comma-separated list of numbers") from None


def alpha(ms) -> float:
    """The worst disk alpha of some gate points' margins (0 where a loop is unstable; NaN for none)."""
    return min(x.disk_alpha if x.stable else 0.0 for x in ms) if ms else float("nan")


def main(argv=None) -> int:
    from smartbeam.blas import pin_kernel

    pin_kernel()
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--id", required=True, help="controller id with candidates (e.g. lqg_x_initial)")
    ap.add_argument("--case", help="case file (TOML); default: the built-in case")
    ap.add_argument("--modes", type=_floats, default=[1.0], help="design modes (list)")
    ap.add_argument("--rolloff", type=_floats, default=[60.0], help="roll-off corners [Hz] (list)")
    ap.add_argument("--order", type=_floats, default=[2.0], help="roll-off orders (list)")
    ap.add_argument("--washout", type=_floats, default=[3.0], help="washout corners [Hz] (list; 0: none)")
    ap.add_argument("--detune", type=_floats, default=[10.0], help="sensor-noise factors of the estimator (list)")
    ap.add_argument("--r-factor", type=_floats, default=[1.0], help="factors on the study's R (list; LQG only)")
    ap.add_argument("--out", help="also write the rows, tab separated, to this file")
    args = ap.parse_args(argv)

    from smartbeam.analysis.gate import rig_gate
    from smartbeam.control.designs import design_scenario
    from smartbeam.control.studyconfig import study_config
    from smartbeam.discrete.contract import Options
    from smartbeam.discrete.rig import rig_config
    from smartbeam.discrete.shaped import CANDIDATES, ShapedSpec, build
    from smartbeam.ids import ID_PARTS
    from smartbeam.model.build import build as build_model
    from smartbeam.pipeline import discretise_rig
    from smartbeam.studies.realbeam import performance

    if args.id not in CANDIDATES:
        ap.error(f"--id {args.id!r}: one of {', '.join(CANDIDATES)}")
    law = CANDIDATES[args.id][0].law
    head = ("verdict\tnz\talpha_case\talpha_worst_damping\talpha_worst_freq\tgain_upper\tdelay_samples\t"
            "settling_5pct_s\ttip_std_ratio\tpeak_v\tspec")
    rows = []
    with threadpool_limits(limits=1):
        bm = build_model(args.case)
        cfg = study_config(bm.case)
        opts = Options()
        ds = discretise_rig(bm, cfg, opts, {args.id})
        name, scenario = ID_PARTS[args.id]
        continuous = design_scenario(bm.ss, cfg.designs[scenario], cfg)[name]
        rig, zc, y_max = rig_config(bm.case), float(bm.case.residual_damping), ds.sensor_range["y_max_v"]
        grid = list(itertools.product(args.modes, args.rolloff, args.order, args.washout, args.detune,
                                      args.r_factor if law == "lqr" else [1.0]))
        print(head)
        for k, (m, fr, order, fw, det, rf) in enumerate(grid):
            spec = ShapedSpec(int(m), fr, fw, det, rf, rolloff_order=int(order), law=law)
            ctrl = build(bm, cfg, rig, opts.rate_hz, args.id, spec, continuous, y_max)
            g = rig_gate(ds.gate_plants, ctrl, zc)
            sweep = [p.margins for p in g.points if p.freq_scale == 1.0]
            scaled = [p.margins for p in g.points if p.freq_scale != 1.0]
            nom = sweep[0]
            p = performance(ds, cfg, ctrl)
            row = ("PASS" if g.passed else "fail", ctrl.nz, f"{alpha([nom]):.3f}", f"{alpha(sweep):.3f}",
                   f"{alpha(scaled):.3f}", f"{nom.gain_interval[1]:.3f}" if nom.stable else "-",
                   f"{nom.delay_margin_samples:.1f}" if nom.stable else "-",
                   f"{p.get('settling_5pct_s', float('nan')):.4f}", f"{p.get('tip_std_ratio', float('nan')):.4f}",
                   f"{p.get('peak_voltage_v', float('nan')):.1f}", repr(spec))
            rows.append(row)
            print("\t".join(map(str, row)), flush=True)
            print(f"[{k + 1}/{len(grid)}]", file=sys.stderr, flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.write(head + "\n" + "".join("\t".join(map(str, r)) + "\n" for r in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
