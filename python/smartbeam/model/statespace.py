"""State-space form of the modal model (paper Eqs. 9-11).

State x = [eta_1..eta_r, eta_1'..eta_r'] (paper Eq. 9); inputs u = [phi_a (V), F (N, +z at the force node)];
outputs y = [phi_s (V), phi_s' (V/s)] (Eq. 11) and the tip displacement w_tip (m, +z)::

    A = [[0, I], [-Omega, -Lambda]]      Omega = diag(omega_i^2), Lambda = diag(2 zeta_i omega_i)
    B_phi = [0; -b]                      (b = Phi^T g_a: the actuator's force is -g_a phi_a)
    B_u   = [0; f]                       (f = Phi^T e_F)
    C     = [[c, 0], [0, c]]             (c = Phi^T c_s: open-circuit sensor voltage)
    C_tip = [t, 0]                       (t = Phi^T e_tip)

There is no feedthrough: the sensor sees the actuator through the structure only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .modal import ModalModel


@dataclass(frozen=True)
class StateSpace:
    """Plain arrays of the modal state space (the module docstring has the equations); r modes.

    Parameters
    ----------
    A : numpy.ndarray
        (2r, 2r) [[0, I], [-Omega, -Lambda]].
    B_phi : numpy.ndarray
        (2r, 1) the actuator voltage's input [0; -b] [1/(V s^2)].
    B_u : numpy.ndarray
        (2r, 1) the tip force's input [0; f] [1/(N s^2)].
    C : numpy.ndarray
        (2, 2r) rows phi_s [V] and phi_s' [V/s].
    C_tip : numpy.ndarray
        (1, 2r) the tip displacement [m].
    omega : numpy.ndarray
        (r,) natural frequencies [rad/s].
    zeta : numpy.ndarray
        (r,) damping ratios [-].
    """

    A: np.ndarray
    B_phi: np.ndarray
    B_u: np.ndarray
    C: np.ndarray
    C_tip: np.ndarray
    omega: np.ndarray
    zeta: np.ndarray

    @property
    def n_states(self) -> int:
        """The number of states, 2 r."""
        return self.A.shape[0]

    @property
    def B(self) -> np.ndarray:
        """[B_phi, B_u]: both inputs."""
        return np.hstack([self.B_phi, self.B_u])

    @property
    def C_all(self) -> np.ndarray:
        """[C; C_tip]: rows phi_s, phi_s', w_tip."""
        return np.vstack([self.C, self.C_tip])

    def to_control(self, full_state: bool = False):
        """This model as a ``control.StateSpace`` with named signals.

        Parameters
        ----------
        full_state : bool, optional
            Also output the state (see :func:`smartbeam.interop.statespace_to_control`).

        Returns
        -------
        control.StateSpace
            Inputs ``phi_a`` [V], ``F`` [N]; outputs ``phi_s`` [V], ``dphi_s`` [V/s], ``w_tip`` [m].
        """
        from ..interop import statespace_to_control

        return statespace_to_control(self, full_state=full_state)


def state_space(mm: ModalModel, force: np.ndarray | None = None) -> StateSpace:
    """The state space of a modal model (module docstring).

    Parameters
    ----------
    mm : ModalModel
        The modal model.
    force : numpy.ndarray, optional
        (r,) the modal participation Phi^T e_F of another force node; default the tip's, ``mm.f_tip``.

    Returns
    -------
    StateSpace
        The plain arrays.
    """
    r = mm.n_modes
    Z, I = np.zeros((r, r)), np.eye(r)
    A = np.block([[Z, I], [-np.diag(mm.omega ** 2), -np.diag(2.0 * mm.zeta * mm.omega)]])
    f = mm.f_tip if force is None else np.asarray(force, dtype=float)
    B_phi = np.concatenate([np.zeros(r), -mm.b_act])[:, None]
    B_u = np.concatenate([np.zeros(r), f])[:, None]
    zr = np.zeros(r)
    C = np.vstack([np.concatenate([mm.c_sens, zr]), np.concatenate([zr, mm.c_sens])])
    C_tip = np.concatenate([mm.t_tip, zr])[None, :]
    return StateSpace(A=A, B_phi=B_phi, B_u=B_u, C=C, C_tip=C_tip, omega=mm.omega.copy(), zeta=mm.zeta.copy())
