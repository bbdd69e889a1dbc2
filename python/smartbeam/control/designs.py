"""Controller designs of the paper's Section 3, on the modal state space (smartbeam.model.statespace).

Every linear controller is one continuous LTI block from a measurement z = C_z x to the actuator voltage::

    x_c' = A_c x_c + B_c z,      u = C_c x_c + D_c z

* CGVF (Eq. 15):  z = [phi_s, phi_s'] = C x,  u = -s G phi_s'  (no controller state).
* LQR (Eqs. 16-21): z = x (full state),  u = -K x,  K = R^-1 B_phi^T P,  with Q = C^T Q_y C (output weighting,
  Eq. 16) or Q = Q_x (state weighting, Eq. 17); P from the algebraic Riccati equation (python-control ``lqr``).
* Kalman-Bucy (Eqs. 23-27): measurement phi_s only (C_m = first row of C), plant noise through B_w = B_u with
  intensity q [N^2], sensor noise intensity V [V^2]; L = M C_m^T V^-1 (python-control ``lqe``).
* LQG (Eq. 28): z = phi_s,  x_c' = (A - B_phi K - L C_m) x_c + L phi_s,  u = -K x_c.

CAVF (Eq. 14) is not linear: u = -s A sign(v) while the window is on, with v the first-mode part of phi_s'
(ideal modal filter v = c_1 eta_1', or a realisable second-order band-pass on phi_s' centred on mode 1).

Sign convention: s = sign(c_1 * (-b_1)), the sign of the first mode's actuator-to-sensor gain (positive for the
paper's collocated pair with both patches poled alike), so that u = -s G phi_s' removes energy from mode 1 and,
with a collocated pair, from every mode.  The paper writes u = -G y with its own, unstated, sign convention.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..errors import InputError
from ..model.statespace import StateSpace


@dataclass(frozen=True)
class LinearController:
    """A linear controller: u = C_c x_c + D_c z, x_c' = A_c x_c + B_c z, z = C_z x (module docstring).

    Parameters
    ----------
    name : str
        The paper's name (``"LQG-x"``).
    A_c : numpy.ndarray
        (nc, nc) the controller's state matrix.
    B_c : numpy.ndarray
        (nc, nz) its measurement input.
    C_c : numpy.ndarray
        (1, nc) its output row [V].
    D_c : numpy.ndarray
        (1, nz) the measurement's direct term [V].
    C_z : numpy.ndarray
        (nz, 2r) the measurement z = C_z x.
    K : numpy.ndarray, optional
        (1, 2r) the regulator gain, where the design has one (for reports and discretisation).
    L : numpy.ndarray, optional
        (2r, 1) the estimator gain, where the design has one.
    weights : dict, optional
        The design's Q, R (and W, V, M for an estimator).
    """

    name: str
    A_c: np.ndarray
    B_c: np.ndarray
    C_c: np.ndarray
    D_c: np.ndarray
    C_z: np.ndarray
    K: np.ndarray | None = None
    L: np.ndarray | None = None
    weights: dict = field(default_factory=dict)

    @property
    def n_states(self) -> int:
        """The number of controller states, nc."""
        return self.A_c.shape[0]

    def to_control(self):
        """This design as a continuous ``control.StateSpace`` to ``phi_a`` [V] from its named measurement.

        Returns
        -------
        control.StateSpace
            See :func:`smartbeam.interop.linear_controller_to_control`.
        """
        from ..interop import linear_controller_to_control

        return linear_controller_to_control(self)


@dataclass(frozen=True)
class CAVFDesign:
    """Constant-amplitude velocity feedback: u = -sign * amplitude * sign(v) for t in [t_on, t_off).

    Parameters
    ----------
    name : str
        ``"CAVF"``.
    amplitude : float
        The voltage amplitude A [V].
    t_on : float
        The window's start [s].
    t_off : float
        Its end [s]; inf: never.
    sign : float
        s of the module docstring.
    filter : str
        ``"ideal"`` (v = C_v x) or ``"bandpass"``.
    C_v : numpy.ndarray
        (1, 2r) the ideal filter: v = C_v x.
    bandpass : tuple, optional
        (A_f, B_f, C_f): the realisable filter on phi_s', v = C_f x_f; None for the ideal one.
    """

    name: str
    amplitude: float
    t_on: float
    t_off: float
    sign: float
    filter: str
    C_v: np.ndarray              # ideal filter: v = C_v x
    bandpass: tuple | None = None  # (A_f, B_f, C_f): realisable filter on phi_s', v = C_f x_f

    def to_control(self):
        """This design as a continuous python-control ``NonlinearIOSystem`` to ``phi_a`` [V].

        Returns
        -------
        control.NonlinearIOSystem
            See :func:`smartbeam.interop.cavf_to_control`.
        """
        from ..interop import cavf_to_control

        return cavf_to_control(self)


def actuation_sign(ss: StateSpace) -> float:
    """The sign s of the module docstring: that of the first mode's actuator-to-sensor gain.

    Parameters
    ----------
    ss : StateSpace
        The modal model.

    Returns
    -------
    float
        +1.0 or -1.0.

    Raises
    ------
    InputError
        The first mode is neither controllable nor observable from the patch pair.
    """
    r = ss.omega.size
    g = ss.C[0, 0] * ss.B_phi[r, 0]
    if g == 0.0:
        raise InputError("the first mode is neither controllable nor observable from the patch pair")
    return float(np.sign(g))


def cgvf(ss: StateSpace, gain: float) -> LinearController:
    """Constant-gain velocity feedback, paper Eq. (15): u = -s G phi_s'.

    Parameters
    ----------
    ss : StateSpace
        The modal model.
    gain : float
        G > 0 [s] (phi_s' is in V/s).

    Returns
    -------
    LinearController
        No controller state; z = [phi_s, phi_s'].
    """
    if not gain > 0:
        raise InputError(f"CGVF gain must be > 0, got {gain!r}")
    s = actuation_sign(ss)
    return LinearController("CGVF", A_c=np.zeros((0, 0)), B_c=np.zeros((0, 2)), C_c=np.zeros((1, 0)),
                            D_c=np.array([[0.0, -s * gain]]), C_z=ss.C.copy(), weights={"G": gain})


def lqr(ss: StateSpace, Q: np.ndarray, R: float, name: str) -> LinearController:
    """Steady-state LQR, paper Eq. (21): P from the continuous ARE A'P + PA - PBR^-1B'P + Q = 0, K = R^-1 B'P.

    scipy's ``solve_continuous_are``, called as python-control's ``lqr(..., method="scipy")`` calls it (the same
    arrays, the same bits): python-control's import (1.2 s, matplotlib and scipy.signal with it) is then not on
    the study's path, and the result does not depend on whether slycot is installed (its SB02MD gives other
    last digits, and raised SlycotArithmeticError on LQR-y).

    Parameters
    ----------
    ss : StateSpace
        The modal model.
    Q : numpy.ndarray
        (2r, 2r) the state weight (:func:`output_weighting` or :func:`state_weighting`).
    R : float
        The voltage weight, > 0.
    name : str
        The design's name (``"LQR-y"``).

    Returns
    -------
    LinearController
        Full state z = x, u = -K x.
    """
    if not R > 0:
        raise InputError(f"{name}: R must be > 0, got {R!r}")
    A = np.array(ss.A, ndmin=2, dtype=float)
    B = np.array(ss.B_phi, ndmin=2, dtype=float)
    Rm = np.array([[R]], dtype=float)
    P = sla.solve_continuous_are(A, B, np.array(Q, ndmin=2, dtype=float), Rm)
    K = np.linalg.solve(Rm, B.T @ P)
    n = ss.n_states
    return LinearController(name, A_c=np.zeros((0, 0)), B_c=np.zeros((0, n)), C_c=np.zeros((1, 0)), D_c=-K,
                            C_z=np.eye(n), K=K, weights={"Q": np.asarray(Q), "R": float(R), "P": np.asarray(P)})


def output_weighting(ss: StateSpace, qy) -> np.ndarray:
    """Q = C^T Q_y C of the cost on y = [phi_s, phi_s'] (paper Eq. 16).

    Parameters
    ----------
    ss : StateSpace
        The modal model.
    qy : sequence of float
        The diagonal of Q_y: the weights of phi_s and phi_s'.

    Returns
    -------
    numpy.ndarray
        (2r, 2r) Q.
    """
    return ss.C.T @ np.diag(np.asarray(qy, dtype=float)) @ ss.C


def state_weighting(ss: StateSpace, scale: float, modes) -> np.ndarray:
    """Q_x = scale * diag(omega_i^2 for i in ``modes``, 0 elsewhere), paper Section 4 (after Eq. 18).

    Parameters
    ----------
    ss : StateSpace
        The modal model.
    scale : float
        The weight's scale.
    modes : iterable of int
        The weighted modes, 1-based.

    Returns
    -------
    numpy.ndarray
        (2r, 2r) Q_x.

    Raises
    ------
    InputError
        A mode outside 1..r.
    """
    r = ss.omega.size
    d = np.zeros(2 * r)
    for i in modes:
        if not 1 <= i <= r:
            raise InputError(f"weighted mode {i} is not among the model's modes 1..{r}")
        d[i - 1] = scale * ss.omega[i - 1] ** 2
    return np.diag(d)


def kalman(ss: StateSpace, plant_noise: float, sensor_noise: float):
    """Steady-state Kalman-Bucy gain measuring phi_s only (Eqs. 23-27).

    The plant noise enters through B_w = B_u, E[w w^T] = plant_noise [N^2]; E[v v^T] = sensor_noise [V^2].

    Parameters
    ----------
    ss : StateSpace
        The modal model.
    plant_noise : float
        q > 0 [N^2].
    sensor_noise : float
        V > 0 [V^2].

    Returns
    -------
    L : numpy.ndarray
        (2r, 1) the estimator gain.
    M : numpy.ndarray
        (2r, 2r) the error covariance.
    """
    if not plant_noise > 0 or not sensor_noise > 0:
        raise InputError("noise intensities must be > 0")
    Cm = ss.C[0:1]
    # Pass W = B_w q B_w^T itself (G = I): python-control forms G QN G^T, whose rounding is not exactly
    # symmetric for large q, and then refuses it.
    W = plant_noise * (ss.B_u @ ss.B_u.T)
    W = 0.5 * (W + W.T)
    # python-control's lqe(A, I, C, W, V, method="scipy") written out as it computes it (see lqr above):
    # M from the filter's ARE, L = M C' V^-1.
    A = np.array(ss.A, ndmin=2, dtype=float)
    Bt = np.array(np.array(Cm, ndmin=2, dtype=float).T, ndmin=2, dtype=float)
    V = np.array([[sensor_noise]], dtype=float)
    M = sla.solve_continuous_are(A.T, Bt, W, V)
    L = np.linalg.solve(V, Bt.T @ M).T
    return np.asarray(L), np.asarray(M)


def lqg(ss: StateSpace, reg: LinearController, plant_noise: float, sensor_noise: float, name: str) -> LinearController:
    """LQG, paper Eq. (28): a regulator's gain with the Kalman-Bucy estimator of phi_s.

    Parameters
    ----------
    ss : StateSpace
        The modal model.
    reg : LinearController
        The LQR design whose gain K is used.
    plant_noise : float
        q [N^2] (:func:`kalman`).
    sensor_noise : float
        V [V^2].
    name : str
        The design's name (``"LQG-y"``).

    Returns
    -------
    LinearController
        z = phi_s, x_c' = (A - B_phi K - L C_m) x_c + L phi_s, u = -K x_c.
    """
    L, Mcov = kalman(ss, plant_noise, sensor_noise)
    K = reg.K
    assert K is not None, "an LQR design (lqr_y, lqr_x) holds its gain"
    Cm = ss.C[0:1]
    Ac = ss.A - ss.B_phi @ K - L @ Cm
    w = dict(reg.weights)
    w.update({"W": plant_noise * (ss.B_u @ ss.B_u.T), "q": plant_noise, "V": sensor_noise, "M": Mcov})
    return LinearController(name, A_c=Ac, B_c=L, C_c=-K, D_c=np.zeros((1, 1)), C_z=Cm, K=K, L=L, weights=w)


def cavf(ss: StateSpace, amplitude: float, t_on: float, t_off: float, filter: str = "ideal",
         bandpass_damping: float = 0.2) -> CAVFDesign:
    """Constant-amplitude velocity feedback, paper Eq. (14), on the first mode's part of phi_s'.

    ``filter="ideal"`` is the paper's perfect band-pass (v = c_1 eta_1'); ``"bandpass"`` a realisable
    second-order band-pass on phi_s', H(s) = 2 z w1 s / (s^2 + 2 z w1 s + w1^2) with z = ``bandpass_damping``:
    unit gain and zero phase at w1, so v equals the ideal signal for a pure first-mode motion.

    Parameters
    ----------
    ss : StateSpace
        The modal model.
    amplitude : float
        A > 0 [V].
    t_on : float
        The window's start [s].
    t_off : float
        Its end [s], > t_on; inf: never.
    filter : {"ideal", "bandpass"}, optional
        The velocity filter.
    bandpass_damping : float, optional
        z of the band-pass.

    Returns
    -------
    CAVFDesign
        The design.
    """
    if not amplitude > 0:
        raise InputError(f"CAVF amplitude must be > 0, got {amplitude!r}")
    if not t_off > t_on:
        raise InputError(f"CAVF window must have t_off > t_on, got [{t_on}, {t_off}]")
    r = ss.omega.size
    s = actuation_sign(ss)
    C_v = np.zeros((1, 2 * r))
    C_v[0, r] = ss.C[1, r]
    bp = None
    if filter == "bandpass":
        w1, z = ss.omega[0], bandpass_damping
        bp = (np.array([[0.0, 1.0], [-w1 ** 2, -2 * z * w1]]), np.array([[0.0], [1.0]]), np.array([[0.0, 2 * z * w1]]))
    elif filter != "ideal":
        raise InputError(f"CAVF filter {filter!r}: allowed 'ideal', 'bandpass'")
    return CAVFDesign("CAVF", amplitude=float(amplitude), t_on=float(t_on), t_off=float(t_off), sign=s,
                      filter=filter, C_v=C_v, bandpass=bp)


def design_scenario(ss: StateSpace, params: dict, cfg) -> dict:
    """The six controllers of one scenario, by name, from its parameters.

    Parameters
    ----------
    ss : StateSpace
        The modal model.
    params : dict
        The scenario's design parameters, ``StudyConfig.designs[scenario]``.
    cfg : StudyConfig
        Gives the Kalman design's noise intensities (``plant_noise``, ``sensor_noise``).

    Returns
    -------
    dict
        ``"CGVF"``, ``"CAVF"``, ``"LQR-y"``, ``"LQG-y"``, ``"LQR-x"``, ``"LQG-x"`` -> design.
    """
    p = params
    lqr_y = lqr(ss, output_weighting(ss, p["LQR-y"]["qy"]), p["LQR-y"]["R"], "LQR-y")
    lqr_x = lqr(ss, state_weighting(ss, p["LQR-x"]["scale"], p["LQR-x"]["modes"]), p["LQR-x"]["R"], "LQR-x")
    c = p["CAVF"]
    return {
        "CGVF": cgvf(ss, p["CGVF"]["gain"]),
        "CAVF": cavf(ss, c["amplitude"], c["on"], c["off"], c["filter"], c["bandpass_damping"]),
        "LQR-y": lqr_y,
        "LQG-y": lqg(ss, lqr_y, cfg.plant_noise, cfg.sensor_noise, "LQG-y"),
        "LQR-x": lqr_x,
        "LQG-x": lqg(ss, lqr_x, cfg.plant_noise, cfg.sensor_noise, "LQG-x"),
    }
