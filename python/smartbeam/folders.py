"""The one folder writer of every command that writes a folder, so that nothing is lost or mixed.

Folders: ``write_folder`` (or the ``replace_folder`` context for a writer that makes its files itself) is the
one folder writer of every command that writes a folder (codegen's headers, the study's report, robustness):

* the manifest rule: a folder is written only when it is absent, empty, or holds only files an earlier run of
  the same command wrote (its manifest, or the command's own ``owned`` rule); anything else is refused before
  any work, so a user's file is never replaced or deleted;
* the new set of files is made whole in a sibling temporary folder and swapped with the old folder in one
  rename (``renameat2(RENAME_EXCHANGE)``): a kill -9 at any instant leaves the old set or the new one, whole
  (where the file system cannot exchange, two renames with a gap in which the folder is absent);
* an advisory lock (``fcntl.flock`` on ``LOCK_FILE`` in the folder) is held from the check to the swap; a second
  writer is refused with a message naming the lock's holder;
* temporaries are named ``.<name>.smartbeam-tmp.<pid>.<random>``; a later writer removes those of processes that
  no longer run (a kill -9 leaves one), never those of a live process.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import os
import re
import shutil
import tempfile
from pathlib import Path

from .errors import FileInputError
from .fileio import _umask, atomic_write_text

LOCK_FILE = ".smartbeam.lock"
MANIFEST_FILE = "smartbeam-files.txt"
TMP_TAG = "smartbeam-tmp"


class FolderBusyError(FileInputError):
    """The output folder's lock is held by another writer."""


def read_manifest(folder: Path, entries=None, manifest: str = MANIFEST_FILE, label: str = "--out"):
    """The names the manifest ``manifest`` in ``folder`` lists (itself included), or None without one.

    Parameters
    ----------
    folder : pathlib.Path
        The folder holding the manifest.
    entries : set of str, optional
        The folder's entries (not used to read the manifest).
    manifest : str, optional
        The manifest's file name in ``folder``.
    label : str, optional
        The option named in an error message.

    Returns
    -------
    set of str or None
        The names the manifest lists, itself included; None when there is no manifest.

    Raises
    ------
    FileInputError
        When the manifest cannot be read.
    """
    path = Path(folder) / manifest
    if not path.is_file():
        return None
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise FileInputError(f"{label} {folder}: its manifest {manifest} cannot be read ({exc})") from None
    return {ln for ln in text.splitlines() if ln and not ln.startswith("#")} | {manifest}


def _out_path(out, label: str) -> Path:
    s = os.fspath(out)
    if s == "":
        raise FileInputError(f"{label} '': an empty name is no folder; give the folder to write")
    p = Path(s).absolute()
    if p.parent == p:
        raise FileInputError(f"{label} {s}: the root folder cannot be replaced; give a folder of its own")
    # '.' and '..' resolve to a folder that is the working directory or holds it: replacing it as a whole would
    # pull the working directory from under the user. The name as given, not resolved, decides.
    if Path(s).name in ("", ".", "..") or os.path.normpath(s) in (".", "..") or \
            Path.cwd().resolve().is_relative_to(p.resolve()):
        raise FileInputError(f"{label} {s}: is the working directory or holds it; give a folder of its own")
    return p.parent.resolve() / p.name


