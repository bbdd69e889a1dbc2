"""``smartbeam robustness``: the command line (options, the run with its progress, the files, the table)."""

from __future__ import annotations

import argparse
import sys

from ..executor import parse_scheduler
from .settings import CHUNKS_DIR, DEFAULT_CHUNK, DEFAULT_OUT, DEFAULT_SAMPLES, DEFAULT_SEED, check_arguments, int_arg


def add_scale_args(p: argparse.ArgumentParser, chunk: int, unit: str) -> None:
    """--jobs, --scheduler, --chunk (shared by robustness and sweep)."""
    p.add_argument("--jobs", metavar="J", default=None, help="worker processes of the pool, or of a local Dask "
                   "cluster (default: the cores available)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on Dask: 'local' or 'local:N' starts a local cluster of N workers, anything else is "
                        "a running scheduler's address (tcp://host:8786); default: the process pool")
    p.add_argument("--chunk", metavar="N", default=chunk, help=f"{unit} per task (default {chunk}); the finished "
                   "chunks are kept in the output folder until the run completes, so the same command run again "
                   "after a kill resumes from them")


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "robustness", help="Monte Carlo over as-built beams: every default controller on perturbed beams",
        description="Perturb the beam (moduli, densities and thicknesses of every layer, each mode's damping, the "
                    "patch positions), rebuild it from the FE model and close every default controller, designed "
                    "on the nominal beam, around its truth plant; fraction stable and disk margins per controller.")
    p.add_argument("--case", metavar="FILE", help="case file (TOML); default: the built-in case (the paper's beam)")
    # Integers are parsed here, not by argparse, so that a bad value is the command's one-line error.
    p.add_argument("--samples", metavar="N", default=DEFAULT_SAMPLES, help=f"perturbed beams (default {DEFAULT_SAMPLES})")
    p.add_argument("--seed", metavar="S", default=DEFAULT_SEED, help=f"seed of the draws (default {DEFAULT_SEED})")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT, help=f"output folder (default ./{DEFAULT_OUT})")
    add_scale_args(p, DEFAULT_CHUNK, "beams")
    p.set_defaults(func=cmd_robustness)
    return p


def cmd_robustness(args) -> int:
    from ...progress import Progress
    from .output import check_out, write
    from .report import table_lines
    from .run import run

    samples, seed, jobs = check_arguments(args.samples, args.seed, args.jobs)
    chunk = int_arg("--chunk", args.chunk, 1)
    scheduler = parse_scheduler(args.scheduler, jobs if args.jobs is not None else None)
    out = check_out(args.out)
    res = run(args.case, samples, seed, jobs, progress=Progress(sys.stderr), scheduler=scheduler, chunk=chunk,
              workdir=out / CHUNKS_DIR, bar_stream=sys.stderr)
    paths = write(res, out)       # first: the results are kept even if the console goes away
    res.samples.remove_store()
    for line in table_lines(res):
        print(line)
    c = res.chunks
    print(f"written: {', '.join(str(p) for p in paths)} ({res.elapsed_s:.1f} s on {scheduler.describe()}; "
          f"{c['computed']} of {c['total']} chunks computed, {c['resumed']} resumed)")
    return 0
