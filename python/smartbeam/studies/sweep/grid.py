"""The design points of a sweep: the patch pair's start and length on a grid (or a list), the controllers.

A design point moves the *pair*: the actuator and the sensor patch (bonded face to face, collocated) keep their
faces, thickness and material and get the point's start and length [m], measured from the clamp.  Every value is
snapped to the case's mesh (a patch edge must be a node: smartbeam.model.case), so a grid of 10 starts on the
built-in case's 2.5 mm mesh is 10 nodes; duplicates after snapping are dropped, and the snapped values are the
ones in the table.  A point whose pair would leave the beam is not a point (said in the table's settings).

Grammar of ``--start`` / ``--length``: ``A:B:N`` (N values from A to B, ends included) or ``v1,v2,...``.
``--points FILE``: a CSV with columns ``start_m,length_m`` (one design point per row) instead of the grid.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass

import numpy as np

from ...errors import OptionError
from ...ids import CONTROLLER_IDS, CONTROLLER_NAMES, ID_PARTS

DEFAULT_START = "0.005:0.230:10"
DEFAULT_LENGTH = "0.010:0.060:6"
DEFAULT_CONTROLLERS = "LQG-x,CGVF"
MAX_POINTS = 10_000


@dataclass(frozen=True)
class Point:
    """One design point: its index in the table, the pair's start and length [m]."""

    index: int
    start_m: float
    length_m: float


def parse_values(option: str, text: str) -> list:
    """``A:B:N`` or ``v1,v2,...`` as floats (module docstring)."""
    t = str(text).strip()
    try:
        if ":" in t:
            a, b, count = t.split(":")
            n = int(count)
            if n < 1:
                raise ValueError
            return [float(v) for v in np.linspace(float(a), float(b), n)]
        vals = [float(v) for v in t.split(",") if v.strip()]
        if not vals:
            raise ValueError
        return vals
    except ValueError:
        raise OptionError(option, t, "must be A:B:N (N values from A to B) or a list v1,v2,... in m") from None


def controller_ids(text: str) -> tuple:
    """``--controllers``: study names (LQG-x: its white-noise design, the sweep's performance measure) or header
    ids, linear laws only (CAVF's sign law has no margins)."""
    names = dict((name.lower(), n) for n, name in CONTROLLER_NAMES)
    out = []
    for item in (s.strip() for s in str(text).split(",") if s.strip()):
        cid = item if item in CONTROLLER_IDS else (f"{names[item.lower()]}_white_noise" if item.lower() in names
                                                   else None)
        if cid is None:
            raise OptionError("--controllers", item, f"unknown; allowed: LQG-x, LQG-y, CGVF or an id of "
                              f"{', '.join(CONTROLLER_IDS)}")
        if ID_PARTS[cid][0] == "CAVF":
            raise OptionError("--controllers", item, "CAVF's sign law has no margins to map; allowed: LQG-x, "
                              "LQG-y, CGVF")
        if cid not in out:
            out.append(cid)
    if not out:
        raise OptionError("--controllers", text, "needs at least one controller")
    return tuple(out)


def _snap(case, v: float) -> float:
    h = case.length / case.elements
    return round(round(v / h) * h, 12)


def grid_points(case, starts, lengths) -> tuple:
    """(points, dropped): the grid start x length snapped to the mesh, the pairs that fit on the beam."""
    s = sorted({_snap(case, v) for v in starts})
    ls = sorted({_snap(case, v) for v in lengths})
    return _points(case, [(a, b) for b in ls for a in s])


def list_points(case, path) -> tuple:
    """(points, dropped) of a CSV list (columns start_m, length_m)."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        pairs = [(_snap(case, float(r["start_m"])), _snap(case, float(r["length_m"]))) for r in rows]
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise OptionError("--points", str(path), f"must be a CSV file with columns start_m,length_m ({exc})") from None
    return _points(case, list(dict.fromkeys(pairs)))


def _points(case, pairs) -> tuple:
    ok = [(a, b) for a, b in pairs if a >= 0 and b > 0 and a + b <= case.length + 1e-12]
    dropped = [(a, b) for a, b in pairs if (a, b) not in ok]
    if not ok:
        raise OptionError("--start/--length", f"{len(pairs)} points", "no patch pair of the grid fits on the beam")
    if len(ok) > MAX_POINTS:
        raise OptionError("--start/--length", f"{len(ok)} points", f"more than {MAX_POINTS} design points")
    return [Point(i, a, b) for i, (a, b) in enumerate(ok)], dropped
