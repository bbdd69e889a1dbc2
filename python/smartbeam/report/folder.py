"""The report folder: refused unless it is new, empty or a previous report (its manifest), and replaced as a
whole at the end (smartbeam.fileio: the manifest rule, the folder's lock, one swap), so that an interrupted or
killed run never leaves a half-written report and no user's file is deleted."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from ..errors import InputError
from ..folders import TMP_TAG, check_folder, read_manifest
from ..folders import replace_folder as fileio_replace_folder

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


def _owned(folder: Path, entries) -> set:
    """The files of ``folder`` an earlier report wrote: its manifest's, or for a report without manifest only the
    known report files, and only when it holds results.json and report.md."""
    own = read_manifest(folder, entries, MANIFEST)
    if own is None:
        own = LEGACY_FILES if {MARKER, "report.md"} <= set(entries) else set()
    return own


def check_output_folder(out) -> Path:
    """The report folder ``out``, absolute, if it may be written: absent, empty, or a previous report holding
    only the files that report wrote (smartbeam.folders.check_folder with the report's manifest).  Anything else
    is refused before any work is done: the report replaces the folder as a whole and must never delete a
    user's files."""
    out = check_folder(out, _owned, "--out", MANIFEST)
    try:  # the report is assembled beside its destination: probe that this works at all
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(tempfile.mkdtemp(prefix=f".{out.name}.{TMP_TAG}.{os.getpid()}.", dir=out.parent))
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write there ({exc.strerror})") from None
    return out


def new_report_folder(out):
    """The context in which a report is made: yields the temporary folder that replaces ``out`` as a whole on a
    clean exit (smartbeam.folders.replace_folder: checked and locked, the manifest added, one swap)."""
    return fileio_replace_folder(out, _owned, "--out", MANIFEST, _MANIFEST_HEAD)


def replace_folder(tmp: Path, out: Path) -> None:
    """Put the files of the finished folder ``tmp`` in place of ``out`` as a whole (new_report_folder's rules);
    ``tmp`` is removed."""
    with new_report_folder(out) as new:
        for p in Path(tmp).iterdir():
            os.replace(p, new / p.name)
    shutil.rmtree(tmp, ignore_errors=True)
