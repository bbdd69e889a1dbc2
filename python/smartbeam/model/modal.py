"""Modal reduction of the FE model (paper Eqs. 6-8): mass-normalised modes, flexural ones recognised.

The undamped problem K phi = omega^2 M phi (K with the sensors open-circuit, actuators voltage-driven) is solved
with scipy's sparse shift-invert Lanczos (``eigsh`` with sigma = 0; K is positive definite once clamped).  A mode
is *flexural* when more than half of its kinetic energy is transverse (phi_w^T M_ww phi_w > 1/2 with phi^T M
phi = 1); the others are extensional or face-shear modes, which the asymmetric patch pair couples in.

Each mode is scaled to unit modal mass and signed so that its tip displacement is positive (a mode with a node at
the tip is signed by its largest transverse component); the sign is a convention, the products below are not.

Modal quantities kept for the state space (conventions of :mod:`smartbeam.model.assembly`)::

    eta_i'' + 2 zeta_i omega_i eta_i' + omega_i^2 eta_i = -b_i phi_a + f_i F_tip,
    phi_s = sum_i c_i eta_i,    w_tip = sum_i t_i eta_i

with b = Phi^T g_a, f = t = Phi^T e_tip, c = Phi^T c_s (paper Eq. 8).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from ..errors import CaseError, InputError
from .assembly import FEModel
from .case import Case

FLEXURAL_FRACTION = 0.5


@dataclass(frozen=True)
class Modes:
    """Eigenpairs of the FE model, ascending.

    Parameters
    ----------
    omega : numpy.ndarray
        (n,) natural frequencies [rad/s].
    shapes : numpy.ndarray
        (n_dof, n) mode shapes, unit modal mass, signed by the module docstring's convention.
    flexural : numpy.ndarray
        (n,) bool: whether mode i is flexural (its transverse kinetic energy fraction > FLEXURAL_FRACTION).
    transverse_fraction : numpy.ndarray
        (n,) that fraction [-].
    """

    omega: np.ndarray
    shapes: np.ndarray
    flexural: np.ndarray
    transverse_fraction: np.ndarray

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Natural frequencies [Hz]."""
        return self.omega / (2.0 * np.pi)


