"""Closed loops of the modal plant with the controllers of smartbeam.control.designs.

Linear loops (paper Eqs. 13, 22, 28) become one LTI system with state [x, x_c]::

    [x; x_c]' = A_cl [x; x_c] + B_F F + B_v v,    A_cl = [[A + B_phi D_c C_z, B_phi C_c], [B_c C_z, A_c]]

with F the disturbance force and v the sensor noise added to the measured phi_s (LQG only); outputs are the tip
displacement [m], the control voltage [V] and the sensor voltage [V] (rows of ``C_out``, ``D_v`` the voltage's
direct dependence on v).

Loops with a static nonlinearity (CAVF's sign law, or any loop with saturation) are written as an augmented
linear system driven by the sampled voltage u: the plant plus whatever the controller integrates (the band-pass
of CAVF, the estimator of LQG fed the *applied* voltage), and a law u_k = f(C_law x_k) evaluated once per step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model.statespace import StateSpace
from .designs import CAVFDesign, LinearController


@dataclass(frozen=True)
class LinearLoop:
    """A linear closed loop as one LTI system (module docstring).

    Parameters
    ----------
    name : str
        The controller's name (``"open"`` for the open loop).
    A : numpy.ndarray
        (n, n) A_cl, state [x, x_c].
    B_F : numpy.ndarray
        (n, 1) the disturbance force's input [per N].
    B_v : numpy.ndarray
        (n, 1) the sensor noise's input [per V].
    C_out : numpy.ndarray
        (3, n) rows tip [m], voltage [V], sensor [V].
    D_v : numpy.ndarray
        (3, 1) the outputs' direct dependence on v.
    n_plant : int
        The number of plant states (the first ones).
    """

    name: str
    A: np.ndarray
    B_F: np.ndarray
    B_v: np.ndarray
    C_out: np.ndarray   # rows: tip [m], voltage [V], sensor [V]
    D_v: np.ndarray     # (3, 1)
    n_plant: int

    def eigenvalues(self) -> np.ndarray:
        """The closed-loop poles [1/s].

        Returns
        -------
        numpy.ndarray
            The eigenvalues of A, complex.
        """
        return np.linalg.eigvals(self.A)


@dataclass(frozen=True)
class SwitchedLoop:
    """A loop with a static nonlinearity: x' = A x + B_u u + B_F F + B_v v, u_k = law(C_law x_k (+ D_lv v_k)).

    The law is evaluated once per step (module docstring).

    Parameters
    ----------
    name : str
        The controller's name.
    A : numpy.ndarray
        (n, n) the augmented state matrix.
    B_u : numpy.ndarray
        (n, 1) the sampled voltage's input [per V].
    B_F : numpy.ndarray
        (n, 1) the disturbance force's input [per N].
    B_v : numpy.ndarray
        (n, 1) the sensor noise's input [per V].
    C_law : numpy.ndarray
        (1, n) the law's input row.
    D_lv : float
        The law input's direct dependence on v.
    C_out : numpy.ndarray
        (2, n) rows tip [m], sensor [V] (the voltage is the law's output).
    law : str
        ``"linear"``: u = C_law x, clipped to +/-limit when ``limit`` is finite; ``"sign"``:
        u = amplitude * sign(C_law x) for t in [t_on, t_off), else 0.
    limit : float, optional
        The linear law's saturation [V]; inf: none.
    amplitude : float, optional
        The sign law's amplitude [V].
    t_on : float, optional
        The sign law's window start [s].
    t_off : float, optional
        Its end [s]; inf: never.
    n_plant : int, optional
        The number of plant states (the first ones).
    """

    name: str
    A: np.ndarray
    B_u: np.ndarray
    B_F: np.ndarray
    B_v: np.ndarray
    C_law: np.ndarray
    D_lv: float
    C_out: np.ndarray  # rows: tip, sensor (the voltage is the law's output)
    law: str
    limit: float = np.inf
    amplitude: float = 0.0
    t_on: float = 0.0
    t_off: float = np.inf
    n_plant: int = 0


def open_loop(ss: StateSpace) -> LinearLoop:
    """The open loop, as a LinearLoop (0 V, no controller states).

    Parameters
    ----------
    ss : StateSpace
        The plant.

    Returns
    -------
    LinearLoop
        Named ``"open"``.
    """
    n = ss.n_states
    C_out = np.vstack([ss.C_tip, np.zeros((1, n)), ss.C[0:1]])
    return LinearLoop("open", ss.A.copy(), ss.B_u.copy(), np.zeros((n, 1)), C_out, np.zeros((3, 1)), n)


def linear_loop(ss: StateSpace, ctrl: LinearController) -> LinearLoop:
    """A linear controller closed around the plant (module docstring); sensor noise only for a measured phi_s.

    Parameters
    ----------
    ss : StateSpace
        The plant.
    ctrl : LinearController
        The controller.

    Returns
    -------
    LinearLoop
        The loop, state [x, x_c].
    """
    n, nc = ss.n_states, ctrl.n_states
    A = np.block([[ss.A + ss.B_phi @ ctrl.D_c @ ctrl.C_z, ss.B_phi @ ctrl.C_c],
                  [ctrl.B_c @ ctrl.C_z, ctrl.A_c]]) if nc else ss.A + ss.B_phi @ ctrl.D_c @ ctrl.C_z
    B_F = np.vstack([ss.B_u, np.zeros((nc, 1))])
    # Sensor noise only corrupts a measured phi_s (the LQG's z = phi_s).
    measures_phi = ctrl.C_z.shape[0] == 1 and np.allclose(ctrl.C_z, ss.C[0:1])
    e = np.ones((1, 1)) if measures_phi else np.zeros((ctrl.C_z.shape[0], 1))
    B_v = np.vstack([ss.B_phi @ ctrl.D_c @ e, ctrl.B_c @ e]) if nc else ss.B_phi @ ctrl.D_c @ e
    zc = np.zeros((1, nc))
    C_out = np.vstack([np.hstack([ss.C_tip, zc]), np.hstack([ctrl.D_c @ ctrl.C_z, ctrl.C_c]),
                       np.hstack([ss.C[0:1], zc])])
    D_v = np.vstack([[0.0], ctrl.D_c @ e, [0.0]])
    return LinearLoop(ctrl.name, A, B_F, B_v, C_out, D_v, n)


def saturated_loop(ss: StateSpace, ctrl: LinearController, limit: float) -> SwitchedLoop:
    """A linear controller behind a saturation; an estimator integrates the applied voltage.

    Parameters
    ----------
    ss : StateSpace
        The plant.
    ctrl : LinearController
        A static controller or an LQG (with its estimator gain L).
    limit : float
        The saturation [V].

    Returns
    -------
    SwitchedLoop
        With the linear law.

    Raises
    ------
    InputError
        A dynamic controller without an estimator.
    """
    n, nc = ss.n_states, ctrl.n_states
    if nc and ctrl.L is not None:
        # LQG: x_c' = (A - L C_m) x_c + B_phi u_sat + L (phi_s + v),  u = -K x_c.
        Cm = ctrl.C_z
        Ae = ss.A - ctrl.L @ Cm
        A = np.block([[ss.A, np.zeros((n, nc))], [ctrl.L @ Cm, Ae]])
        B_u = np.vstack([ss.B_phi, ss.B_phi])
        B_v = np.vstack([np.zeros((n, 1)), ctrl.L])
        C_law = np.hstack([np.zeros((1, n)), ctrl.C_c])
    elif nc:
        raise InputError(f"{ctrl.name}: saturation of a dynamic controller without an estimator is not supported")
    else:
        A, B_u, B_v = ss.A.copy(), ss.B_phi.copy(), np.zeros((n, 1))
        C_law = ctrl.D_c @ ctrl.C_z
    B_F = np.vstack([ss.B_u, np.zeros((nc, 1))])
    zc = np.zeros((1, nc))
    C_out = np.vstack([np.hstack([ss.C_tip, zc]), np.hstack([ss.C[0:1], zc])])
    return SwitchedLoop(ctrl.name, A, B_u, B_F, B_v, C_law, 0.0, C_out, "linear", limit=float(limit), n_plant=n)


def cavf_loop(ss: StateSpace, d: CAVFDesign) -> SwitchedLoop:
    """CAVF's sign law around the plant, on the ideal first-mode velocity or its band-pass filter's output.

    Parameters
    ----------
    ss : StateSpace
        The plant.
    d : CAVFDesign
        The design.

    Returns
    -------
    SwitchedLoop
        With the sign law; the filter's states after the plant's.
    """
    n = ss.n_states
    if d.filter == "ideal":
        A, B_u, B_F = ss.A.copy(), ss.B_phi.copy(), ss.B_u.copy()
        C_law = -d.sign * d.C_v
        C_out = np.vstack([ss.C_tip, ss.C[0:1]])
    else:
        assert d.bandpass is not None, "designs.cavf sets the filter of a 'bandpass' design"
        Af, Bf, Cf = d.bandpass
        nf = Af.shape[0]
        A = np.block([[ss.A, np.zeros((n, nf))], [Bf @ ss.C[1:2], Af]])
        B_u = np.vstack([ss.B_phi, np.zeros((nf, 1))])
        B_F = np.vstack([ss.B_u, np.zeros((nf, 1))])
        C_law = -d.sign * np.hstack([np.zeros((1, n)), Cf])
        C_out = np.vstack([np.hstack([ss.C_tip, np.zeros((1, nf))]), np.hstack([ss.C[0:1], np.zeros((1, nf))])])
    return SwitchedLoop("CAVF", A, B_u, B_F, np.zeros((A.shape[0], 1)), C_law, 0.0, C_out, "sign",
                        amplitude=d.amplitude, t_on=d.t_on, t_off=d.t_off, n_plant=n)
