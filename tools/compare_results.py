#!/usr/bin/env python3
"""Compare two results.json of `smartbeam` runs: every number of the older one must be in the newer one, equal to a
relative 1e-9 (or within 1e-15 absolute), apart from run times and versions; keys only in the newer one (new
figures) are listed, not counted as differences.

    python3 tools/compare_results.py OLD/results.json NEW/results.json [REL_TOL]

Exit status 0 when nothing of the old report moved, 1 otherwise.  Used for issue 17: the report of the build
before it (bb58847) against the faster one (largest relative difference 7.2e-13, in the real beam's vs_study).
"""
import json, math, sys
IGNORE = {"study_s", "total_s", "generator_version", "timings", "run_time_s"}
a, b = (json.load(open(p)) for p in sys.argv[1:3])
tol = float(sys.argv[3]) if len(sys.argv) > 3 else 1e-9
bad, worst, n = [], (0.0, ""), 0
def walk(x, y, path):
    global worst, n
    if isinstance(x, dict) and isinstance(y, dict):
        for k in set(x) | set(y):
            if k in IGNORE: continue
            if k not in x or k not in y: bad.append(f"{path}/{k}: only in {'new' if k in y else 'old'}"); continue
            walk(x[k], y[k], f"{path}/{k}")
    elif isinstance(x, list) and isinstance(y, list):
        if len(x) != len(y): bad.append(f"{path}: length {len(x)} vs {len(y)}"); return
        for i, (u, v) in enumerate(zip(x, y)): walk(u, v, f"{path}[{i}]")
    elif isinstance(x, (int, float)) and isinstance(y, (int, float)) and not isinstance(x, bool):
        n += 1
        d = abs(x - y) / max(abs(x), abs(y), 1e-300) if x != y else 0.0
        if d > worst[0]: worst = (d, path)
        if d > tol and abs(x - y) > 1e-15: bad.append(f"{path}: {x!r} vs {y!r} (rel {d:.1e})")
    elif x != y:
        bad.append(f"{path}: {x!r} vs {y!r}")
walk(a, b, "")
print(f"{n} numbers compared; largest relative difference {worst[0]:.2e} at {worst[1]}")
moved = [b for b in bad if "only in new" not in b]
print("\n".join(moved[:40]))
print(f"{len(moved)} differences beyond {tol:g}; {len(bad) - len(moved)} keys only in the new report")
sys.exit(1 if moved else 0)