@dataclass(frozen=True)
class ModalModel:
    """A reduced modal model: r modes with their damping and input/output participation (module docstring).

    Parameters
    ----------
    omega : numpy.ndarray
        (r,) natural frequencies [rad/s].
    zeta : numpy.ndarray
        (r,) damping ratios [-].
    kinds : tuple of str
        Each mode's kind, ``"flexural"`` or ``"other"``.
    b_act : numpy.ndarray
        (r,) b = Phi^T g_a, the actuator's participation: the modal force is -b phi_a.
    f_tip : numpy.ndarray
        (r,) f = Phi^T e_tip, the tip force's participation.
    c_sens : numpy.ndarray
        (r,) c = Phi^T c_s, the sensor's: phi_s = c eta.
    t_tip : numpy.ndarray
        (r,) t = Phi^T e_tip, the tip displacement's: w_tip = t eta.
    shapes : numpy.ndarray
        (n_dof, r) the mode shapes.
    """

    omega: np.ndarray
    zeta: np.ndarray
    kinds: tuple
    b_act: np.ndarray
    f_tip: np.ndarray
    c_sens: np.ndarray
    t_tip: np.ndarray
    shapes: np.ndarray

    @property
    def n_modes(self) -> int:
        """The number of modes, r."""
        return self.omega.size

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Natural frequencies [Hz]."""
        return self.omega / (2.0 * np.pi)


def solve_modes(fe: FEModel, count: int | None = None, f_max: float | None = None) -> Modes:
    """The lowest modes of the FE model, by count or below a frequency.

    Parameters
    ----------
    fe : FEModel
        The FE model.
    count : int, optional
        The number of modes; with ``f_max``, at least this many.
    f_max : float, optional
        Every mode below this frequency [Hz].

    Returns
    -------
    Modes
        Ascending, normalised and signed (module docstring).

    Raises
    ------
    InputError
        Neither ``count`` nor ``f_max`` given.
    """
    if count is None and f_max is None:
        raise InputError("give count or f_max")
    n = fe.n_dof
    lu = spla.splu(fe.K.tocsc())
    # Shift-invert about sigma = 0 with our own SuperLU factor of K, handed to eigsh as OPinv.
    opinv = spla.LinearOperator((n, n), matvec=lu.solve, dtype=float)
    k = min(max(count or 0, 8), n - 2) if n > 10 else None
    while True:
        if k is None:  # tiny models: dense is exact and cheap
            import scipy.linalg as sla
            lam, vec = sla.eigh(fe.K.toarray(), fe.M.toarray())
        else:
            # A fixed Lanczos start: eigsh's default random v0 changes the eigenvectors in the last bits from
            # run to run, and with them every generated header.
            v0 = np.random.default_rng(20060501).standard_normal(n)
            lam, vec = spla.eigsh(fe.K, k=k, M=fe.M, sigma=0.0, OPinv=opinv, which="LM", v0=v0)
        order = np.argsort(lam)
        lam, vec = lam[order], vec[:, order]
        enough_count = count is None or lam.size >= count
        enough_f = f_max is None or np.sqrt(max(lam[-1], 0.0)) / (2 * np.pi) > f_max or k is None or k >= n - 2
        if (enough_count and enough_f) or k is None or k >= n - 2:
            break
        k = min(2 * k, n - 2)
    _check_physical(lam)
    omega = np.sqrt(np.maximum(lam, 0.0))
    if f_max is not None:
        keep = omega / (2 * np.pi) <= f_max
        if count is not None:
            keep[:count] = True
        omega, vec = omega[keep], vec[:, keep]
    elif count is not None:
        omega, vec = omega[:count], vec[:, :count]
    return _normalise(fe, omega, vec)


def _check_physical(lam) -> None:
    """K and M are positive definite for a physical beam, so every eigenvalue is > 0.  A zero, negative or
    non-finite one is rounding in matrices that span more decades than double precision resolves (an extreme
    modulus or thickness): an error, not a mode at 0 Hz."""
    from ..errors import CaseError

    lam = np.asarray(lam)
    if not np.all(np.isfinite(lam)) or not np.all(lam > 0):
        bad = lam[~(np.isfinite(lam) & (lam > 0))]
        raise CaseError("<case>", "the model", f"is not physical: its stiffness has {bad.size} eigenvalue(s) <= 0 or "
                        f"not finite (smallest {float(np.min(lam)):.3g}), from constants or dimensions too extreme "
                        "for double precision; check the materials and the thicknesses")


def _normalise(fe: FEModel, omega, vec) -> Modes:
    mm = np.einsum("ij,ij->j", vec, fe.M @ vec)
    vec = vec / np.sqrt(mm)
    w = fe.transverse_dofs()
    Mw = fe.M[w][:, w]
    frac = np.einsum("ij,ij->j", vec[w], Mw @ vec[w])
    tip = fe.force_vector() @ vec
    big = vec[w][np.argmax(np.abs(vec[w]), axis=0), np.arange(vec.shape[1])]
    ref = np.where(np.abs(tip) > 1e-9 * np.abs(big), tip, big)
    vec = vec * np.sign(ref)
    return Modes(omega=omega, shapes=vec, flexural=frac > FLEXURAL_FRACTION, transverse_fraction=frac)


def flexural_modes(fe: FEModel, r: int) -> Modes:
    """The first flexural modes, skipping extensional and face modes among the lowest ones.

    Parameters
    ----------
    fe : FEModel
        The FE model.
    r : int
        The number of flexural modes.

    Returns
    -------
    Modes
        The first ``r`` flexural modes.

    Raises
    ------
    CaseError
        When the model has fewer than ``r`` flexural modes (``modal.modes``).
    """
    count = r
    while True:
        modes = solve_modes(fe, count=count + 4)
        idx = np.flatnonzero(modes.flexural)
        if idx.size >= r:
            idx = idx[:r]
            return Modes(omega=modes.omega[idx], shapes=modes.shapes[:, idx], flexural=modes.flexural[idx],
                         transverse_fraction=modes.transverse_fraction[idx])
        if count + 4 >= fe.n_dof - 2:
            raise CaseError("modal.modes", r, f"the {fe.n_dof}-DoF model has only {idx.size} flexural modes: "
                            "ask for fewer modes or refine mesh.elements")
        count *= 2


def modal_model(case: Case, fe: FEModel, modes: Modes | None = None, damping=None) -> ModalModel:
    """The case's reduced modal model.

    Parameters
    ----------
    case : Case
        The case: its ``modes``, ``damping`` and ``residual_damping``.
    fe : FEModel
        Its FE model.
    modes : Modes, optional
        The modes to keep; default the first ``case.modes`` flexural modes.
    damping : sequence of float, optional
        Damping ratio per mode; default ``case.damping``, and ``case.residual_damping`` for modes beyond it.

    Returns
    -------
    ModalModel
        The modal model (module docstring).
    """
    if modes is None:
        modes = flexural_modes(fe, case.modes)
    r = modes.omega.size
    if damping is None:
        damping = list(case.damping[:r]) + [case.residual_damping] * max(0, r - len(case.damping))
    zeta = np.asarray(damping, dtype=float)
    if zeta.size != r:
        raise InputError(f"{zeta.size} damping ratios for {r} modes")
    # The modal model has one actuator input and one sensor output: a case without them (a bare beam, two
    # sensors) is a case error, reported on its patches, not an internal failure.
    case.patch("actuator")
    case.patch("sensor")
    act = fe.electrode("actuator")
    sens = fe.electrode("sensor")
    e_tip = fe.force_vector()
    Phi = modes.shapes
    return ModalModel(
        omega=modes.omega, zeta=zeta,
        kinds=tuple("flexural" if f else "other" for f in modes.flexural),
        b_act=Phi.T @ act.g, f_tip=Phi.T @ e_tip, c_sens=Phi.T @ sens.c, t_tip=Phi.T @ e_tip, shapes=Phi,
    )
