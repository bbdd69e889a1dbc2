#!/usr/bin/env python3
"""Benchmark of ``smartbeam robustness``: the Monte Carlo at its default (200 beams) in parallel over the
machine's cores, against the same run serially (--jobs 1) in the same process.

    python3 tools/bench_robustness.py [--samples 200] [--jobs J] [--repeats 1] [--cli]
                                      [--json build/bench/bench_robustness.json]

Run it against the installed package (``bash tools/setup.sh``) or with PYTHONPATH=python.  BLAS is pinned to one
thread in this process and in every worker (threadpoolctl), so J workers use J cores.  Each figure is the median
of the repeats (wall clock, time.perf_counter) of ``smartbeam.studies.robustness.run`` with everything a run does: the
nominal design, the nominal beam on the run's mesh, the samples; not the Python start-up and imports, nor the
writing of the report (``--cli`` adds the whole command as a fresh process, what a user waits for).  The
parallel and the serial run must give the same records, which the benchmark checks.  Target: the default run
within 60 s on 2 cores.  The load average is printed with the numbers: on a shared machine it is part of them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

from benchutil import median_time, write_json  # tools/benchutil.py beside this script


def _cpu() -> float:
    import resource

    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def main(argv=None) -> int:
    from smartbeam.studies import robustness as R

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=R.DEFAULT_SAMPLES, help="beams per run (default: the command's)")
    ap.add_argument("--jobs", type=int, default=R.default_jobs(), help="workers of the parallel run (default: cores)")
    ap.add_argument("--seed", type=int, default=R.DEFAULT_SEED)
    ap.add_argument("--repeats", type=int, default=1, help="repeats of each timing (median reported)")
    ap.add_argument("--cli", action="store_true", help="also time 'smartbeam robustness' as a fresh process")
    ap.add_argument("--json", default="build/bench/bench_robustness.json", help="where to write the figures")
    args = ap.parse_args(argv)

    from smartbeam.blas import single_thread

    single_thread()   # numpy's and scipy's OpenBLAS both (threadpoolctl limits only the loaded ones)
    load0 = os.getloadavg()
    cpu = {}

    def timed(label, fn):
        # CPU seconds of this process and of its finished children (the pool's workers are joined at the end
        # of a run): what the run costs whatever the machine's load, beside the wall clock it took.
        c0 = _cpu()
        out = median_time(fn, args.repeats)
        cpu[label] = (_cpu() - c0) / args.repeats
        return out

    t_nom, _ = timed("nominal", lambda: R.nominal_set())
    t_par, par = timed("parallel", lambda: R.run(samples=args.samples, seed=args.seed, jobs=args.jobs))
    t_ser, ser = timed("serial", lambda: R.run(samples=args.samples, seed=args.seed, jobs=1))
    same = json.dumps(par.samples, sort_keys=True) == json.dumps(ser.samples, sort_keys=True)
    out = {"samples": args.samples, "jobs": args.jobs, "cores": os.cpu_count(), "repeats": args.repeats,
           "nominal_design_s": t_nom, "parallel_s": t_par, "serial_s": t_ser, "speedup": t_ser / t_par,
           "parallel_per_beam_ms": 1e3 * t_par / args.samples, "serial_per_beam_ms": 1e3 * t_ser / args.samples,
           "cpu_s": cpu, "cpu_per_beam_ms": 1e3 * (cpu["serial"] - cpu["nominal"]) / args.samples,
           "identical_records": same, "margins": par.settings["margins"],
           "load_average_before": load0, "load_average_after": os.getloadavg(),
           "python": platform.python_version(), "machine": platform.machine()}
    if args.cli:
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, "-m", "smartbeam.cli", "robustness", "--samples", str(args.samples),
                   "--seed", str(args.seed), "--jobs", str(args.jobs), "--out", os.path.join(tmp, "rob")]
            env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")

            def cli():
                subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

            out["cli_fresh_process_s"], _ = median_time(cli, args.repeats)
    print(f"smartbeam robustness, {args.samples} beams ({out['margins']}), median of {args.repeats}:")
    print(f"  nominal design (once per run)      {t_nom:7.2f} s")
    print(f"  parallel, {args.jobs} processes            {t_par:7.2f} s  ({out['parallel_per_beam_ms']:.0f} ms per beam)")
    print(f"  serial, --jobs 1                   {t_ser:7.2f} s  ({out['serial_per_beam_ms']:.0f} ms per beam)")
    print(f"  serial / parallel                  {out['speedup']:7.2f} x")
    print(f"  CPU: nominal {cpu['nominal']:.2f} s, parallel run {cpu['parallel']:.2f} s, serial run {cpu['serial']:.2f} s "
          f"({out['cpu_per_beam_ms']:.0f} ms per beam)")
    if "cli_fresh_process_s" in out:
        print(f"  'smartbeam robustness' (fresh process, report written) {out['cli_fresh_process_s']:.2f} s")
    print(f"  records identical: {same}; load average {load0[0]:.2f} before, {out['load_average_after'][0]:.2f} after")
    print(f"  written {write_json(args.json, out)}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