def check_folder(out, owned=None, label: str = "--out", manifest: str | None = MANIFEST_FILE) -> Path:
    """``out`` as an absolute path, if a command may replace it.

    A command may replace it when it is absent, empty, or holding only files an earlier run wrote.  Anything
    else is refused.

    Parameters
    ----------
    out : str or os.PathLike
        The folder to write.
    owned : callable, optional
        ``owned(folder, entries)`` -> the names the earlier run wrote, or None for none; default: the
        manifest's names.
    label : str, optional
        The option named in an error message.
    manifest : str or None, optional
        The manifest's file name; None for no manifest.

    Returns
    -------
    pathlib.Path
        ``out`` as an absolute path.

    Raises
    ------
    FileInputError
        Naming the first foreign files, when the folder holds files no earlier run wrote (or ``out`` is a
        link, a file, or no folder of its own).
    """
    out = _out_path(out, label)
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise FileInputError(f"{label} {out}: is {'a link' if out.is_symlink() else 'a file'}, not a folder")
    if out.is_dir():
        entries = {p.name for p in out.iterdir()} - {LOCK_FILE}
        if entries:
            if owned is not None:
                own = owned(out, entries)
            else:
                own = read_manifest(out, entries, manifest, label) if manifest else None
            foreign = sorted(entries - set(own or ()))
            if foreign:
                shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
                raise FileInputError(f"{label} {out}: the folder holds files this command did not write ({shown}); "
                                     "choose a new or empty folder (its files are never replaced)")
    return out


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return True  # not ours to judge
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep_stale(parent: Path, name: str) -> list[Path]:
    """Remove ``.<name>.smartbeam-tmp.<pid>.*`` in ``parent`` whose process no longer runs.

    Parameters
    ----------
    parent : pathlib.Path
        The folder holding the temporaries.
    name : str
        The name of the folder the temporaries were made for.

    Returns
    -------
    list of pathlib.Path
        The removed paths.
    """
    pat = re.compile(r"\." + re.escape(name) + r"\." + TMP_TAG + r"\.(\d+)\.[^/]+\Z")
    removed: list[Path] = []
    try:
        names = os.listdir(parent)
    except OSError:
        return removed
    for n in names:
        m = pat.match(n)
        if not m or _pid_alive(int(m.group(1))):
            continue
        p = Path(parent) / n
        try:
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
            removed.append(p)
        except OSError:
            pass
    return removed


