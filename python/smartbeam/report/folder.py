"""The report folder: refused unless it is new, empty or a previous report (its manifest), and replaced as a
whole at the end, so that an interrupted run never leaves a half-written report and no user's file is deleted."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from ..errors import InputError

MARKER = "results.json"
# The report's own list of the files it wrote, one name a line: a later report into the same folder replaces
# exactly these and refuses a folder holding anything else (a user's file is never deleted).
MANIFEST = "smartbeam-report-files.txt"
_MANIFEST_HEAD = "# smartbeam report: the files this report wrote (a new report replaces exactly these)"
# The files of a report written before the manifest existed (smartbeam <= 0.2.0): such a folder is recognised
# only when it holds nothing else.
LEGACY_FILES = frozenset({
    "report.md", MARKER, "comparison_with_paper.png", "fig3_initial_velocity_feedback.png",
    "fig4_initial_optimal.png", "fig5_white_noise_velocity_feedback.png", "fig6_white_noise_optimal.png",
    "fig7_receptance_velocity_feedback.png", "fig8_receptance_output_weighting.png",
    "fig9_receptance_state_weighting.png"})


def _manifest_names(folder: Path):
    """The names the manifest in ``folder`` lists, or None when there is no manifest."""
    path = folder / MANIFEST
    if not path.is_file():
        return None
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--out {folder}: its report manifest {MANIFEST} cannot be read ({exc})") from None
    return {ln for ln in text.splitlines() if ln and not ln.startswith("#")} | {MANIFEST}


def check_output_folder(out) -> Path:
    """The report folder ``out``, resolved, if it may be written: absent, empty, or a previous report holding
    only the files that report wrote (its manifest's, or for a report without manifest only the known report
    files).  Anything else is refused before any work is done: the report replaces the folder as a whole and
    must never delete a user's files."""
    out = Path(out).resolve()
    if out.exists():
        if not out.is_dir():
            raise InputError(f"--out {out}: is a file, not a folder")
        entries = {p.name for p in out.iterdir()}
        if entries:
            own = _manifest_names(out)
            if own is None:
                own = LEGACY_FILES if {MARKER, "report.md"} <= entries else set()
            foreign = sorted(entries - own)
            if foreign:
                shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
                raise InputError(f"--out {out}: the folder exists and is not a smartbeam report: it holds files no report wrote "
                                 f"({shown}); choose a new or empty folder")
    try:  # the report is assembled beside its destination: probe that this works at all
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(tempfile.mkdtemp(prefix=f".{out.name}.probe.", dir=out.parent))
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write there ({exc.strerror})") from None
    return out


def replace_folder(tmp: Path, out: Path) -> None:
    """Put the finished report folder ``tmp`` in place of ``out`` (check_output_folder's rules, checked again
    here: files may have appeared while the study ran).  The old report is moved to a fresh, uniquely named
    sibling and deleted only after the new one is in place; nothing else beside ``out`` is touched."""
    out = check_output_folder(out)
    if not out.exists():
        os.replace(tmp, out)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))  # empty: rename may replace it
    os.replace(out, old)
    try:
        os.replace(tmp, out)
    except BaseException:
        os.replace(old, out)
        raise
    shutil.rmtree(old)


