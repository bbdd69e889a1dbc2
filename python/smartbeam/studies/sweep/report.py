"""The sweep's outputs: the table (CSV and JSON lines), the best points, the maps, the best points' case files.

Best points, per controller: the points whose design passes the gate (and, with a Monte Carlo, meets it on at
least ``MC_GATE_FRACTION`` of the as-built beams), ranked by the white-noise reduction of the tip's std [dB];
the *best region* is every such point within ``REGION_DB`` of the best one (the map outlines it: a placement
inside it is as good as the best to within what the model's damping guess can tell apart).
"""

from __future__ import annotations

import csv
import io
import json
import re

import numpy as np

REGION_DB = 1.0
MC_GATE_FRACTION = 0.95


def flatten(rec: dict, prefix: str = "") -> dict:
    """A record as one row: nested keys joined by '.', the mode list as mode1.*, mode2.*, ..."""
    out = {}
    for k, v in rec.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for i, m in enumerate(v):
                out.update(flatten(m, f"{prefix}mode{i + 1}."))
        else:
            out[key] = v
    return out


def csv_text(records: list) -> str:
    rows = [flatten(r) for r in records]
    cols = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n", restval="")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if v is None else repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def jsonl_text(records: list) -> str:
    return "".join(json.dumps(r, allow_nan=False) + "\n" for r in records)


def feasible(rec: dict, cid: str) -> bool:
    """The point's design for ``cid`` passes the gate (and the as-built Monte Carlo, if run)."""
    c = rec.get(cid)
    if not c or not c.get("gate") or c.get("reduction_db") is None:
        return False
    mc = rec.get("as_built", {}).get(cid)
    return mc is None or (mc.get("fraction_meets_gate") or 0.0) >= MC_GATE_FRACTION


def best_points(records: list, cid: str, k: int) -> tuple:
    """(the best ``k`` feasible records by reduction_db, the indices of the best region)."""
    ok = sorted((r for r in records if feasible(r, cid)), key=lambda r: (-r[cid]["reduction_db"], r["index"]))
    if not ok:
        return [], set()
    top = ok[0][cid]["reduction_db"]
    return ok[:k], {r["index"] for r in ok if r[cid]["reduction_db"] >= top - REGION_DB}


