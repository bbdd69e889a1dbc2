#!/usr/bin/env python3
"""Benchmark of the model build and modal solve of the paper's beam against the mesh size.

Command (from the repository root, the package installed with ``bash tools/setup.sh``)::

    python3 tools/bench_model.py                      # table on stdout, JSON in bench_model.json
    python3 tools/bench_model.py --out FILE.json --repeats 7 --dense-max 1280 --meshes 160 320 640

For each mesh (elements; multiples of 80 so that the patch edges at 5 and 35 mm fall on nodes):

* ``case``: ``Case.with_changes(elements=N)`` (validation of the geometry);
* ``assemble``: ``smartbeam.model.assembly.assemble`` (sparse K, M, electrodes);
* ``modes``: ``smartbeam.model.modal.flexural_modes(fe, 4)`` (shift-invert Lanczos on our SuperLU factor);
* ``dense``: ``scipy.linalg.eigh(K, M, subset_by_index=[0, k-1])`` on the same K and M as dense arrays, the
  lowest k = 8 eigenpairs (what flexural_modes asks eigsh for), where dense is feasible (``--dense-max``).

Each figure is the median of ``--repeats`` runs (fewer for the largest meshes), once with BLAS pinned to one
thread (threadpoolctl) and once with the default thread count.  The first four frequencies of both solvers are
recorded as well: their difference shows the float floor of the lowest eigenvalues, which grows like
eps * lambda_max / lambda_1 ~ N^2.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys

import numpy as np
import scipy
import scipy.linalg as sla
from threadpoolctl import threadpool_info, threadpool_limits

from benchutil import median_time, write_json  # tools/benchutil.py beside this script
from smartbeam.model.assembly import assemble
from smartbeam.model.case import load_case
from smartbeam.model.modal import flexural_modes

MESHES = (160, 320, 640, 1280, 2560, 5120, 10000)
TARGET_160 = 0.05  # s, case build + modal solve at the paper's mesh


def bench_mesh(base, n, repeats, dense_max):
    row = {"elements": n}
    t_case, case = median_time(lambda: base.with_changes(elements=n), repeats)
    t_asm, fe = median_time(lambda: assemble(case), repeats)
    t_modes, modes = median_time(lambda: flexural_modes(fe, 4), repeats)
    row.update(dofs=int(fe.n_dof), nnz_K=int(fe.K.nnz), case_s=t_case, assemble_s=t_asm, modes_s=t_modes,
               total_s=t_case + t_asm + t_modes, frequencies_hz=modes.frequencies_hz.tolist())
    if n <= dense_max:
        K, M = fe.K.toarray(), fe.M.toarray()
        k = 8
        d_rep = max(1, min(repeats, 3 if n <= 640 else 1))
        t_dense, (lam, _) = median_time(lambda: sla.eigh(K, M, subset_by_index=[0, k - 1]), d_rep)
        f_dense = np.sqrt(lam) / (2 * np.pi)
        # Compare the flexural frequencies with the matching dense ones (the lowest 8 contain the first 4 flexural).
        f_sparse = modes.frequencies_hz
        match = np.array([f_dense[np.argmin(np.abs(f_dense - f))] for f in f_sparse])
        row.update(dense_s=t_dense, dense_repeats=d_rep, dense_frequencies_hz=match.tolist(),
                   max_rel_diff_sparse_dense=float(np.max(np.abs(match / f_sparse - 1.0))))
    return row


def run(meshes, repeats, dense_max):
    """Both thread settings mesh by mesh (interleaved, so that both see the same machine load)."""
    base = load_case()
    pinned, default = [], []
    for n in meshes:
        rep = repeats if n <= 1280 else max(1, min(repeats, 3))
        with threadpool_limits(limits=1):
            pinned.append(bench_mesh(base, n, rep, dense_max))
        default.append(bench_mesh(base, n, rep, dense_max))
        print(f"  {n} elements done", file=sys.stderr)
    return pinned, default


def _fmt(v, w=9):
    return f"{v:{w}.4f}" if v is not None else " " * (w - 1) + "-"


def print_table(title, rows):
    print(title)
    print(" elements   dofs   case [s] assemble [s] modes [s] total [s] dense eigh [s] dense/sparse |df/f| sparse-dense")
    for r in rows:
        print(f" {r['elements']:8d} {r['dofs']:6d} {_fmt(r['case_s'])} {_fmt(r['assemble_s'], 12)} "
              f"{_fmt(r['modes_s'])} {_fmt(r['total_s'])} {_fmt(r.get('dense_s'), 14)} "
              f"{(r['dense_s'] / (r['assemble_s'] + r['modes_s'])) if 'dense_s' in r else float('nan'):12.1f} "
              f"{r.get('max_rel_diff_sparse_dense', float('nan')):14.2e}")
    base = rows[0]
    print(" growth of the total from the first mesh (time ratio / size ratio):",
          ", ".join(f"{r['elements']}: {r['total_s'] / base['total_s']:.1f}x/{r['elements'] / base['elements']:.0f}x"
                    for r in rows[1:]))
    print()


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="bench_model.json", help="JSON output file (default bench_model.json)")
    p.add_argument("--repeats", type=int, default=7, help="repeats per figure, median taken (default 7)")
    p.add_argument("--dense-max", type=int, default=1280, help="largest mesh solved dense too (default 1280)")
    p.add_argument("--meshes", type=int, nargs="+", default=list(MESHES))
    args = p.parse_args(argv)

    info = {"python": sys.version.split()[0], "numpy": np.__version__, "scipy": scipy.__version__,
            "machine": platform.machine(), "processor": platform.processor(), "cpus": os.cpu_count(),
            "blas": [{k: d.get(k) for k in ("internal_api", "version", "num_threads", "threading_layer")}
                     for d in threadpool_info()]}
    default_threads = max((d.get("num_threads") or 1) for d in threadpool_info()) if threadpool_info() else 1
    load_before = os.getloadavg()
    pinned, default = run(args.meshes, args.repeats, args.dense_max)
    info["loadavg_before_after"] = [load_before, os.getloadavg()]
    results = {"info": info, "target_160_s": TARGET_160, "one_thread": pinned, "default_threads": default,
               "default_thread_count": default_threads}
    print(f"smartbeam model benchmark (medians of up to {args.repeats} runs; numpy {np.__version__}, "
          f"scipy {scipy.__version__}, {os.cpu_count()} CPUs; load average before/after "
          f"{load_before[0]:.2f}/{info['loadavg_before_after'][1][0]:.2f})\n")
    print_table("BLAS pinned to 1 thread:", results["one_thread"])
    print_table(f"default BLAS threads ({default_threads}):", results["default_threads"])
    r160 = next((r for r in results["one_thread"] if r["elements"] == 160), None)
    if r160:
        ok = r160["total_s"] < TARGET_160
        print(f"160 elements, case build + modal solve: {r160['total_s'] * 1e3:.1f} ms "
              f"({'within' if ok else 'ABOVE'} the {TARGET_160 * 1e3:.0f} ms target)")
        results["target_160_met"] = ok
    write_json(args.out, results)
    print(f"results written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
