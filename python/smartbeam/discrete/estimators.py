"""Kalman estimators in the contract's form: the paper's (current or predictor) and the statically corrected one."""

from __future__ import annotations

import numpy as np

from ..control.studyconfig import StudyConfig
from .contract import DiscretePlant
from .plants import design_matrices
from .riccati import dkalman, kalman_residual, map_noise


def _estimator_form(Phi, Gam, Cm, M, Lp, H_row, predictor: bool):
    n = Phi.shape[0]
    if predictor:
        return dict(F=np.eye(n), G=np.zeros(n), H=H_row, J=np.zeros(1), P=Phi - Lp @ Cm, Q=Gam[:, 0],
                    S=Lp[:, 0])
    return dict(F=np.eye(n) - M @ Cm, G=M[:, 0], H=H_row, J=np.zeros(1), P=Phi.copy(), Q=Gam[:, 0],
                S=np.zeros(n))



def start_state(F, G, P, S) -> np.ndarray:
    """Z0 of a filter of the sensor (Q = 0): its rest state per volt of a constant input.

    At rest z = P (F z + G y) + S y, i.e. Z0 = (I - P F)^-1 (P G + S).  Started there from the first sample, a
    filter switched on under a static deflection outputs no derivative (the paper's beam is released from rest)
    instead of a step.  Estimators (Q != 0) start from x^(0) = 0 as in the paper's Eq. (25): Z0 = 0.

    Parameters
    ----------
    F : numpy.ndarray
        (nz, nz) the contract's correction matrix.
    G : numpy.ndarray
        (nz,) the correction's input.
    P : numpy.ndarray
        (nz, nz) the update matrix.
    S : numpy.ndarray
        (nz,) the update's input.

    Returns
    -------
    numpy.ndarray
        (nz,) Z0 [1/V].
    """
    n = F.shape[0]
    return np.linalg.solve(np.eye(n) - P @ F, P @ G + S)



def corrected_kalman(ss, plant: DiscretePlant, cfg: StudyConfig, detune: float = 1.0):
    """The discrete Kalman filter (kalmd) on the statically corrected design plant.

    The measurement is y_k = Cm x_k + du u_{k-1} + (the force's share, noise to the filter); the controller
    knows u_{k-1} (its own applied voltage), so the innovation is y_k - Cm x^ - du u_{k-1}.  The force's
    feedthrough D[0, 1] F_{k-1} correlates the measurement with the plant noise of the previous interval; the
    filter ignores that correlation (it is 1e-3 of the sensor's response to the force on the paper's beam), a
    small loss of optimality, not of robustness.

    Parameters
    ----------
    ss : StateSpace
        The continuous modal model (its B_u carries the plant noise).
    plant : DiscretePlant
        The design plant.
    cfg : StudyConfig
        The study: the Kalman design's ``plant_noise`` and ``sensor_noise``.
    detune : float, optional
        Multiplies the sensor-noise intensity (the robust tuning, :data:`smartbeam.discrete.robust.DETUNE_LADDER`).

    Returns
    -------
    Phi : numpy.ndarray
        The design plant's state matrix (stacked order).
    Gamma : numpy.ndarray
        Its input matrix.
    Cm : numpy.ndarray
        (1, 2r) the sensor's row.
    du : float
        The sensor's static correction D[0, 0] [V/V].
    M : numpy.ndarray
        The innovation gain.
    Lp : numpy.ndarray
        The predictor gain.
    info : dict
        Wd, Vd, Pp, M, Lp, the detune and the DARE's relative residual.
    """
    ts = plant.ts_s
    Phi, Gam, _, Cd = design_matrices(plant)
    Cm = Cd[0:1]
    W = cfg.plant_noise * (ss.B_u @ ss.B_u.T)
    Wd = map_noise(ss.A, W, ts)
    Vd = np.array([[detune * cfg.sensor_noise / ts]])
    M, Lp, Pp = dkalman(Phi, Cm, Wd, Vd, plant.omega)
    info = {"Wd": Wd, "Vd": Vd, "Pp": Pp, "M": M, "Lp": Lp, "detune": float(detune),
            "kalman_residual": kalman_residual(Phi, Cm, Wd, Vd, Pp)}
    return Phi, Gam, Cm, float(plant.D[0, 0]), M, Lp, info



def corrected_estimator_form(Phi, Gam, Cm, du: float, M, Lp, K_row, predictor: bool) -> dict:
    """The contract's arrays of u = K_row x^ with the estimator of :func:`corrected_kalman`.

    The state is z = [x^ (2r); u_{k-1}] (the last entry the applied voltage of the previous step, Q's last
    entry 1).  Current estimator: zc = [x^ + M (y - Cm x^ - du u_prev); u_prev], u = K_row x^c,
    z+ = [Phi x^c + Gamma u_sat; u_sat].  Predictor: u = K_row x^,
    z+ = [Phi x^ + Gamma u_sat + Lp (y - Cm x^ - du u_prev); u_sat].

    Parameters
    ----------
    Phi, Gam, Cm : numpy.ndarray
        The design plant's matrices, as :func:`corrected_kalman` returns them.
    du : float
        The sensor's static correction [V/V].
    M, Lp : numpy.ndarray
        The innovation and predictor gains.
    K_row : numpy.ndarray
        (2r,) the state-feedback row.
    predictor : bool
        The predictor form; else the current estimator.

    Returns
    -------
    dict
        F, G, H, J, P, Q, S of the contract (:class:`~smartbeam.discrete.contract.DiscreteController`).
    """
    n = Phi.shape[0]
    m = n + 1
    H = np.zeros(m)
    H[:n] = K_row
    P = np.zeros((m, m))
    Q = np.zeros(m)
    Q[:n], Q[n] = Gam[:, 0], 1.0
    S = np.zeros(m)
    F = np.eye(m)
    G = np.zeros(m)
    if predictor:
        P[:n, :n] = Phi - Lp @ Cm
        P[:n, n] = -Lp[:, 0] * du
        S[:n] = Lp[:, 0]
    else:
        F[:n, :n] = np.eye(n) - M @ Cm
        F[:n, n] = -M[:, 0] * du
        G[:n] = M[:, 0]
        P[:n, :n] = Phi
    return dict(F=F, G=G, H=H, J=np.zeros(1), P=P, Q=Q, S=S)
