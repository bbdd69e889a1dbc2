"""The robustness folder: ``--out`` checked before any work, and robustness.json / .md / .png written as one set
(smartbeam.folders.write_folder: the manifest rule, the folder's lock, one swap); robustness.json is streamed
record by record (a 1e5-beam run's text is never in memory)."""

from __future__ import annotations

from pathlib import Path

from ...folders import check_folder, write_folder
from .report import markdown, plot_png, result_json_parts
from .settings import CHUNKS_DIR, FILES


def _owned(folder: Path, entries) -> set:
    """What a run wrote in ``folder``: its chunk store (CHUNKS_DIR, a run in progress or interrupted) and the
    three result files, recognised by robustness.json among them (a user's own robustness.md alone is refused,
    never replaced). The store is not carried into the new folder: it goes with the old one once the results
    are in place."""
    return {CHUNKS_DIR} | (set(FILES) if "robustness.json" in entries else set())


def check_out(out) -> Path:
    """``--out``, refused before any work (smartbeam.fileio's rule: a new or empty folder, or one an earlier run
    wrote; nothing is created here)."""
    return check_folder(out, _owned, "--out", manifest=None)


def write(res, out) -> list:
    """Write robustness.json, .md, .png into ``out``, the folder replaced as a whole under its lock
    (smartbeam.folders.write_folder: the old set or the new one, never a user's file lost); their paths."""
    files = {"robustness.json": lambda: (p.encode("utf-8") for p in result_json_parts(res)),
             "robustness.md": markdown(res).encode("utf-8"), "robustness.png": plot_png(res)}
    write_folder(out, files, _owned, "--out", manifest=None)
    return [Path(out) / n for n in files]
