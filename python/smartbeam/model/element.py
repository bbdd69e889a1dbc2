"""The two-node, three-layer, partial-layerwise smart-beam element (Vasques & Dias Rodrigues 2006, Section 2).

Kinematics, paper Eq. (1), z up, zeta measured from each layer's own mid-plane, core thickness h_c::

    core      u = u0 + zeta theta_c
    top (b)   u = u0 + (h_c/2) theta_c + (zeta + h_b/2) theta_b
    bottom(a) u = u0 - (h_c/2) theta_c + (zeta - h_a/2) theta_a
    w = w0 in every layer;  gamma_k = theta_k + w0'

so that theta = -w0' in the Euler-Bernoulli limit.  Mid-plane strains and curvatures of the layers::

    eps_c0 = u0',   eps_b0 = u0' + (h_c/2) theta_c' + (h_b/2) theta_b',
    eps_a0 = u0' - (h_c/2) theta_c' - (h_a/2) theta_a',   kappa_k = theta_k'.

Element DoFs, paper Eq. (2): per node [u0, w0, theta_a, theta_c, theta_b] (bottom face, core, top face), nodes 1
then 2; linear C0 shapes; one electric DoF per face and element, the face's potential difference
phi_k = (potential of its upper electrode) - (potential of its lower electrode), uniform over the element.

Electric enthalpy of the element (what Hamilton's principle varies)::

    H = 1/2 q^T K q + sum_k phi_k g_k^T q - 1/2 sum_k C_k phi_k^2

with g_k = b L e31_k * d(eps_k0)/dq (a pin force plus end moments), C_k = b L eps33_k / h_k.  In the paper's
notation K_uphi = [g_a, g_b] and K_phiphi = -diag(C_a, C_b) (Eq. 3); the charge that flows onto the upper
electrode of face k is Q_k = C_k phi_k - g_k^T q.  For a face poled down (-z) e31 and e15 change sign.

Stiffness: membrane and bending exact (constant strains); transverse shear with one-point (reduced) integration,
which removes shear locking; the face's own bending uses c11 + e31^2/eps33 (quadratic potential) and its shear
c55 + e15^2/eps11 (D_x = 0), see :class:`smartbeam.model.materials.LayerConstants`.  Mass: consistent, translational
and rotary inertia of every layer, two-point Gauss (exact for products of linear shapes).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .materials import LayerConstants

NDOF_NODE = 5
U0, W0, TH_BOT, TH_CORE, TH_TOP = range(NDOF_NODE)
_GAUSS2 = (0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0))


@dataclass(frozen=True)
class Layer:
    """One layer of an element.

    Parameters
    ----------
    constants : LayerConstants
        Its beam-reduced constants.
    thickness : float
        Its thickness [m].
    poling : float, optional
        The poling sign: +1 up (+z), -1 down.
    """

    constants: LayerConstants
    thickness: float
    poling: float = 1.0


@dataclass(frozen=True)
class ElementMatrices:
    """The matrices of one element (10 DoFs: 5 per node, module docstring).

    Parameters
    ----------
    K : numpy.ndarray
        (10, 10) stiffness (SI, in the units of the DoFs).
    M : numpy.ndarray
        (10, 10) consistent mass (SI).
    g_top : numpy.ndarray or None
        (10,) the top face's electromechanical coupling vector (generalised force per volt); None without a
        top face.
    g_bot : numpy.ndarray or None
        (10,) the same for the bottom face.
    C_top : float
        The top face's capacitance [F] (0 without one).
    C_bot : float
        The bottom face's capacitance [F].
    """

    K: np.ndarray
    M: np.ndarray
    g_top: np.ndarray | None
    g_bot: np.ndarray | None
    C_top: float
    C_bot: float


def _row(entries, n=2 * NDOF_NODE):
    r = np.zeros(n)
    for idx, val in entries:
        r[idx] += val
    return r


def _nodal(dof, a1, a2):
    """Row vector of a1 * dof(node 1) + a2 * dof(node 2)."""
    return _row([(dof, a1), (NDOF_NODE + dof, a2)])


def element_matrices(length: float, width: float, core: Layer, top: Layer | None, bottom: Layer | None,
                     shear_correction: float) -> ElementMatrices:
    """Matrices of one element.

    Parameters
    ----------
    length : float
        The element's length [m].
    width : float
        The beam's width [m].
    core : Layer
        The core layer.
    top : Layer or None
        The top face (a piezoelectric patch), None where there is none.
    bottom : Layer or None
        The bottom face, None where there is none.
    shear_correction : float
        The shear correction factor k_s [-].

    Returns
    -------
    ElementMatrices
        K, M and the faces' couplings and capacitances.
    """
    L, b, ks = float(length), float(width), float(shear_correction)
    hc = core.thickness
    dN = (-1.0 / L, 1.0 / L)

    def deriv(dof):
        return _nodal(dof, *dN)

    def mid(dof):
        return _nodal(dof, 0.5, 0.5)

    u0p, w0p = deriv(U0), deriv(W0)
    K = np.zeros((10, 10))
    M = np.zeros((10, 10))

    # (layer, rotation DoF, mid-plane axial displacement as a function of the shape values (N1, N2), eps0 row)
    layers: list[tuple[Layer, int, Callable[..., np.ndarray], np.ndarray]] = [
        (core, TH_CORE, lambda n: _nodal(U0, *n), u0p)]
    if top is not None:
        ht = top.thickness
        layers.append((top, TH_TOP,
                       lambda n, ht=ht: _nodal(U0, *n) + 0.5 * hc * _nodal(TH_CORE, *n) + 0.5 * ht * _nodal(TH_TOP, *n),
                       u0p + 0.5 * hc * deriv(TH_CORE) + 0.5 * ht * deriv(TH_TOP)))
    if bottom is not None:
        hb = bottom.thickness
        layers.append((bottom, TH_BOT,
                       lambda n, hb=hb: _nodal(U0, *n) - 0.5 * hc * _nodal(TH_CORE, *n) - 0.5 * hb * _nodal(TH_BOT, *n),
                       u0p - 0.5 * hc * deriv(TH_CORE) - 0.5 * hb * deriv(TH_BOT)))

    couplings = {}
    for layer, th, axial, eps0 in layers:
        c, h = layer.constants, layer.thickness
        kappa = deriv(th)
        gamma = mid(th) + w0p  # one-point (reduced) integration of the shear term
        K += b * L * (c.c11 * h * np.outer(eps0, eps0)
                      + c.c11_bending * h ** 3 / 12.0 * np.outer(kappa, kappa)
                      + ks * c.c55_effective * h * np.outer(gamma, gamma))
        for xi in _GAUSS2:
            n = (1.0 - xi, xi)
            a, w, t = axial(n), _nodal(W0, *n), _nodal(th, *n)
            M += 0.5 * L * c.rho * b * (h * (np.outer(a, a) + np.outer(w, w)) + h ** 3 / 12.0 * np.outer(t, t))
        if c.is_piezo:
            couplings[th] = (b * L * c.e31 * layer.poling * eps0, b * L * c.eps33 / h)

    g_top, C_top = couplings.get(TH_TOP, (None, 0.0))
    g_bot, C_bot = couplings.get(TH_BOT, (None, 0.0))
    return ElementMatrices(K=K, M=M, g_top=g_top, g_bot=g_bot, C_top=C_top, C_bot=C_bot)
