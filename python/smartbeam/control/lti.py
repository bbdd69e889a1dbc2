"""Small linear-time-invariant helpers shared by the simulation and the discretisation: exact zero-order hold,
prewarped Tustin, and the stationary covariance of a discrete system driven by held white noise."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla


def zoh(A: np.ndarray, B: np.ndarray, dt: float):
    """Exact zero-order-hold discretisation of x' = A x + B u over dt: the matrix exponential of [[A, B], [0, 0]] dt.

    Van Loan's form, written out here rather than through python-control's ``sample_system`` (which calls
    scipy.signal.cont2discrete, which does exactly this, bit for bit): the study and the discretisation then do
    not import python-control and scipy.signal, 1.2 s of every run's start.

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) the continuous state matrix.
    B : numpy.ndarray
        (n, m) the continuous input matrix.
    dt : float
        The step [s].

    Returns
    -------
    Phi : numpy.ndarray
        (n, n) e^{A dt}.
    Gamma : numpy.ndarray
        (n, m) int_0^dt e^{A s} ds B.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = A.shape[0], B.shape[1]
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, m))
    em = np.vstack((np.hstack((A, B)), np.hstack((np.zeros((m, n)), np.zeros((m, m))))))
    ms = sla.expm(dt * em)[:n, :]
    return ms[:, :n].copy(), ms[:, n:].copy()


def tf_ss(num, den):
    """State space of a SISO transfer function in scipy.signal.tf2ss's controllable canonical form.

    The denominator made monic, the numerator padded to its length: the same numbers as ``tf2ss``, written out
    for the reason :func:`zoh` gives.

    Parameters
    ----------
    num : array_like
        The numerator's coefficients, highest power of s first.
    den : array_like
        The denominator's coefficients, highest power of s first.

    Returns
    -------
    A : numpy.ndarray
        (n, n), n the denominator's degree (a static gain: n = 1, A, B and C zero).
    B : numpy.ndarray
        (n, 1).
    C : numpy.ndarray
        (1, n).
    D : numpy.ndarray
        (1, 1).

    Raises
    ------
    ValueError
        An improper transfer function (the numerator of higher degree).
    """
    den = np.atleast_1d(np.asarray(den, dtype=float))
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.trim_zeros(den, "f")
    num = np.trim_zeros(num, "f") if np.any(num) else np.zeros(1)
    num, den = num / den[0], den / den[0]
    n = den.size - 1
    if num.size > den.size:
        raise ValueError("tf_ss: an improper transfer function (num longer than den)")
    num = np.concatenate((np.zeros(den.size - num.size), num))
    if n == 0:
        return np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), num.reshape(1, 1)
    A = np.r_[-np.array([den[1:]]), np.eye(n - 1, n)]
    B = np.eye(n, 1)
    C = num[None, 1:] - np.outer(num[:1], den[1:])
    return A, B, C, num[:1].reshape(1, 1)


def tustin(A, B, C, D, ts: float, prewarp_w: float):
    """Tustin's discretisation prewarped at ``prewarp_w``: the discrete response equals the continuous one there.

    The bilinear map with the period T' = 2 tan(w T / 2) / w: the formulas of scipy.signal.cont2discrete's gbt
    (alpha = 1/2) with python-control's prewarp, the same numbers (tests/test_resonant.py), written out for the
    reason :func:`zoh` gives.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        The continuous system.
    ts : float
        The sample period T [s].
    prewarp_w : float
        The frequency w where the map is exact [rad/s], > 0.

    Returns
    -------
    Ad : numpy.ndarray
        The discrete state matrix.
    Bd : numpy.ndarray
        The discrete input matrix.
    Cd : numpy.ndarray
        The discrete output matrix.
    Dd : numpy.ndarray
        The discrete feedthrough.
    """
    T = 2.0 * math.tan(prewarp_w * ts / 2.0) / prewarp_w
    eye = np.eye(A.shape[0])
    ima = eye - 0.5 * T * A
    Ad = sla.solve(ima, eye + 0.5 * T * A)
    Bd = sla.solve(ima, T * B)
    Cd = sla.solve(ima.T, C.T).T
    return Ad, Bd, Cd, D + 0.5 * C @ Bd


def held_noise_state_covariance(Phi: np.ndarray, Gam: np.ndarray, hold: int, W: np.ndarray):
    """Stationary state covariance of x[k+1] = Phi x[k] + Gam w, w white and held over ``hold`` steps.

    The discrete Lyapunov equation X = Phi^m X Phi^m^T + Gamma_m W Gamma_m^T at the hold instants (m = hold).

    Parameters
    ----------
    Phi : numpy.ndarray
        (n, n) the one-step state matrix.
    Gam : numpy.ndarray
        (n, q) the one-step noise input.
    hold : int
        The number of steps each noise sample is held.
    W : numpy.ndarray
        (q, q) the covariance per held sample.

    Returns
    -------
    X : numpy.ndarray
        (n, n) the covariance at the hold instants.
    subs : list of tuple
        subs[j] = (Phi^j, Gamma_j) for j = 0 .. hold-1: the state after j sub-steps is Phi^j x + Gamma_j w.
    """
    n = Phi.shape[0]
    subs = []
    P, G = np.eye(n), np.zeros_like(Gam)
    for _ in range(hold):
        subs.append((P, G))
        P, G = Phi @ P, Phi @ G + Gam
    Q = G @ W @ G.T
    # Smith's doubling, X = sum_k P^k Q P^k', the sum doubled at every step (X += P_k X P_k', P_k = P_k^2): it
    # converges for a stable hold map at a rate set by its spectral radius (a 0.997 map: 15 steps) and, unlike
    # scipy's bilinear solve, does not lose the small components of X when the state mixes scales: on the rig truth
    # (modal coordinates of 1e-6 beside the electronics' volts, 115 states) the bilinear solution put the tip std
    # 10 % off with a relative residual of 1e-6; this sum agrees with the 16-block compiled plant's to 1e-5.
    X, Pk = Q.copy(), P.copy()
    scale = max(float(np.max(np.abs(P))), 1.0)
    with np.errstate(over="ignore", invalid="ignore"):   # an unstable map overflows: the error below says so
        for _ in range(64):
            X = X + Pk @ X @ Pk.T
            Pk = Pk @ Pk
            m = float(np.max(np.abs(Pk)))
            if not np.isfinite(m):
                break
            if m <= 1e-17 * scale:
                return 0.5 * (X + X.T), subs
    raise FloatingPointError("held-noise covariance: the hold map is unstable or too close to |z| = 1 for the doubling "
                             "to converge in 64 steps")


def held_noise_output_covariance(X: np.ndarray, subs, C: np.ndarray, D: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Covariance of y = C x + D w averaged over the sub-steps of a hold interval.

    At sub-step j, y = C Phi^j x + (C Gamma_j + D) w.

    Parameters
    ----------
    X : numpy.ndarray
        The state covariance at the hold instants (:func:`held_noise_state_covariance`).
    subs : list of tuple
        Its (Phi^j, Gamma_j).
    C : numpy.ndarray
        (p, n) the output matrix.
    D : numpy.ndarray
        (p, q) the noise's direct term.
    W : numpy.ndarray
        (q, q) the covariance per held sample.

    Returns
    -------
    numpy.ndarray
        (p, p) the averaged output covariance.
    """
    Y = np.zeros((C.shape[0], C.shape[0]))
    for Pj, Gj in subs:
        CG = C @ Gj + D
        Y += C @ Pj @ X @ Pj.T @ C.T + CG @ W @ CG.T
    return Y / len(subs)
