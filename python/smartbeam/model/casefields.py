"""The field readers of the case validation (:mod:`smartbeam.model.case`): each checks one field of the parsed
TOML and names it, its value and what is allowed in a :class:`~smartbeam.errors.CaseError`."""

from __future__ import annotations

import math

from ..errors import CaseError


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _table(d: dict, key: str, required: bool = True) -> dict:
    leaf = key.split(".")[-1]
    if leaf not in d:
        if required:
            raise CaseError(key, None, "is missing (a table is required)")
        return {}
    v = d[leaf]
    if not isinstance(v, dict):
        raise CaseError(key, v, "must be a table")
    return v


def _number(d: dict, key: str, default=None) -> float:
    leaf = key.split(".")[-1]
    if leaf not in d:
        if default is None:
            raise CaseError(key, None, "is missing (a number is required)")
        return float(default)
    v = d[leaf]
    if not _is_number(v):
        raise CaseError(key, v, "must be a finite number")
    return float(v)


def _positive(d: dict, key: str, bounds=None) -> float:
    v = _number(d, key)
    if v <= 0.0:
        raise CaseError(key, v, "must be > 0")
    if bounds is not None:
        _within(key, v, bounds)
    return v


def _within(key: str, v: float, bounds) -> None:
    lo, hi, unit, why = bounds
    if not lo <= abs(v) <= hi:
        raise CaseError(key, v, f"must lie in [{lo:g}, {hi:g}] {unit} in magnitude ({why})")


def _integer(d: dict, key: str, minimum: int) -> int:
    leaf = key.split(".")[-1]
    v = d.get(leaf)
    if not isinstance(v, int) or isinstance(v, bool) or v < minimum:
        raise CaseError(key, v, f"must be an integer >= {minimum}")
    return v


def _choice(d: dict, key: str, allowed, default=None) -> str:
    leaf = key.split(".")[-1]
    if leaf not in d:
        if default is None:
            raise CaseError(key, None, f"is missing; allowed: {', '.join(map(repr, allowed))}")
        return default
    v = d[leaf]
    if v not in allowed:
        raise CaseError(key, v, f"allowed: {', '.join(map(repr, allowed))}")
    return v


def _unknown(d: dict, where: str, known: set) -> None:
    for k in d:
        if k not in known:
            raise CaseError(f"{where}.{k}", d[k], f"unknown field; known: {', '.join(sorted(known))}")
