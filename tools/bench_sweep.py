#!/usr/bin/env python3
"""Benchmark of the chunked executor (smartbeam.studies.executor): the process pool against Dask on this machine.

    PYTHONPATH=python python3 tools/bench_sweep.py [--beams 40] [--workers 2] [--json build/bench/bench_sweep.json]
                                                   [--skip-real] [--skip-memory]

Three figures, each a ratio in the same process (wall clock, time.perf_counter):

1. throughput per core on real beams (``smartbeam.studies.robustness``: draw, FE build, truth plant, eight
   loops): beams / (wall s x workers) for the pool (``--jobs``) and a local Dask cluster (``--scheduler local``)
   of the same size, the cluster's start-up timed apart (it is paid once per run);
2. the overhead per task against the chunk size: a null task (returns one small record per item, no work) over
   2000 items in chunks of 1 .. 1000, pool and Dask: (wall x workers) / tasks, i.e. what one task costs a core;
3. the driver's peak memory (ru_maxrss of the driver process alone) for 1e3 and 1e4 beams, each in a fresh
   process: the full driver path (chunks to the chunk files, records read back one chunk at a time, the
   summary, robustness.json streamed through the set writer) with a stand-in per-beam task that returns a
   record of a real one's shape and size (~1.6 kB of JSON) without the FE work, which at ~0.1 CPU-s per beam
   would take 20 CPU-minutes for 1e4 beams on this shared machine.  The issue's criterion: within 1.5x.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

IDS = ("lqg_x_initial", "lqg_x_white_noise", "lqg_y_initial", "lqg_y_white_noise", "cgvf_initial",
       "cgvf_white_noise", "cavf_initial", "cavf_white_noise")


def null_task(payload, items):
    return [{"i": i} for i in items]


def standin_beam(payload, items):
    """A record shaped like a robustness record (smartbeam.studies.robustness.beam.evaluate), numbers from the
    index, no FE work."""
    out = []
    for i in items:
        x = (i * 0.6180339887498949) % 1.0
        loops = {cid: ({"stable": True, "max_radius": 0.999 + 1e-4 * x, "linear_parts_only": True}
                       if cid.startswith("cavf") else
                       {"stable": True, "max_radius": 0.999 + 1e-4 * x, "disk_alpha": 0.3 + 0.1 * x,
                        "disk_freq_hz": 100.0 * x, "delay_margin_samples": 5.0 + x}) for cid in IDS}
        rec = {"index": i, "elements": 1600, "truth_modes": 14, "f1_hz": 11.6 + x, "loops": loops}
        if i >= 0:
            rec["draw"] = {"core": {"E": 1 + x / 50, "rho": 1 - x / 90, "thickness": 1 + x / 70},
                           "patches": {p: {"cE": 1 + x / 20, "rho": 1 - x / 40, "thickness": 1 + x / 30,
                                           "offset_m": 2.5e-4 * x, "offset_drawn_m": 2.4e-4 * x}
                                       for p in ("actuator", "sensor")},
                           "damping": [1.0 + x / (k + 1) for k in range(14)]}
        out.append(rec)
    return out


def _time(fn):
    t0 = time.perf_counter()
    r = fn()
    return time.perf_counter() - t0, r


def real_throughput(beams: int, workers: int) -> dict:
    from smartbeam.blas import single_thread
    from smartbeam.studies import robustness as R
    from smartbeam.studies.executor import Scheduler

    with single_thread():
        nominal = R.nominal_set()
    out = {"beams": beams, "workers": workers}
    t_pool, a = _time(lambda: R.run(samples=beams, seed=1, jobs=workers, nominal=nominal, chunk=5))
    t_dask, b = _time(lambda: R.run(samples=beams, seed=1, jobs=workers, nominal=nominal, chunk=5,
                                    scheduler=Scheduler("local", workers)))
    t_start = _cluster_startup(workers)
    assert list(a.samples) == list(b.samples), "pool and Dask records differ"
    out.update(pool_s=t_pool, dask_s=t_dask, dask_startup_s=t_start,
               pool_beams_per_core_s=(beams + 1) / (t_pool * workers),
               dask_beams_per_core_s=(beams + 1) / (t_dask * workers),
               dask_beams_per_core_s_without_startup=(beams + 1) / (max(t_dask - t_start, 1e-9) * workers))
    return out


def _cluster_startup(workers: int) -> float:
    import logging

    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as c, Client(c) as cl:
        cl.submit(sum, [1]).result()
        t = time.perf_counter() - t0
    return t


def overhead(workers: int, items: int = 2000, sizes=(1, 10, 100, 1000)) -> list:
    import logging

    from distributed import Client, LocalCluster

    from smartbeam.studies import executor as E

    rows = []
    for size in sizes:
        chunks = E.plan_chunks(list(range(items)), size)
        t_pool, _ = _time(lambda: E.execute(null_task, None, chunks, E.Scheduler("pool", workers)))
        rows.append({"chunk": size, "tasks": len(chunks), "pool_s": t_pool,
                     "pool_ms_per_task_core": 1e3 * t_pool * workers / len(chunks)})
    # Dask: the cluster once (its start-up is figure 1's), the tasks timed on it via its address
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as c, Client(c):
        sch = E.Scheduler("dask", 0, c.scheduler_address)
        for row in rows:
            chunks = E.plan_chunks(list(range(items)), row["chunk"])
            t, _ = _time(lambda: E.execute(null_task, None, chunks, sch))
            row.update(dask_s=t, dask_ms_per_task_core=1e3 * t * workers / len(chunks))
    # the marginal cost of one more task (start-up of the pool's processes cancels): the slope between the
    # smallest and the largest chunk, in ms of a core per task
    a, b = rows[0], rows[-1]
    for kind in ("pool", "dask"):
        slope = (a[f"{kind}_s"] - b[f"{kind}_s"]) / (a["tasks"] - b["tasks"])
        for r in rows:
            r[f"{kind}_marginal_ms_per_task_core"] = 1e3 * slope * workers
    return rows


def memory_child(n: int) -> None:
    """One driver run of n stand-in beams (figure 3); prints its peak RSS [MiB] as JSON."""
    from smartbeam.studies import executor as E
    from smartbeam.studies.robustness.run import RunResult
    from smartbeam.studies.robustness.statistics import summarise

    ctrls = {cid: SimpleNamespace(name=cid.split("_")[0].upper(), scenario="initial" if "initial" in cid else
                                  "white-noise", law=1 if cid.startswith("cavf") else 0) for cid in IDS}
    with tempfile.TemporaryDirectory() as tmp:
        chunks = E.plan_chunks([-1, *range(n)], 100)
        store = E.ChunkStore(Path(tmp) / "chunks", "bench", len(chunks))
        E.execute(standin_beam, None, chunks, E.Scheduler("pool", 2), store)
        recs = E.Records(store=store, sizes=[len(c) for c in chunks], skip=1)
        ref = recs.head()[0]
        res = RunResult(settings={"samples": n}, nominal={"design_mesh": ref["loops"], "run_mesh": ref["loops"]},
                        samples=recs, summary=summarise(recs, ctrls), elapsed_s=0.0, jobs=2, chunks={})
        from smartbeam.studies.fileset import write_set
        from smartbeam.studies.robustness.report import result_json_parts

        write_set(Path(tmp) / "out", {"robustness.json": lambda: (p.encode() for p in result_json_parts(res))})
        size = (Path(tmp) / "out" / "robustness.json").stat().st_size
    print(json.dumps({"beams": n, "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "json_mb": size / 1e6}))


def memory(counts=(1000, 10000)) -> list:
    rows = []
    for n in counts:
        r = subprocess.run([sys.executable, __file__, "--_memory-child", str(n)], capture_output=True, text=True,
                           check=True, env=dict(os.environ))
        rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--beams", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default="build/bench/bench_sweep.json")
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--_memory-child", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args._memory_child:
        memory_child(args._memory_child)
        return 0
    from smartbeam.blas import pin_kernel

    pin_kernel()
    out = {"cpu": os.cpu_count(), "load_1min": os.getloadavg()[0]}
    if not args.skip_memory:
        out["memory"] = memory()
        m = out["memory"]
        out["memory_ratio_1e4_over_1e3"] = m[1]["peak_rss_mib"] / m[0]["peak_rss_mib"]
        print(f"driver peak RSS: 1e3 beams {m[0]['peak_rss_mib']:.1f} MiB, 1e4 beams {m[1]['peak_rss_mib']:.1f} MiB "
              f"(ratio {out['memory_ratio_1e4_over_1e3']:.3f}; robustness.json {m[1]['json_mb']:.1f} MB streamed)")
    out["overhead"] = overhead(args.workers)
    print(f"overhead per task, {args.workers} workers (null task, 2000 items), wall x workers / tasks [ms]:")
    for r in out["overhead"]:
        print(f"  chunk {r['chunk']:5d} ({r['tasks']:4d} tasks): pool {r['pool_ms_per_task_core']:8.2f} "
              f"(run {r['pool_s']:.2f} s)   dask {r['dask_ms_per_task_core']:8.2f} (run {r['dask_s']:.2f} s)")
    r = out["overhead"][0]
    print(f"  marginal cost of a task (slope chunk 1 -> 1000): pool {r['pool_marginal_ms_per_task_core']:.2f} ms, "
          f"dask {r['dask_marginal_ms_per_task_core']:.2f} ms of a core")
    if not args.skip_real:
        out["real"] = real_throughput(args.beams, args.workers)
        r = out["real"]
        print(f"real beams ({r['beams']} + nominal, chunks of 5, {r['workers']} workers): pool {r['pool_s']:.1f} s = "
              f"{r['pool_beams_per_core_s']:.3f} beams/core/s; Dask local {r['dask_s']:.1f} s = "
              f"{r['dask_beams_per_core_s']:.3f} beams/core/s ({r['dask_beams_per_core_s_without_startup']:.3f} "
              f"without its {r['dask_startup_s']:.1f} s start-up)")
    out["load_1min_after"] = os.getloadavg()[0]
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(f"written: {args.json} (load average {out['load_1min']:.1f} -> {out['load_1min_after']:.1f} on "
          f"{out['cpu']} cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