def map_png(records: list, cid: str, title: str) -> bytes:
    """Two maps over start x length: the reduction [dB] and the disk margin alpha, infeasible points hatched,
    the best region outlined and the best point starred."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    xs = sorted({r["start_m"] for r in records})
    ys = sorted({r["length_m"] for r in records})
    best, region = best_points(records, cid, 1)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, key, label, cmap in ((axes[0], "reduction_db", "tip std reduction, white noise [dB]", "viridis"),
                                 (axes[1], "disk_alpha", "disk margin alpha (truth plant)", "magma")):
        Z = np.full((len(ys), len(xs)), np.nan)
        for r in records:
            v = r.get(cid, {}).get(key)
            if v is not None:
                Z[ys.index(r["length_m"]), xs.index(r["start_m"])] = v
        X = _edges(np.array(xs) * 1e3)
        Y = _edges(np.array(ys) * 1e3)
        pm = ax.pcolormesh(X, Y, np.ma.masked_invalid(Z), cmap=cmap, shading="flat")
        fig.colorbar(pm, ax=ax, label=label)
        for r in records:
            i, j = xs.index(r["start_m"]), ys.index(r["length_m"])
            rect = (X[i], Y[j]), X[i + 1] - X[i], Y[j + 1] - Y[j]
            if not feasible(r, cid):
                ax.add_patch(Rectangle(*rect, fill=False, hatch="xx", edgecolor="0.6", lw=0))
            elif r["index"] in region:
                ax.add_patch(Rectangle(*rect, fill=False, edgecolor="red", lw=2))
        if best:
            b = best[0]
            ax.plot(b["start_m"] * 1e3, b["length_m"] * 1e3, "*", ms=16, mec="k", mfc="red")
        ax.set_xticks(np.array(xs) * 1e3, [f"{v * 1e3:g}" for v in xs], fontsize=7)
        ax.set_yticks(np.array(ys) * 1e3, [f"{v * 1e3:g}" for v in ys], fontsize=7)
        ax.set_xlabel("patch pair start from the clamp [mm]")
        ax.set_ylabel("patch length [mm]")
    axes[0].set_title(f"{title}: performance\n(red: within {REGION_DB:g} dB of the best, star: the best, "
                      "hatched: fails the gate)", fontsize=9)
    axes[1].set_title(f"{title}: margin\n(the gate asks alpha >= 0.3)", fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _edges(v: np.ndarray) -> np.ndarray:
    if v.size == 1:
        return np.array([v[0] - 1.0, v[0] + 1.0])
    mid = (v[1:] + v[:-1]) / 2.0
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


_KEY = re.compile(r"^(\s*)(start|length)(\s*=\s*)([^#\n]*?)(\s*(#.*)?)$")


def placed_case_text(text: str, start_m: float, length_m: float, header: str) -> str:
    """The case file ``text`` with every ``[[patches]]`` table's start and length replaced (comments and every
    other line kept), ``header`` (comment lines) on top.  Raises ValueError when the file does not write its
    patches as ``[[patches]]`` tables with ``start =`` and ``length =`` lines (the caller says so)."""
    out, table, seen = [], None, 0
    for line in text.splitlines(keepends=True):
        s = line.strip()
        if s.startswith("["):
            table = s
        m = _KEY.match(line.rstrip("\n"))
        if table == "[[patches]]" and m:
            v = start_m if m.group(2) == "start" else length_m
            line = f"{m.group(1)}{m.group(2)}{m.group(3)}{v!r}{m.group(5) or ''}\n"
            seen += 1
        out.append(line)
    if seen == 0 or seen % 2:
        raise ValueError("the patches are not written as [[patches]] tables with start = and length = lines")
    return "".join(f"# {h}\n" for h in header.splitlines()) + "".join(out)


def markdown(settings: dict, records: list, best: dict) -> str:
    """sweep.md: what was swept, the best points per controller, the files."""
    n_err = sum(1 for r in records if "error" in r)
    lines = [f"# Design sweep: {len(records)} placements of the patch pair", "",
             f"Case: {settings['case']}. Controllers (the shipped robust design re-made at each placement): "
             f"{', '.join(settings['controllers'])}. Starts {len(settings['starts_m'])}, lengths "
             f"{len(settings['lengths_m'])} (snapped to the {settings['mesh_mm']:.3g} mm mesh)"
             + (f"; as-built Monte Carlo of {settings['beams']} beams per point" if settings["beams"] else "")
             + f". {n_err} points refused." + (f" Dropped (off the beam): {settings['dropped']}."
                                               if settings["dropped"] else ""), "",
             "Metrics: modal Gramians, Hankel singular values and H2 norms per mode (Gawronski 1998, ch. 4 and 8; "
             "Hac & Liu 1993), the spillover index of the modes above the band, the gate's margins on the truth "
             "plant and the white-noise tip-std reduction (smartbeam.studies.sweep.point).", ""]
    for cid, rows in best.items():
        lines += [f"## {cid}", "", "| rank | start [mm] | length [mm] | reduction [dB] | disk alpha | delay margin "
                  "[samples] | spillover index | case file |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        if not rows:
            lines.append("| - | no placement passes the gate | | | | | | |")
        for k, (r, fname) in enumerate(rows, 1):
            c = r[cid]
            dm = c["delay_margin_samples"]
            lines.append(f"| {k} | {r['start_m'] * 1e3:.1f} | {r['length_m'] * 1e3:.1f} | {c['reduction_db']:.2f} | "
                         f"{c['disk_alpha']:.3f} | {'inf' if dm is None else f'{dm:.2f}'} | "
                         f"{r['spillover_index']:.3g} | {fname or '-'} |")
        lines.append("")
    return "\n".join(lines) + "\n"

