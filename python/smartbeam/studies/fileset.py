"""A study's output files written as one set: each staged to a temporary file beside its target (streamed from
pieces, so a large table is never in memory whole), then all renamed in; if a step fails the files already
replaced are put back, so the folder holds the old set or the new one, never a mixture or a half-written file.
(A general folder writer with a manifest and a lock is planned in smartbeam.fileio, issue 14: this is the
studies' until then.)"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _stage(folder: Path, name: str, parts) -> Path:
    """``parts`` (bytes) into a new temporary file in ``folder`` (mode as an ordinary open() gives), synced."""
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{Path(name).name}.", suffix=".tmp")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as fh:
            for p in parts:
                fh.write(p)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def write_set(out, makers: dict) -> list:
    """Write ``makers`` (relative file name -> a callable returning an iterable of bytes) into the folder
    ``out`` as one set (module docstring); the paths written, in ``makers``' order."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    staged, backups, placed = {}, {}, []
    try:
        for name, make in makers.items():
            (out / name).parent.mkdir(parents=True, exist_ok=True)
            staged[name] = _stage((out / name).parent, name, make())
        for name, tmp in staged.items():
            target = out / name
            if target.exists():
                backups[name] = target.with_name(f".{target.name}.old")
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
