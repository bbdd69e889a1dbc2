"""Materials: full 3-D data and their reduction to the constants of a beam layer.

A beam layer needs six numbers (SI units): the axial modulus ``c11`` [Pa], the transverse-shear modulus ``c55``
[Pa], and for a piezoelectric layer poled through the thickness the stress constants ``e31``, ``e15`` [C/m^2] and
the clamped permittivities ``eps33``, ``eps11`` [F/m], with the constitutive law (model.md)

    sigma_x = c11 eps_x - e31 E_z,    D_z = e31 eps_x + eps33 E_z,
    tau_xz  = c55 gamma - e15 E_x,    D_x = e15 gamma + eps11 E_x.

These are *beam-reduced* constants, obtained from the compliances with the stresses that the beam leaves free set
to zero, never the 3-D stiffnesses (the 3-D e31 of PXE-5 is about -3.2 C/m^2, against -14.3 C/m^2 reduced).

Two reductions (case option ``reduction``):

``narrow`` (default)
    free across the width, sigma_y = sigma_z = 0:  c11 = 1/s11, e31 = d31/s11, eps33 = eps33T - d31^2/s11.
``wide``
    strain-free across the width (cylindrical bending), eps_y = 0, sigma_z = 0: first eliminate sigma_y, giving
    s11' = s11 - s12^2/s22, d31' = d31 - s12 d32/s22, eps33' = eps33T - d32^2/s22, then as above with the primes.

``wide-faces``
    the wide reduction for the piezoelectric faces, the narrow one for the core (:func:`layer_reductions`): the
    thin faces are many times wider than they are thick, the paper's core only 7.5 times, so the faces are
    nearer to cylindrical bending than the core is (a reading, not a model of the width).

Transverse shear is the same in both: c55 = 1/s55, e15 = d15/s55, eps11 = eps11T - d15^2/s55.
Voigt order throughout: 1 xx, 2 yy, 3 zz, 4 yz, 5 xz, 6 xy; the poling axis is 3 (z).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

EPS0 = 8.8541878128e-12  # vacuum permittivity [F/m]

REDUCTIONS = ("narrow", "wide", "wide-faces")     # a case's choice (the module docstring)
LAYER_REDUCTIONS = ("narrow", "wide")              # what one layer is reduced by


def layer_reductions(reduction: str) -> tuple[str, str]:
    """(core, faces): the layer reductions of a case's ``reduction`` (the module docstring).

    Parameters
    ----------
    reduction : {"narrow", "wide", "wide-faces"}
        The case's reduction.

    Returns
    -------
    tuple of str
        The core's and the faces' reductions, each "narrow" or "wide".

    Raises
    ------
    InputError
        An unknown reduction.
    """
    if reduction not in REDUCTIONS:
        raise InputError(f"reduction {reduction!r} is not one of {REDUCTIONS}")
    return ("narrow", "wide") if reduction == "wide-faces" else (reduction, reduction)


@dataclass(frozen=True)
class Isotropic:
    """Isotropic elastic solid.

    Parameters
    ----------
    name : str
        The material's name.
    E : float
        Young's modulus [Pa].
    nu : float
        Poisson's ratio [-].
    rho : float
        Density [kg/m^3].
    """

    name: str
    E: float
    nu: float
    rho: float


@dataclass(frozen=True)
class Piezo:
    """Piezoelectric ceramic of class 6mm or mm2, poled along 3, as data sheets give it.

    Parameters
    ----------
    name : str
        The material's name.
    cE : numpy.ndarray
        (6, 6) stiffness at constant field [Pa] (Voigt order, module docstring).
    d : numpy.ndarray
        (3, 6) strain constants [m/V].
    epsT : numpy.ndarray
        (3, 3) free (constant-stress) permittivity [F/m].
    rho : float
        Density [kg/m^3].
    """

    name: str
    cE: np.ndarray
    d: np.ndarray
    epsT: np.ndarray
    rho: float

    # The generated __eq__ would compare the arrays with ==, whose truth value is ambiguous: comparing two cases
    # (frozen dataclasses holding a Piezo) raised ValueError.  Compare and hash by value instead.
    def __eq__(self, other):
        if not isinstance(other, Piezo):
            return NotImplemented
        return (self.name == other.name and self.rho == other.rho and np.array_equal(self.cE, other.cE)
                and np.array_equal(self.d, other.d) and np.array_equal(self.epsT, other.epsT))

    def __hash__(self):
        return hash((self.name, self.rho, np.asarray(self.cE, dtype=float).tobytes(),
                     np.asarray(self.d, dtype=float).tobytes(), np.asarray(self.epsT, dtype=float).tobytes()))

    @classmethod
    def from_constants(cls, name, *, c11, c12, c13, c33, c44, c66, d31, d33, d15, epsT11_rel, epsT33_rel, rho,
                       c22=None, c23=None, c55=None, d32=None, d24=None, epsT22_rel=None):
        """Build from the independent constants of a data sheet.

        The mm2 extras default to their 6mm (transversely isotropic) values c22 = c11, c23 = c13, c55 = c44,
        d32 = d31, d24 = d15, epsT22 = epsT11.

        Parameters
        ----------
        name : str
            The material's name.
        c11, c12, c13, c33, c44, c66 : float
            Stiffnesses at constant field [Pa].
        d31, d33, d15 : float
            Strain constants [m/V].
        epsT11_rel, epsT33_rel : float
            Free relative permittivities [-] (times EPS0).
        rho : float
            Density [kg/m^3].
        c22, c23, c55 : float, optional
            The mm2 stiffnesses [Pa].
        d32, d24 : float, optional
            The mm2 strain constants [m/V].
        epsT22_rel : float, optional
            The mm2 relative permittivity [-].

        Returns
        -------
        Piezo
            The material, matrices in Voigt order.
        """
        c22 = c11 if c22 is None else c22
        c23 = c13 if c23 is None else c23
        c55 = c44 if c55 is None else c55
        d32 = d31 if d32 is None else d32
        d24 = d15 if d24 is None else d24
        epsT22_rel = epsT11_rel if epsT22_rel is None else epsT22_rel
        cE = np.zeros((6, 6))
        cE[0, 0], cE[1, 1], cE[2, 2] = c11, c22, c33
        cE[0, 1] = cE[1, 0] = c12
        cE[0, 2] = cE[2, 0] = c13
        cE[1, 2] = cE[2, 1] = c23
        cE[3, 3], cE[4, 4], cE[5, 5] = c44, c55, c66
        d = np.zeros((3, 6))
        d[2, 0], d[2, 1], d[2, 2] = d31, d32, d33
        d[1, 3] = d24
        d[0, 4] = d15
        epsT = np.diag([epsT11_rel, epsT22_rel, epsT33_rel]) * EPS0
        return cls(name=name, cE=cE, d=d, epsT=epsT, rho=float(rho))


@dataclass(frozen=True)
class LayerConstants:
    """Beam-reduced constants of one layer (the module docstring has the law); the electric ones 0 if elastic.

    Parameters
    ----------
    c11 : float
        Axial modulus [Pa].
    c55 : float
        Transverse-shear modulus [Pa].
    rho : float
        Density [kg/m^3].
    e31, e15 : float, optional
        Stress constants [C/m^2].
    eps33, eps11 : float, optional
        Clamped permittivities [F/m].
    """

    c11: float
    c55: float
    rho: float
    e31: float = 0.0
    e15: float = 0.0
    eps33: float = 0.0
    eps11: float = 0.0

    @property
    def is_piezo(self) -> bool:
        """Whether the layer is piezoelectric (eps33 > 0)."""
        return self.eps33 > 0.0

    @property
    def c11_bending(self) -> float:
        """Modulus of the layer's own bending, c11 + e31^2/eps33 [Pa].

        The quadratic through-thickness potential, made stationary, leaves D_z uniform and stiffens only this
        term (model.md).
        """
        return self.c11 + (self.e31 ** 2 / self.eps33 if self.is_piezo else 0.0)

    @property
    def c55_effective(self) -> float:
        """Shear modulus with the approximation D_x = 0 of the x-field, c55 + e15^2/eps11 [Pa].

        With D_x = 0, E_x = -e15 gamma/eps11.  For linear elements the x-field from the potentials vanishes
        inside an element; D_x = 0 is the consistent closure we adopt for the paper's 'approximation of the
        x-component'.
        """
        return self.c55 + (self.e15 ** 2 / self.eps11 if self.is_piezo else 0.0)


def check_positive_definite(material) -> None:
    """Raise when a material's stiffness (or electromechanical) matrix is not positive definite.

    Parameters
    ----------
    material : Isotropic or Piezo
        The material.

    Raises
    ------
    InputError
        (a ValueError) naming the matrix, and for the electromechanical one the coupling factors.
    """
    if isinstance(material, Isotropic):
        if not (material.E > 0 and -1.0 < material.nu < 0.5):
            raise InputError(f"material {material.name!r}: isotropic stiffness is not positive definite "
                             f"(need E > 0 and -1 < nu < 0.5; got E={material.E!r}, nu={material.nu!r})")
        return
    eig_c = np.linalg.eigvalsh(material.cE)
    if eig_c.min() <= 0:
        raise InputError(f"material {material.name!r}: stiffness matrix cE is not positive definite "
                         f"(smallest eigenvalue {eig_c.min():.4g} Pa)")
    eig_e = np.linalg.eigvalsh(material.epsT)
    if eig_e.min() <= 0:
        raise InputError(f"material {material.name!r}: permittivity epsT is not positive definite")
    # The full strain-charge matrix [[sE, d^T], [d, epsT]] must be positive definite (coupling factors below 1).
    sE = np.linalg.inv(material.cE)
    full = np.block([[sE, material.d.T], [material.d, material.epsT]])
    # Scale to unit diagonal: the entries span 1e-12 .. 1e-8 and an unscaled eigvalsh would be meaningless.
    s = 1.0 / np.sqrt(np.diag(full))
    eig_full = np.linalg.eigvalsh(full * np.outer(s, s))
    if eig_full.min() <= 0:
        # Name the offending constants: the usual coupling factors k^2 = d^2 / (s epsT).
        k2 = {"k31": material.d[2, 0] ** 2 / (sE[0, 0] * material.epsT[2, 2]),
              "k33": material.d[2, 2] ** 2 / (sE[2, 2] * material.epsT[2, 2]),
              "k15": material.d[0, 4] ** 2 / (sE[4, 4] * material.epsT[0, 0])}
        ks = ", ".join(f"{n} = {np.sqrt(v):.3g}" for n, v in k2.items())
        raise InputError(f"material {material.name!r}: electromechanical matrix [[sE, d^T], [d, epsT]] is not "
                         f"positive definite (a coupling factor >= 1, or a combination of them; {ks}; "
                         f"d31 = {material.d[2, 0]:.4g}, d33 = {material.d[2, 2]:.4g}, d15 = {material.d[0, 4]:.4g} m/V)")


def reduce_to_beam(material, reduction: str = "narrow") -> LayerConstants:
    """Beam-reduced layer constants of a material (the module docstring has both reductions).

    Parameters
    ----------
    material : Isotropic or Piezo
        The material.
    reduction : {"narrow", "wide"}, optional
        Free across the width (narrow) or strain-free across it (wide, cylindrical bending).

    Returns
    -------
    LayerConstants
        The beam layer's constants.

    Raises
    ------
    InputError
        An unknown reduction.
    """
    if reduction not in LAYER_REDUCTIONS:
        raise InputError(f"layer reduction {reduction!r} is not one of {LAYER_REDUCTIONS}")
    if isinstance(material, Isotropic):
        G = material.E / (2.0 * (1.0 + material.nu))
        c11 = material.E if reduction == "narrow" else material.E / (1.0 - material.nu ** 2)
        return LayerConstants(c11=c11, c55=G, rho=material.rho)
    s = np.linalg.inv(material.cE)
    d31, d32, d15 = material.d[2, 0], material.d[2, 1], material.d[0, 4]
    eps33T, eps11T = material.epsT[2, 2], material.epsT[0, 0]
    s11, s12, s22, s55 = s[0, 0], s[0, 1], s[1, 1], s[4, 4]
    if reduction == "wide":
        s11, d31, eps33T = s11 - s12 ** 2 / s22, d31 - s12 * d32 / s22, eps33T - d32 ** 2 / s22
    return LayerConstants(
        c11=1.0 / s11,
        c55=1.0 / s55,
        rho=material.rho,
        e31=d31 / s11,
        e15=d15 / s55,
        eps33=eps33T - d31 ** 2 / s11,
        eps11=eps11T - d15 ** 2 / s55,
    )


def builtin_materials() -> dict:
    """The materials a case may name without defining them: the paper's Table 1.

    The stiffness table is read in GPa, as case-study.md corrects it.

    Returns
    -------
    dict
        Name (``"aluminium"``, ``"PXE-5"``) -> Isotropic or Piezo.
    """
    return {
        "aluminium": Isotropic("aluminium", E=70e9, nu=0.3, rho=2710.0),
        "PXE-5": Piezo.from_constants(
            "PXE-5", c11=131.1e9, c12=79.84e9, c13=84.39e9, c33=123.1e9, c44=25.64e9, c66=25.64e9,
            d31=-215e-12, d33=500e-12, d15=515e-12, epsT11_rel=1800.0, epsT33_rel=2100.0, rho=7800.0),
    }
