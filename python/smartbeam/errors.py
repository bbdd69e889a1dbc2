"""The package's error types: one hierarchy, so that the command line maps them by type, not by module.

``SmartbeamError`` is the root; ``InputError`` is bad input (a case field, an option, a file: exit 2 on the
command line); ``RefusedError`` is a result refused by a check (the margin gate: exit 3).  Anything else that
escapes is a bug (exit 70).
"""

from __future__ import annotations


class SmartbeamError(Exception):
    """Root of every error smartbeam raises on purpose."""


class InputError(SmartbeamError, ValueError):
    """Bad input: a case field, a command-line option or a file; the message names it and what is allowed."""


class RefusedError(SmartbeamError, ValueError):
    """A result refused by a check (a loop below the margin gate, unstable with the design plant)."""


class CaseError(InputError):
    """A case field with a value that is not allowed.

    Parameters
    ----------
    field_name : str
        The field's dotted name in the case file (``"study.initial.CGVF.gain"``); kept as ``.field``.
    value : object
        The value given; kept as ``.value``.
    allowed : str
        What is allowed, in words; kept as ``.allowed``.
    """

    def __init__(self, field_name: str, value, allowed: str):
        self.field = field_name
        self.value = value
        self.allowed = allowed
        super().__init__(f"case field '{field_name}' = {value!r}: {allowed}")


class FileInputError(InputError):
    """A file that cannot be read as what it should be (names the file and, where known, the line and field)."""


class OptionError(InputError):
    """A discretisation / code-generation option with a value that is not allowed (names the option).

    Parameters
    ----------
    option : str
        The option's name (``"rate_hz"``, ``"--cgvf-corner"``); kept as ``.option``.
    value : object
        The value given; kept as ``.value``.
    allowed : str
        What is allowed, in words; kept as ``.allowed``.
    """

    def __init__(self, option: str, value, allowed: str):
        self.option = option
        self.value = value
        self.allowed = allowed
        super().__init__(f"option '{option}' = {value!r}: {allowed}")


class StabilityError(RefusedError):
    """Code generation refused: a discrete loop fails a check.

    The check is stability with the design plant, or the margin gate with the truth plant.

    Parameters
    ----------
    message : str
        The one-line reason the command line prints.
    checks : iterable
        The failed check objects (StabilityCheck or GateResult); kept as the tuple ``.checks``.
    """

    def __init__(self, message: str, checks):
        self.checks = tuple(checks)
        super().__init__(message)
