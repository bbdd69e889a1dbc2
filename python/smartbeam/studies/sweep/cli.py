"""``smartbeam sweep``: the command line (options, the run with its progress, the files, a summary)."""

from __future__ import annotations

import argparse
import sys

from ...errors import OptionError
from ..executor import parse_scheduler, remove_chunks
from ..robustness.cli import add_scale_args
from ..robustness.settings import check_arguments, int_arg
from .grid import DEFAULT_CONTROLLERS, DEFAULT_LENGTH, DEFAULT_START, controller_ids, parse_values
from .run import CHUNKS_DIR, DEFAULT_CHUNK

DEFAULT_OUT = "smartbeam-sweep"


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sweep", help="design-space sweep: where the patch pair goes and how long it is",
        description="Move the collocated patch pair over a grid of start and length (or a list), re-make the "
                    "shipped designs at every placement and tabulate the model (frequencies, static coupling, "
                    "modal Gramians / H2 norms of modes 1-4, the spillover index), the designs' margins on the "
                    "truth plant and their white-noise performance, optionally an as-built Monte Carlo per point; "
                    "maps and the best points as case files.")
    p.add_argument("--case", metavar="FILE", help="case file (TOML); default: the built-in case (the paper's beam)")
    p.add_argument("--start", metavar="A:B:N", default=DEFAULT_START,
                   help=f"patch pair starts from the clamp [m]: A:B:N or v1,v2,... (default {DEFAULT_START})")
    p.add_argument("--length", metavar="A:B:N", default=DEFAULT_LENGTH,
                   help=f"patch lengths [m] (default {DEFAULT_LENGTH})")
    p.add_argument("--points", metavar="FILE.csv", help="a list of design points (columns start_m,length_m) "
                   "instead of the grid")
    p.add_argument("--controllers", metavar="IDS", default=DEFAULT_CONTROLLERS,
                   help=f"controllers (study names or header ids, linear laws; default {DEFAULT_CONTROLLERS})")
    p.add_argument("--beams", metavar="N", default=0, help="as-built Monte Carlo beams per point (default 0: none)")
    p.add_argument("--seed", metavar="S", default=1, help="seed of the Monte Carlo draws (default 1)")
    p.add_argument("--best", metavar="K", default=3, help="best points written as case files per controller "
                   "(default 3)")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT, help=f"output folder (default ./{DEFAULT_OUT})")
    add_scale_args(p, DEFAULT_CHUNK, "design points")
    p.set_defaults(func=cmd_sweep)
    return p


def cmd_sweep(args) -> int:
    from ..robustness.output import check_out
    from ...progress import Progress
    from .run import run_sweep, write_sweep

    _, seed, jobs = check_arguments(1, args.seed, args.jobs)
    beams = int_arg("--beams", args.beams, 0, 100_000)
    best = int_arg("--best", args.best, 0, 100)
    chunk = int_arg("--chunk", args.chunk, 1)
    ids = controller_ids(args.controllers)
    starts = parse_values("--start", args.start)
    lengths = parse_values("--length", args.length)
    if args.points and not str(args.points).strip():
        raise OptionError("--points", args.points, "must name a CSV file")
    scheduler = parse_scheduler(args.scheduler, jobs if args.jobs is not None else None)
    out = check_out(args.out)
    res = run_sweep(args.case, starts, lengths, args.points, ids, beams, seed, scheduler, chunk,
                    workdir=out / CHUNKS_DIR, progress=Progress(sys.stderr), bar_stream=sys.stderr)
    paths = write_sweep(res, out, best)
    remove_chunks(out / CHUNKS_DIR)
    from .report import best_points

    for cid in ids:
        top, region = best_points(res.records, cid, 1)
        if top:
            r = top[0]
            print(f"{cid}: best at start {r['start_m'] * 1e3:.1f} mm, length {r['length_m'] * 1e3:.1f} mm: "
                  f"{r[cid]['reduction_db']:.2f} dB, alpha {r[cid]['disk_alpha']:.3f} ({len(region)} points within "
                  f"1 dB)")
        else:
            print(f"{cid}: no placement passes the gate")
    c = res.chunks
    print(f"written: {len(paths)} files in {out} ({res.elapsed_s:.1f} s on {scheduler.describe()}; "
          f"{c['computed']} of {c['total']} chunks computed, {c['resumed']} resumed)")
    return 0
