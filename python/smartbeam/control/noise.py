"""The white-noise generator shared by the Python study and the firmware (firmware/GENERATED_HEADERS.md).

Counter-based splitmix64, so that sample i of seed s is one pure function of (s, i) and a vectorised numpy
version draws exactly the numbers of the C++ loop; standard normals by Box-Muller's cosine branch from two
consecutive uniforms.  numpy's own generators are not used because the firmware could not reproduce them.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def _check_seed(seed) -> int:
    """``seed`` as an int, refused (InputError) outside [0, 2^64): the generator's one seed rule."""
    if not 0 <= int(seed) < 2 ** 64:
        raise InputError(f"seed {seed!r} must be an integer in [0, 2^64)")
    return int(seed)


def _check_hold(hold_steps) -> None:
    if hold_steps < 1:
        raise InputError("hold_steps must be >= 1")


def uniforms(seed: int, start: int, count: int) -> np.ndarray:
    """The uniforms u_i of ``seed`` for i in [start, start + count), each in (0, 1).

    Parameters
    ----------
    seed : int
        In [0, 2^64).
    start : int
        The first index.
    count : int
        How many.

    Returns
    -------
    numpy.ndarray
        (count,) float64.

    Raises
    ------
    InputError
        A seed out of range.
    """
    _check_seed(seed)
    i = np.arange(start, start + count, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = np.uint64(seed) + (i + np.uint64(1)) * _GOLDEN
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
        z = z ^ (z >> np.uint64(31))
    return ((z >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0 ** -53


def normals(seed: int, count: int) -> np.ndarray:
    """The standard normal samples g_0 .. g_{count-1} of ``seed``.

    log and cos are the C library's (Python's ``math``), as the firmware's: numpy's vectorised log differs from
    it by one ulp in a few draws in a thousand, and the two loops should draw the same bits.

    Parameters
    ----------
    seed : int
        In [0, 2^64).
    count : int
        How many.

    Returns
    -------
    numpy.ndarray
        (count,) g_i from the uniforms u_{2i}, u_{2i+1} (Box-Muller, cosine branch).
    """
    u = uniforms(seed, 0, 2 * count)
    log, cos, twopi = math.log, math.cos, 2.0 * math.pi
    a, b = u[0::2].tolist(), u[1::2].tolist()
    return np.array([math.sqrt(-2.0 * log(x)) * cos(twopi * y) for x, y in zip(a, b)])


def held_force(seed: int, n_steps: int, hold_steps: int, std: float) -> np.ndarray:
    """The held white-noise tip force at every step: std * g_{floor(k / hold_steps)} for k < n_steps.

    Parameters
    ----------
    seed : int
        The record's seed.
    n_steps : int
        The number of steps.
    hold_steps : int
        The steps each sample is held, >= 1.
    std : float
        The standard deviation [N].

    Returns
    -------
    numpy.ndarray
        (n_steps,) the force [N].
    """
    _check_hold(hold_steps)
    g = normals(seed, -(-n_steps // hold_steps))
    return std * np.repeat(g, hold_steps)[:n_steps]


def held_forces(seeds, n_steps: int, hold_steps: int, std: float) -> np.ndarray:
    """:func:`held_force` of every seed, stacked (one record per row): the study's records.

    Drawn by the compiled firmware's generator when it is built (the same bits, tests/test_firmware.py; the
    per-sample loop above, through the C library's log and cos one draw at a time, was a tenth of the study),
    else by :func:`held_force`.

    Parameters
    ----------
    seeds : iterable of int
        One seed per record, each in [0, 2^64).
    n_steps : int
        The number of steps of each record.
    hold_steps : int
        The steps each sample is held, >= 1.
    std : float
        The standard deviation [N].

    Returns
    -------
    numpy.ndarray
        (len(seeds), n_steps) the forces [N].
    """
    from ..compiled import firmware

    # held_force's checks, in its order, before the compiled generator sees the numbers (it would raise
    # ValueError or TypeError on what held_force refuses or accepts)
    _check_hold(hold_steps)
    if n_steps < 0:
        raise InputError(f"n_steps {n_steps!r} must be >= 0")
    n_steps, hold_steps = int(n_steps), int(hold_steps)
    seeds = [_check_seed(s) for s in seeds]
    fw = firmware()
    one = fw.held_force if fw is not None else held_force
    return np.stack([np.asarray(one(s, n_steps, hold_steps, std), dtype=float) for s in seeds])

