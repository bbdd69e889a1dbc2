"""Figures of merit: settling times, receptances (analytic and estimated from records), resonance reductions."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.signal as sig

from ..errors import InputError
from .closedloop import LinearLoop


def settling_time(t: np.ndarray, y: np.ndarray, fraction: float, reference: float | None = None) -> float:
    """The last time abs(y) exceeds a fraction of abs(reference).

    Parameters
    ----------
    t : numpy.ndarray
        Time [s].
    y : numpy.ndarray
        The signal.
    fraction : float
        The band, as a fraction of the reference (0.05 for 5 %).
    reference : float, optional
        Default y[0].

    Returns
    -------
    float
        The time [s]; 0 if it never exceeds it, inf when it still does in the last sample (the record is too
        short to tell).

    Raises
    ------
    InputError
        A zero reference.
    """
    ref = abs(y[0]) if reference is None else abs(reference)
    if not ref > 0:
        raise InputError("settling time needs a non-zero initial value")
    over = np.flatnonzero(np.abs(y) > fraction * ref)
    if over.size == 0:
        return 0.0
    if over[-1] == y.size - 1:
        return float("inf")
    return float(t[over[-1]])


def analytic_receptance(loop: LinearLoop, f_hz: np.ndarray) -> np.ndarray:
    """Tip displacement per tip force of a linear loop at some frequencies.

    Parameters
    ----------
    loop : LinearLoop
        The loop.
    f_hz : numpy.ndarray
        The frequencies [Hz].

    Returns
    -------
    numpy.ndarray
        The receptance [m/N], complex.
    """
    A, B, c = loop.A, loop.B_F[:, 0], loop.C_out[0]
    n = A.shape[0]
    # Diagonalise once: the loop matrices are small and non-defective (distinct poles), so the modal sum is
    # exact and 100x cheaper than one solve per frequency.
    lam, V = np.linalg.eig(A)
    b = np.linalg.solve(V, B)
    cv = c @ V
    s = 2j * np.pi * np.asarray(f_hz)[:, None]
    return ((cv * b)[None, :] / (s - lam[None, :])).sum(axis=1) if n else np.zeros(len(f_hz), complex)


def h1_estimate(force: np.ndarray, tip: np.ndarray, dt: float, nperseg: int, window: str = "hann",
                noverlap: int | None = None):
    """H1 = S_Fx / S_FF, cross and auto spectra averaged over the segments of every record (rows).

    Parameters
    ----------
    force : numpy.ndarray
        (S, n) or (n,) the tip force [N].
    tip : numpy.ndarray
        The tip displacement [m], the same shape.
    dt : float
        The step [s].
    nperseg : int
        The segment length (scipy.signal.csd).
    window : str, optional
        The window.
    noverlap : int, optional
        The overlap; default half a segment.

    Returns
    -------
    f : numpy.ndarray
        Frequencies [Hz].
    H1 : numpy.ndarray
        The estimate [m/N]; NaN where the held force has no power.
    coherence : numpy.ndarray
        The coherence.
    """
    fs = 1.0 / dt
    # sums of the records' spectra: 0.0, then arrays from the first record on
    Pxy: Any = 0.0
    Pxx: Any = 0.0
    Pyy: Any = 0.0
    for F, x in zip(np.atleast_2d(force), np.atleast_2d(tip)):
        f, pxy = sig.csd(F, x, fs=fs, window=window, nperseg=nperseg, noverlap=noverlap, detrend=False)
        _, pxx = sig.welch(F, fs=fs, window=window, nperseg=nperseg, noverlap=noverlap, detrend=False)
        _, pyy = sig.welch(x, fs=fs, window=window, nperseg=nperseg, noverlap=noverlap, detrend=False)
        Pxy, Pxx, Pyy = Pxy + pxy, Pxx + pxx, Pyy + pyy
    # A force held over dt_hold has no power at multiples of 1/dt_hold: H1 is undefined there (NaN).
    ok = Pxx > 0
    H = np.full(Pxy.shape, np.nan, dtype=complex)
    coh = np.full(Pxx.shape, np.nan)
    H[ok] = Pxy[ok] / Pxx[ok]
    good = ok & (Pyy > 0)
    coh[good] = np.abs(Pxy[good]) ** 2 / (Pxx[good] * Pyy[good])
    return f, H, coh


def peak_db(f: np.ndarray, H: np.ndarray, band) -> tuple[float, float]:
    """The largest abs(H) in dB re 1 m/N over a band, and where it lies.

    Parameters
    ----------
    f : numpy.ndarray
        Frequencies [Hz].
    H : numpy.ndarray
        A receptance [m/N].
    band : tuple of float
        (lo, hi) [Hz].

    Returns
    -------
    peak_db : float
        The peak [dB re 1 m/N].
    f_hz : float
        Its frequency [Hz].
    """
    sel = (f >= band[0]) & (f <= band[1])
    mag = 20.0 * np.log10(np.abs(H[sel]))
    i = int(np.argmax(mag))
    return float(mag[i]), float(f[sel][i])
