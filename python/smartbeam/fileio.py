"""Writing files so that nothing is lost or half-written, and reading only what is a file.

``atomic_write_bytes`` writes a temporary file beside the target (``mkstemp``: O_CREAT|O_EXCL, a name nobody
can predict, never through a link) and renames it over the target at the end; ``read_regular`` reads a regular
file only (a FIFO would block, a device never end).  Folders: :mod:`smartbeam.folders`.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import FileInputError


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


class NotRegularFileError(FileInputError):
    """A path to read that is not a regular file.

    Parameters
    ----------
    path : str or os.PathLike
        The path that was to be read.
    what : str
        What it is instead: a FIFO, a device, a folder, a socket.
    """

    def __init__(self, path, what: str):
        self.what = what
        super().__init__(f"{path}: is {what}, not a regular file")


def read_regular(path, limit: int) -> bytes:
    """At most ``limit`` bytes of the regular file ``path``.

    Opened without blocking (a FIFO would block the open for ever) and refused unless fstat says it is regular.

    Parameters
    ----------
    path : str or os.PathLike
        The file to read.
    limit : int
        The most bytes to read.

    Returns
    -------
    bytes
        The file's first ``limit`` bytes (all of it when shorter).

    Raises
    ------
    NotRegularFileError
        When fstat says ``path`` is not a regular file.
    OSError
        As the system's.
    """
    import stat

    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise NotRegularFileError(path, "a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                                      else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket")
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb") as fh:
            fd = -1
            return fh.read(limit)
    finally:
        if fd >= 0:
            os.close(fd)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all (a temporary file beside it, fsync, then a rename).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write; its folder is created if missing.  An existing file is replaced.
    data : bytes
        The file's new content.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        # mkstemp creates the file 0600; give it the mode an ordinary open() would (0666 less the umask).
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` as UTF-8, atomically (:func:`atomic_write_bytes`).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    text : str
        The file's new content.
    """
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_savefig(fig, path, **kwargs) -> None:
    """Save a matplotlib figure to ``path`` atomically: rendered in memory, then :func:`atomic_write_bytes`.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or os.PathLike
        The image file; its suffix is the format (``.png`` when there is none).
    **kwargs
        Passed on to ``fig.savefig`` (``dpi`` ...).
    """
    import io

    buf = io.BytesIO()
    fmt = Path(path).suffix.lstrip(".") or "png"
    fig.savefig(buf, format=fmt, **kwargs)
    atomic_write_bytes(path, buf.getvalue())


# ---------------------------------------------------------------------------------------------------------------
# Folders
# ---------------------------------------------------------------------------------------------------------------

