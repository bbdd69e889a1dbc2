"""The robustness folder: ``--out`` checked before any work, and robustness.json / .md / .png written as one set
(smartbeam.studies.fileset: the old set or the new one, never a mixture); robustness.json is streamed record by
record (a 1e5-beam run's text is never in memory)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..fileset import write_set
from .report import markdown, plot_png, result_json_parts
from .settings import RobustnessError


def check_out(out) -> Path:
    """``--out``, refused before any work when it is a file or cannot be written (nothing is created here: the
    folder is made when the results are written)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RobustnessError("--out", str(out), "is a file, not a folder")
    if out.is_dir():
        try:
            fd, probe = tempfile.mkstemp(dir=out, prefix=".probe.")
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            raise RobustnessError("--out", str(out), f"cannot be written ({exc.strerror or exc})") from None
        return out
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise RobustnessError("--out", str(out), f"cannot be created ({parent} is not a writable folder)")
    return out


def write(res, out) -> list:
    """Write robustness.json, .md, .png into ``out`` as one set (smartbeam.studies.fileset); their paths."""
    return write_set(out, {"robustness.json": lambda: (p.encode("utf-8") for p in result_json_parts(res)),
                           "robustness.md": lambda: [markdown(res).encode("utf-8")],
                           "robustness.png": lambda: [plot_png(res)]})
