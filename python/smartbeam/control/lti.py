"""Small linear-time-invariant helpers shared by the simulation and the discretisation: exact zero-order hold,
and the stationary covariance of a discrete system driven by held white noise."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla


def zoh(A: np.ndarray, B: np.ndarray, dt: float):
    """Exact zero-order-hold discretisation (Phi, Gamma) of x' = A x + B u over dt: the matrix exponential of
    [[A, B], [0, 0]] dt (Van Loan).  Written out here rather than through python-control's ``sample_system``
    (which calls scipy.signal.cont2discrete, which does exactly this, bit for bit): the study and the
    discretisation then do not import python-control and scipy.signal, 1.2 s of every run's start."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = A.shape[0], B.shape[1]
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, m))
    em = np.vstack((np.hstack((A, B)), np.hstack((np.zeros((m, n)), np.zeros((m, m))))))
    ms = sla.expm(dt * em)[:n, :]
    return ms[:, :n].copy(), ms[:, n:].copy()


def held_noise_state_covariance(Phi: np.ndarray, Gam: np.ndarray, hold: int, W: np.ndarray):
    """Stationary state covariance of x[k+1] = Phi x[k] + Gam w, with w white, held over ``hold`` steps and of
    covariance W per held sample: the discrete Lyapunov equation X = Phi^m X Phi^m^T + Gamma_m W Gamma_m^T at the
    hold instants (m = hold).  Returns (X, subs) with subs[j] = (Phi^j, Gamma_j), the state after j sub-steps
    being Phi^j x + Gamma_j w, for j = 0 .. hold-1."""
    n = Phi.shape[0]
    subs = []
    P, G = np.eye(n), np.zeros_like(Gam)
    for _ in range(hold):
        subs.append((P, G))
        P, G = Phi @ P, Phi @ G + Gam
    X = sla.solve_discrete_lyapunov(P, G @ W @ G.T, method="bilinear")
    return X, subs


def held_noise_output_covariance(X: np.ndarray, subs, C: np.ndarray, D: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Covariance of y = C x + D w averaged over the sub-steps of a hold interval (X, subs from
    :func:`held_noise_state_covariance`): at sub-step j, y = C Phi^j x + (C Gamma_j + D) w."""
    Y = np.zeros((C.shape[0], C.shape[0]))
    for Pj, Gj in subs:
        CG = C @ Gj + D
        Y += C @ Pj @ X @ Pj.T @ C.T + CG @ W @ CG.T
    return Y / len(subs)
