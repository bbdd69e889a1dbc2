"""Van Loan maps and the discrete Riccati equations (lqrd / kalmd), solved by structure-preserving doubling."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla


def _scaled(W):
    s = float(np.max(np.abs(W)))
    return (s if s > 0 else 1.0)



def map_cost(A, B, Q, R, ts, N=None):
    """Van Loan: the discrete weights of the continuous cost over one sample with u held.

    The cost is int x'Qx + 2x'Nu + u'Ru dt over one sample of x' = A x + B u.

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) the continuous state matrix.
    B : numpy.ndarray
        (n, m) the continuous input matrix.
    Q : numpy.ndarray
        (n, n) the state weight.
    R : numpy.ndarray
        (m, m) the input weight.
    ts : float
        The sample period [s].
    N : numpy.ndarray, optional
        (n, m) the cross weight; default zero.

    Returns
    -------
    Qd : numpy.ndarray
        (n, n) the discrete state weight.
    Rd : numpy.ndarray
        (m, m) the discrete input weight.
    Nd : numpy.ndarray
        (n, m) the discrete cross weight.
    """
    n, m = B.shape
    N = np.zeros((n, m)) if N is None else np.asarray(N, dtype=float)
    Fm = np.zeros((n + m, n + m))
    Fm[:n, :n] = A
    Fm[:n, n:] = B
    W = np.block([[Q, N], [N.T, R]])
    s = _scaled(W)     # the integral is linear in W: scale it to O(1) so expm's scaling-squaring is not driven by it
    k = n + m
    H = np.zeros((2 * k, 2 * k))
    H[:k, :k] = -Fm.T
    H[:k, k:] = W / s
    H[k:, k:] = Fm
    E = sla.expm(H * ts)
    Wd = E[k:, k:].T @ E[:k, k:] * s
    Wd = 0.5 * (Wd + Wd.T)
    return Wd[:n, :n], Wd[n:, n:], Wd[:n, n:]



def map_noise(A, W, ts):
    """Van Loan: Wd = int_0^T e^{As} W e^{A's} ds, the covariance of the sampled plant noise of intensity W.

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) the continuous state matrix.
    W : numpy.ndarray
        (n, n) the continuous noise intensity.
    ts : float
        The sample period T [s].

    Returns
    -------
    numpy.ndarray
        (n, n) Wd, symmetric.
    """
    n = A.shape[0]
    s = _scaled(W)
    H = np.zeros((2 * n, 2 * n))
    H[:n, :n] = -A
    H[:n, n:] = W / s
    H[n:, n:] = A.T
    E = sla.expm(H * ts)
    Wd = E[n:, n:].T @ E[:n, n:] * s
    return 0.5 * (Wd + Wd.T)



def _sda(A, G, H, tol=1e-15, maxit=100):
    """Structure-preserving doubling for X = A'XA - A'X G^{1/2}(I + ...)^-1 ... + H, i.e. the DARE with
    G = B R^-1 B', H = Q (no cross term): H_k -> X quadratically (A_k -> 0 at the rate of the closed loop's
    spectral radius squared at every step)."""
    n = A.shape[0]
    eye = np.eye(n)
    for _ in range(maxit):
        W = eye + G @ H
        WA = np.linalg.solve(W, A)
        WG = np.linalg.solve(W, G)
        H1 = H + A.T @ H @ WA
        G = G + A @ WG @ A.T
        A = A @ WA
        G = 0.5 * (G + G.T)
        H1 = 0.5 * (H1 + H1.T)
        done = np.linalg.norm(H1 - H) <= tol * np.linalg.norm(H1)
        H = H1
        if done:
            return H
    raise RuntimeError("the discrete Riccati equation did not converge (is the pair stabilisable and detectable?)")



def dare(A, B, Q, R, N=None, scale=None):
    """The stabilising solution X of X = A'XA - (A'XB + N)(R + B'XB)^-1(B'XA + N') + Q.

    Solved by the structure-preserving doubling algorithm (deterministic, robust for the lightly damped modes
    at high rates, where the QZ reordering of scipy's ``solve_discrete_are`` can fail), after removing the cross
    term (A - B R^-1 N', Q - N R^-1 N'), in the state coordinates x = diag(scale) x~ and with the cost
    normalised to O(1).

    Parameters
    ----------
    A : numpy.ndarray
        (n, n).
    B : numpy.ndarray
        (n, m).
    Q : numpy.ndarray
        (n, n) symmetric.
    R : numpy.ndarray
        (m, m) positive definite.
    N : numpy.ndarray, optional
        (n, m) the cross term; default none.
    scale : numpy.ndarray, optional
        (n,) the state scaling; default none.

    Returns
    -------
    numpy.ndarray
        (n, n) X, symmetric.

    Raises
    ------
    RuntimeError
        When the doubling does not converge (a pair that is not stabilisable and detectable).
    """
    n = A.shape[0]
    Ri = np.linalg.inv(R)
    if N is not None:
        A = A - B @ Ri @ N.T
        Q = Q - N @ Ri @ N.T
    d = np.ones(n) if scale is None else np.asarray(scale, dtype=float)
    At = A * d[None, :] / d[:, None]
    Bt = B / d[:, None]
    Qt = Q * d[:, None] * d[None, :]
    c = _scaled(Qt)
    Gt = Bt @ np.linalg.solve(R / c, Bt.T)
    Xt = _sda(At, 0.5 * (Gt + Gt.T), 0.5 * (Qt + Qt.T) / c)
    X = Xt * c / d[:, None] / d[None, :]
    return 0.5 * (X + X.T)



def _energy_scale(omega) -> np.ndarray | None:
    """x = diag(scale) x~ with x~ = [omega_i eta_i, eta_i'] in the stacked order: energy coordinates, in which
    the sampled modal dynamics are close to rotations (well-scaled Riccati equations)."""
    if omega is None:
        return None
    w = np.asarray(omega, dtype=float)
    return np.concatenate([1.0 / w, np.ones(w.size)])



def dlqr(Phi, Gam, Qd, Rd, Nd, omega=None):
    """Discrete LQR with cross term, u = -K x.

    Parameters
    ----------
    Phi : numpy.ndarray
        (n, n) the discrete state matrix.
    Gam : numpy.ndarray
        (n, m) the discrete input matrix.
    Qd : numpy.ndarray
        (n, n) the state weight.
    Rd : numpy.ndarray
        (m, m) the input weight.
    Nd : numpy.ndarray
        (n, m) the cross weight.
    omega : numpy.ndarray, optional
        The modes' natural frequencies [rad/s] of a stacked-order modal model: they scale the states to energy
        coordinates (well-scaled Riccati equations).

    Returns
    -------
    K : numpy.ndarray
        (m, n) the gain.
    X : numpy.ndarray
        (n, n) the Riccati solution.
    """
    X = dare(Phi, Gam, Qd, Rd, Nd, scale=_energy_scale(omega))
    K = np.linalg.solve(Rd + Gam.T @ X @ Gam, Gam.T @ X @ Phi + Nd.T)
    return K, X



def lqr_residual(Phi, Gam, Qd, Rd, Nd, X) -> float:
    """Relative residual of the control DARE (Frobenius norm over that of X).

    Parameters
    ----------
    Phi, Gam, Qd, Rd, Nd : numpy.ndarray
        The problem, as :func:`dlqr` takes it.
    X : numpy.ndarray
        The solution to check.

    Returns
    -------
    float
        ||residual||_F / ||X||_F.
    """
    T = Gam.T @ X @ Phi + Nd.T
    res = Phi.T @ X @ Phi - X - T.T @ np.linalg.solve(Rd + Gam.T @ X @ Gam, T) + Qd
    return float(np.linalg.norm(res) / np.linalg.norm(X))



def dkalman(Phi, Cm, Wd, Vd, omega=None):
    """Discrete Kalman filter from the dual DARE (in the dual problem the energy scaling is inverted).

    Parameters
    ----------
    Phi : numpy.ndarray
        (n, n) the discrete state matrix.
    Cm : numpy.ndarray
        (p, n) the measurement matrix.
    Wd : numpy.ndarray
        (n, n) the sampled plant-noise covariance.
    Vd : numpy.ndarray
        (p, p) the measurement-noise covariance.
    omega : numpy.ndarray, optional
        The modes' natural frequencies [rad/s], for the energy scaling (as :func:`dlqr`).

    Returns
    -------
    M : numpy.ndarray
        (n, p) the innovation gain.
    Lp : numpy.ndarray
        (n, p) the predictor gain Phi M.
    Pp : numpy.ndarray
        (n, n) the predictor covariance.
    """
    sc = _energy_scale(omega)
    Pp = dare(Phi.T, Cm.T, Wd, Vd, scale=None if sc is None else 1.0 / sc)
    M = Pp @ Cm.T @ np.linalg.inv(Cm @ Pp @ Cm.T + Vd)
    return M, Phi @ M, Pp



def kalman_residual(Phi, Cm, Wd, Vd, Pp) -> float:
    """Relative residual of the filter DARE (Frobenius norm over that of Pp).

    Parameters
    ----------
    Phi, Cm, Wd, Vd : numpy.ndarray
        The problem, as :func:`dkalman` takes it.
    Pp : numpy.ndarray
        The predictor covariance to check.

    Returns
    -------
    float
        ||residual||_F / ||Pp||_F.
    """
    S = Cm @ Pp @ Cm.T + Vd
    res = Phi @ Pp @ Phi.T - Pp - Phi @ Pp @ Cm.T @ np.linalg.solve(S, Cm @ Pp @ Phi.T) + Wd
    return float(np.linalg.norm(res) / np.linalg.norm(Pp))
