"""Figures of merit: settling times, receptances (analytic and estimated from records), resonance reductions."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .closedloop import LinearLoop


def slowest_period_s(omega_rad_s) -> float:
    """The period of the slowest mode: settling_time's quiet time.

    Parameters
    ----------
    omega_rad_s : array_like
        The natural frequencies [rad/s].

    Returns
    -------
    float
        2 pi / the lowest positive frequency [s].

    Raises
    ------
    InputError
        No mode with a positive natural frequency.
    """
    w = np.asarray(omega_rad_s, dtype=float).ravel()
    w = w[np.isfinite(w) & (w > 0)]
    if w.size == 0:
        raise InputError("settling time: the model has no mode with a positive natural frequency")
    return float(2.0 * np.pi / w.min())


def settling_time(t: np.ndarray, y: np.ndarray, fraction: float, reference: float | None = None, *,
                  quiet_s: float) -> float:
    """The last time abs(y) exceeds a fraction of abs(reference), once the response is shown to have settled.

    Settled only when abs(y) then stays inside the band for at least ``quiet_s`` up to the end of the record:
    the slowest mode's period (:func:`slowest_period_s`), so that the response's envelope, not a zero crossing
    of its oscillation near the record's end, is what is inside the band.  A record ending at a zero crossing
    of an undecayed oscillation used to give about its own length.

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
    quiet_s : float
        How long [s] the signal must stay inside the band before the record ends.

    Returns
    -------
    float
        The time [s]; 0 if it never exceeds the band; inf ("> record") when the record is too short to tell.

    Raises
    ------
    InputError
        A zero reference.
    """
    ref = abs(y[0]) if reference is None else abs(reference)
    if not ref > 0:
        raise InputError("settling time needs a non-zero initial value")
    if not (np.isfinite(quiet_s) and quiet_s >= 0):
        raise InputError(f"settling time: quiet_s = {quiet_s!r} must be a finite time >= 0 [s]")
    over = np.flatnonzero(np.abs(y) > fraction * ref)
    last = t[over[-1]] if over.size else t[0]
    if over.size and over[-1] == y.size - 1 or t[-1] - last < quiet_s:
        return float("inf")
    return float(last) if over.size else 0.0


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


def _window(name: str, n: int) -> np.ndarray:
    """The periodic (DFT-even) window of scipy.signal.get_window: numpy for the two the study uses, scipy
    (imported only then: it costs half a second) for any other."""
    if name == "boxcar":
        return np.ones(n)
    if name == "hann":
        return 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)
    import scipy.signal as sig

    return sig.get_window(name, n)


def h1_estimate(force: np.ndarray, tip: np.ndarray, dt: float, nperseg: int, window: str = "hann",
                noverlap: int | None = None):
    """H1 = S_Fx / S_FF: the cross and auto spectra summed over the segments of every record, then divided.

    The ratio of averaged spectra, not the average of per-record ratios (the records are the rows).

    Segments of ``nperseg`` samples overlapping by ``noverlap`` (default nperseg // 2), each multiplied by the
    periodic ``window``, no detrending: the segmentation of scipy.signal.csd / welch, whose density scaling
    cancels in both ratios.  Computed with one real FFT of every segment of every record at once.

    Parameters
    ----------
    force : numpy.ndarray
        (S, n) or (n,) the tip force [N].
    tip : numpy.ndarray
        The tip displacement [m], the same shape.
    dt : float
        The step [s].
    nperseg : int
        The segment length, at most the record's.
    window : str, optional
        The periodic window's name (``"hann"``, ``"boxcar"``, or any of scipy.signal.get_window).
    noverlap : int, optional
        The overlap; default nperseg // 2.

    Returns
    -------
    f : numpy.ndarray
        Frequencies [Hz].
    H1 : numpy.ndarray
        The estimate [m/N]; NaN where the held force has no power.
    coherence : numpy.ndarray
        The coherence.
    """
    F2, X2 = np.atleast_2d(np.asarray(force, dtype=float)), np.atleast_2d(np.asarray(tip, dtype=float))
    n = F2.shape[1]
    if not 0 < nperseg <= n:
        raise InputError(f"nperseg = {nperseg} must be in [1, {n}] (the record length)")
    noverlap = nperseg // 2 if noverlap is None else noverlap
    step = nperseg - noverlap
    if step < 1:
        raise InputError(f"noverlap = {noverlap} must be smaller than nperseg = {nperseg}")
    starts = np.arange(0, n - nperseg + 1, step)
    idx = starts[:, None] + np.arange(nperseg)[None, :]
    w = _window(window, nperseg)
    Fk = np.fft.rfft(F2[:, idx] * w, axis=-1)     # (records, segments, bins)
    Xk = np.fft.rfft(X2[:, idx] * w, axis=-1)
    Pxy = (np.conj(Fk) * Xk).sum(axis=(0, 1))
    Pxx = (np.abs(Fk) ** 2).sum(axis=(0, 1))
    Pyy = (np.abs(Xk) ** 2).sum(axis=(0, 1))
    f = np.fft.rfftfreq(nperseg, dt)
    # A force held over dt_hold has no power at multiples of 1/dt_hold: H1 is undefined there (NaN).  The
    # threshold stands for scipy's exact zeros: a held force's FFT there is a sum that cancels to rounding.
    ok = Pxx > 1e-20 * Pxx.max()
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
