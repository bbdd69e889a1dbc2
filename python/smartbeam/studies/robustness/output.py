"""The robustness folder: ``--out`` checked before any work, and robustness.json / .md / .png written as one set
(each staged to a temporary file beside its target, then all renamed in; if a step fails the files already
replaced are put back, so the folder holds the old set or the new one, never a mixture or a half-written file).
robustness.json is streamed to its temporary file record by record (a 1e5-beam run's text is never in memory)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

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


def _stage(folder: Path, name: str, parts) -> Path:
    """``parts`` (bytes) into a new temporary file in ``folder`` (mode as an ordinary open() gives), synced."""
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    with os.fdopen(fd, "wb") as fh:
        for p in parts:
            fh.write(p)
        fh.flush()
        os.fsync(fh.fileno())
    return Path(tmp)


def write(res, out) -> list:
    """Write robustness.json, .md, .png into ``out`` as one set (module docstring); their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    makers = {"robustness.json": lambda: (p.encode("utf-8") for p in result_json_parts(res)),
              "robustness.md": lambda: [markdown(res).encode("utf-8")],
              "robustness.png": lambda: [plot_png(res)]}
    staged, backups, placed = {}, {}, []
    try:
        for name, make in makers.items():
            staged[name] = _stage(out, name, make())
        for name, tmp in staged.items():
            target = out / name
            if target.exists():
                backups[name] = out / f".{name}.old"
                os.replace(target, backups[name])
            placed.append(name)
            os.replace(tmp, target)
    except BaseException:
        for name in placed:                   # put the old set back
            try:
                if name in backups:
                    os.replace(backups.pop(name), out / name)
                else:
                    (out / name).unlink(missing_ok=True)
            except OSError:
                pass
        raise
    finally:
        for p in [*staged.values(), *backups.values()]:
            try:
                p.unlink(missing_ok=True)
            except OSError:
                pass
    return [out / n for n in makers]
