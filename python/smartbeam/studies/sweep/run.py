"""The sweep run: the design points in chunks on the executor (resumable), then the table, maps and case files."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from ..._version import __version__
from ...discrete.contract import Options
from ...model.case import builtin_case_path, load_case
from ...progress import ProgressBar
from ..executor import ChunkStore, Records, Scheduler, execute, fingerprint, plan_chunks
from ...folders import check_folder, write_folder
from ..robustness.scatter import Scatter
from .grid import grid_points, list_points
from .point import SweepPayload, evaluate_points
from .report import best_points, csv_text, jsonl_text, map_png, markdown, placed_case_text

CHUNKS_DIR = "sweep.chunks"
DEFAULT_CHUNK = 2            # design points per task: one point is a full design (seconds)


@dataclass(frozen=True)
class SweepResult:
    settings: dict
    records: list            # one per design point, by index
    elapsed_s: float
    chunks: dict             # {"total", "resumed", "computed", "size"}


def run_sweep(case=None, starts=(), lengths=(), points_file=None, controllers=("lqg_x_white_noise",),
              beams: int = 0, seed: int = 1, scheduler: Scheduler | None = None, chunk: int = DEFAULT_CHUNK,
              workdir=None, progress=None, bar_stream=None, opts: Options | None = None) -> SweepResult:
    """Evaluate every design point (smartbeam.studies.sweep.point) of the grid ``starts`` x ``lengths`` [m] or of
    ``points_file``; ``workdir``: where the finished chunks go (resumable, smartbeam.studies.executor)."""
    t0 = time.perf_counter()
    base = load_case(case) if not hasattr(case, "patches") else case
    opts = (opts or Options()).validate()
    pts, dropped = list_points(base, points_file) if points_file else grid_points(base, starts, lengths)
    payload = SweepPayload(case=base, controllers=tuple(controllers), opts=opts, beams=int(beams), seed=int(seed),
                           scatter=Scatter())
    chunks = plan_chunks(pts, chunk)
    scheduler = scheduler or Scheduler("pool", 1)
    store = None
    if workdir is not None:
        fp = fingerprint({"study": "sweep", "version": __version__, "case": repr(base), "points":
                          [(p.start_m, p.length_m) for p in pts], "controllers": list(controllers), "beams": beams,
                          "seed": seed, "options": opts.as_dict(), "chunk": chunk})
        store = ChunkStore(workdir, fp, len(chunks))
    done = store.done() if store is not None else set()
    if progress:
        progress(f"{len(pts)} design points x {len(controllers)} controllers"
                 + (f", {beams} as-built beams each" if beams else "") + f" on {scheduler.describe()}, "
                 f"{len(chunks)} chunks of {chunk}" + (f", {len(done)} already done (resumed)" if done else ""))
    bar = ProgressBar(len(pts), label="points", stream=bar_stream, start=sum(len(chunks[k]) for k in done))
    per_chunk = execute(evaluate_points, payload, chunks, scheduler, store, bar)
    recs = Records(chunks=per_chunk) if store is None else Records(store=store, sizes=[len(c) for c in chunks])
    records = list(recs)
    settings = {"case": base.name, "case_source": base.source, "controllers": list(controllers),
                "starts_m": sorted({p.start_m for p in pts}), "lengths_m": sorted({p.length_m for p in pts}),
                "points": len(pts), "dropped": [list(d) for d in dropped], "beams": beams, "seed": seed,
                "scatter": asdict(payload.scatter), "options": opts.as_dict(),
                "mesh_mm": 1e3 * base.length / base.elements, "version": __version__}
    return SweepResult(settings=settings, records=records, elapsed_s=time.perf_counter() - t0,
                       chunks={"total": len(chunks), "resumed": len(done), "computed": len(chunks) - len(done),
                               "size": chunk})


def _case_text(source: str) -> str:
    path = builtin_case_path() if source.startswith("<built-in") else Path(source)
    return path.read_text(encoding="utf-8")


def write_sweep(res: SweepResult, out, best_k: int = 3) -> list:
    """sweep.csv, sweep.jsonl, sweep.md, sweep.json (settings and best points), one map per controller and the
    best points' case files (best/<id>-<rank>.toml), as one set; their paths."""
    import json

    recs = res.records
    text = _case_text(res.settings["case_source"])
    best, files, notes = {}, {}, []
    for cid in res.settings["controllers"]:
        rows: list[tuple[dict, str | None]] = []
        for k, r in enumerate(best_points(recs, cid, best_k)[0], 1):
            c = r[cid]
            name = f"best/{cid}-{k}.toml"
            header = (f"smartbeam sweep: {cid} rank {k} of {len(recs)} placements: patch pair at "
                      f"{r['start_m'] * 1e3:.1f} mm, {r['length_m'] * 1e3:.1f} mm long;\nwhite-noise tip std "
                      f"reduction {c['reduction_db']:.2f} dB, disk alpha {c['disk_alpha']:.3f} on the truth plant. "
                      f"Generated from {res.settings['case_source']}.")
            try:
                body = placed_case_text(text, r["start_m"], r["length_m"], header)
            except ValueError as exc:
                notes.append(f"no case files: {exc}")
                rows.append((r, None))
                continue
            files[name] = (lambda b=body: [b.encode("utf-8")])
            rows.append((r, name))
        best[cid] = rows
    summary = {"settings": res.settings, "best": {cid: [{"index": r["index"], "start_m": r["start_m"],
                                                         "length_m": r["length_m"], **r[cid], "case_file": f}
                                                        for r, f in rows] for cid, rows in best.items()},
               "run": {"elapsed_s": res.elapsed_s, "chunks": res.chunks}, "notes": sorted(set(notes))}
    makers: dict[str, Callable[[], list]] = {"sweep.csv": lambda: [csv_text(recs).encode()], "sweep.jsonl": lambda: [jsonl_text(recs).encode()],
              "sweep.json": lambda: [(json.dumps(summary, indent=1, allow_nan=False) + "\n").encode()],
              "sweep.md": lambda: [markdown(res.settings, recs, best).encode()]}
    if len(res.settings["starts_m"]) * len(res.settings["lengths_m"]) >= 1:
        for cid in res.settings["controllers"]:
            # (mypy cannot type a lambda's default argument, the loop's controller bound at definition)
            makers[f"sweep-map-{cid}.png"] = (lambda c=cid: [map_png(recs, c, c)])  # type: ignore[misc]
    makers.update(files)
    write_folder(out, makers, _owned, "--out", manifest=None)
    return [Path(out) / n for n in makers]


def _owned(folder: Path, entries) -> set:
    """What a sweep wrote in ``folder``: its chunk store, and (recognised by sweep.json) its tables, maps and
    best/ case files. A user's file is never replaced: anything else is refused."""
    own = {CHUNKS_DIR}
    if "sweep.json" in entries:
        own |= {n for n in entries if n in ("sweep.csv", "sweep.jsonl", "sweep.json", "sweep.md", "best")
                or (n.startswith("sweep-map-") and n.endswith(".png"))}
    return own


def check_out(out) -> Path:
    """``--out`` of a sweep, refused before any work (smartbeam.fileio's rule with _owned)."""
    return check_folder(out, _owned, "--out", manifest=None)