@contextlib.contextmanager
def folder_lock(folder: Path, label: str = "--out"):
    """Hold the advisory lock of ``folder`` (flock on ``folder/LOCK_FILE``).

    The lock file is removed on release, so a folder is left as it was found; a locker checks after locking
    that its lock file is still the folder's (not one removed or swapped away meanwhile).

    Parameters
    ----------
    folder : pathlib.Path
        The folder to lock.
    label : str, optional
        The option named in an error message.

    Yields
    ------
    None
        While the lock is held.

    Raises
    ------
    FolderBusyError
        When another process holds the lock.
    """
    path = Path(folder) / LOCK_FILE
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666 & ~_umask())
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            except OSError:
                holder = ""
            os.close(fd)
            raise FolderBusyError(f"{label} {folder}: another smartbeam process{' (pid ' + holder + ')' if holder else ''} "
                                  f"is writing this folder (its lock {LOCK_FILE} is held); wait for it to end") from None
        except BaseException:
            os.close(fd)
            raise
        try:
            same = os.stat(path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield
    finally:
        try:
            if os.stat(path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino:
                os.unlink(path)
        except OSError:
            pass
        os.close(fd)


_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2 RENAME_EXCHANGE); False where the system cannot."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    e = ctypes.get_errno()
    if e in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(e, os.strerror(e), str(b))


def _new_tmp(out: Path) -> Path:
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.{TMP_TAG}.{os.getpid()}.", dir=out.parent))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp's 0700 -> the mode of an ordinary new folder
    return tmp


@contextlib.contextmanager
def replace_folder(out, owned=None, label: str = "--out", manifest: str | None = MANIFEST_FILE,
                   manifest_head: str = "# smartbeam: the files this command wrote (a new run replaces exactly these)"):
    """Make a new set of files in the yielded temporary folder; on a clean exit it replaces ``out`` whole.

    ``out`` is checked (check_folder) and locked (folder_lock) on entry and checked again before the swap; with
    ``manifest``, a manifest listing every file is added.  On an error the temporary folder is removed and
    ``out`` is as it was (a folder this call created for its lock is removed again).

    Parameters
    ----------
    out : str or os.PathLike
        The folder to replace.
    owned : callable, optional
        ``owned(folder, entries)`` -> the names an earlier run wrote (see :func:`check_folder`).
    label : str, optional
        The option named in an error message.
    manifest : str or None, optional
        The manifest's file name; None for no manifest.
    manifest_head : str, optional
        The manifest's first (comment) line.

    Yields
    ------
    pathlib.Path
        The temporary folder in which to make the new files.

    Raises
    ------
    FileInputError
        When ``out`` may not be replaced (:func:`check_folder`), cannot be created, or nothing can be written
        beside it.
    FolderBusyError
        When another process holds the folder's lock.
    """
    out = check_folder(out, owned, label, manifest)
    created = False
    try:
        out.mkdir(parents=True)
        created = True
    except FileExistsError:
        pass
    except OSError as exc:
        raise FileInputError(f"{label} {out}: cannot be created ({exc.strerror or exc})") from None
    tmp = None
    try:
        with folder_lock(out, label):
            sweep_stale(out.parent, out.name)
            check_folder(out, owned, label, manifest)  # again, under the lock
            try:
                tmp = _new_tmp(out)
            except OSError as exc:
                raise FileInputError(f"{label} {out}: cannot write beside it in {out.parent} "
                                     f"({exc.strerror or exc})") from None
            yield tmp
            if manifest:
                names = sorted({p.name for p in tmp.iterdir()} | {manifest})
                atomic_write_text(tmp / manifest, "\n".join([manifest_head, *names]) + "\n")
            check_folder(out, owned, label, manifest)  # files may have appeared while the work ran
            if not _exchange(tmp, out):
                # No exchange on this file system: two renames, the old folder kept aside until the new is in.
                old = Path(tempfile.mkdtemp(prefix=f".{out.name}.{TMP_TAG}.{os.getpid()}.", dir=out.parent))
                os.replace(out, old)
                try:
                    os.replace(tmp, out)
                except BaseException:
                    os.replace(old, out)
                    raise
                tmp = old
        created = False
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        if created:
            with contextlib.suppress(OSError):
                out.rmdir()


def write_folder(out, files: dict, owned=None, label: str = "--out", manifest: str | None = MANIFEST_FILE,
                 **kwargs) -> dict:
    """Replace ``out`` with exactly ``files`` by replace_folder's rules.

    An unchanged file is carried over with its modification time (a build depending on it is not redone).

    Parameters
    ----------
    out : str or os.PathLike
        The folder to replace.
    files : dict
        {relative name, '/' for subfolders: bytes, str, or a callable returning an iterable of bytes}.
    owned : callable, optional
        ``owned(folder, entries)`` -> the names an earlier run wrote (see :func:`check_folder`).
    label : str, optional
        The option named in an error message.
    manifest : str or None, optional
        The manifest's file name; None for no manifest.
    **kwargs
        Passed on to :func:`replace_folder` (``manifest_head``).

    Returns
    -------
    dict
        {name: "written" | "unchanged" | "removed"}.

    Raises
    ------
    FileInputError
        When a name in ``files`` is no file name of the folder, or as :func:`replace_folder`.
    """
    status = {}
    with replace_folder(out, owned, label, manifest, **kwargs) as tmp:
        out = Path(tmp).parent / Path(out).absolute().name
        for name, data in files.items():
            parts_of = name.split("/")
            if any(q in ("", ".", "..") for q in parts_of) or name == LOCK_FILE:
                raise FileInputError(f"{label}: '{name}' is no file name of the folder")
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)  # a relative name may hold subfolders
            # A callable gives the file as an iterable of bytes (streamed: a large table is never whole in memory).
            parts = data() if callable(data) else [data.encode("utf-8") if isinstance(data, str) else bytes(data)]
            old = out / name
            try:
                same = (not callable(data) and old.is_file() and not old.is_symlink()
                        and old.read_bytes() == parts[0])
            except OSError:
                same = False
            if same:
                shutil.copy2(old, tmp / name)
                status[name] = "unchanged"
            else:
                with open(tmp / name, "wb") as fh:
                    for part in parts:
                        fh.write(part)
                    fh.flush()
                    os.fsync(fh.fileno())
                status[name] = "written"
        if out.is_dir():
            for p in out.iterdir():
                if p.name not in {f.split("/")[0] for f in files} and p.name not in (LOCK_FILE, manifest):
                    status[p.name] = "removed"
    return status
