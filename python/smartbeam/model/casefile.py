"""Reading a case file: the packaged built-in case, the file's bytes (bounded) and its TOML table.

The validation of what the table says is :mod:`smartbeam.model.case`'s; every failure here is a
:class:`~smartbeam.errors.CaseError` naming the file.
"""

from __future__ import annotations

import sys
from importlib import resources
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python < 3.11 (a version check, not a try: mypy follows the branch of the Python it checks for)
    import tomli as tomllib

from ..errors import CaseError


def builtin_case_path() -> Path:
    """The packaged file of the built-in case (the paper's beam).

    Returns
    -------
    pathlib.Path
        ``smartbeam/cases/paper.toml`` in the installed package.
    """
    return Path(str(resources.files("smartbeam") / "cases" / "paper.toml"))


MAX_CASE_BYTES = 1 << 20  # a case file is a few kB; this bounds what a wrong path (/dev/zero) can make us read


def read_case_bytes(path) -> bytes:
    """The bytes of a case file, at most MAX_CASE_BYTES (a larger file, or an endless one, is refused).

    Parameters
    ----------
    path : str or os.PathLike
        The case file.

    Returns
    -------
    bytes
        Its content.

    Raises
    ------
    CaseError
        It cannot be read, is not a regular file, or is too large.
    """
    from ..fileio import NotRegularFileError, read_regular

    try:  # a regular file only (fileio.read_regular): a FIFO would block for ever, a device never end
        data = read_regular(path, MAX_CASE_BYTES + 1)
    except NotRegularFileError as exc:
        raise CaseError("<file>", str(path), f"is {exc.what}, not a regular file: a case is a TOML file") from None
    except OSError as exc:
        raise CaseError("<file>", str(path), f"cannot be read ({exc.strerror})") from None
    if len(data) > MAX_CASE_BYTES:
        raise CaseError("<file>", str(path), f"is larger than {MAX_CASE_BYTES} bytes: not a case file")
    return data


def parse_case_bytes(data: bytes, source: str) -> dict:
    """The TOML table of a case file's bytes; TOML is UTF-8 whatever the locale.

    Parameters
    ----------
    data : bytes
        The file's bytes.
    source : str
        The file's name, which every failure names.

    Returns
    -------
    dict
        The parsed TOML.

    Raises
    ------
    CaseError
        Not UTF-8, or not TOML.
    """
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CaseError("<file>", source, f"is not UTF-8 text (TOML is UTF-8): byte {exc.start} is "
                        f"0x{data[exc.start]:02x}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError("<file>", source, f"is not valid TOML ({exc})") from None
    except RecursionError:
        raise CaseError("<file>", source, "nests its tables or arrays too deeply to be a case file") from None


def case_source(path) -> tuple:
    """The bytes of a case file and its display name; the built-in case's packaged file for None.

    These bytes are what every input hash covers (:mod:`smartbeam.provenance`).

    Parameters
    ----------
    path : str, os.PathLike or None
        The case file, or None for the built-in case.

    Returns
    -------
    data : bytes
        The file's bytes.
    name : str
        Its display name (the file's name, or ``"<built-in paper.toml>"``).
    """
    if path is None:
        return builtin_case_path().read_bytes(), "<built-in paper.toml>"
    return read_case_bytes(path), Path(path).name
