"""Materials: the beam reductions of PXE-5 and of an isotropic solid against model.md and against an independent
derivation from the 3-D *stiffness* form of the constitutive law (the code works from the compliances).

Independent derivation: the 3-D law in stress-charge form is sigma = cE eps - e^T E, D = e eps + epsS E with
e = d cE and epsS = epsT - d cE d^T.  A beam layer's c11 is sigma_x for eps_x = 1, E = 0, with the stresses the
beam leaves free (narrow: sigma_y = sigma_z = 0; wide: eps_y = 0, sigma_z = 0) and the shear strains free; its e31
is -sigma_x for E_z = 1, eps_x = 0 under the same conditions, its eps33 is D_z there.  Solving those small linear
systems for the free strains is a different route from s11 = (cE^-1)_11.
"""

from __future__ import annotations

import numpy as np
import pytest

from smartbeam.model.materials import (EPS0, Isotropic, Piezo, builtin_materials,
    check_positive_definite, reduce_to_beam)

PXE5 = builtin_materials()["PXE-5"]
ALU = builtin_materials()["aluminium"]


def _reduced_by_stiffness(cE, e, epsS, reduction):
    """(c11, e31, eps33) of a beam layer from the stress-charge form (module docstring)."""
    # Unknowns: the strains the beam leaves free.  Normal strains 2 (yy) and 3 (zz) for narrow, 3 only for wide;
    # the shear strains 4, 5, 6 are free in both but uncoupled from 1-3 and E3 for class mm2, so they drop out.
    free = [1, 2] if reduction == "narrow" else [2]

    def solve(eps_x, E3):
        # sigma_free = 0: cE[f, f] eps_f + cE[f, 0] eps_x - e[2, f] E3 = 0
        A = cE[np.ix_(free, free)]
        rhs = -(cE[free, 0] * eps_x - e[2, free] * E3)
        eps = np.zeros(6)
        eps[0] = eps_x
        eps[free] = np.linalg.solve(A, rhs)
        Evec = np.array([0.0, 0.0, E3])
        sigma = cE @ eps - e.T @ Evec
        D = e @ eps + epsS @ Evec
        return sigma[0], D[2]

    c11, _ = solve(1.0, 0.0)
    s_e, D_e = solve(0.0, 1.0)
    return c11, -s_e, D_e


def _stress_charge(material: Piezo):
    e = material.d @ material.cE
    epsS = material.epsT - material.d @ material.cE @ material.d.T
    return e, epsS


def test_pxe5_narrow_reduction_equals_model_md():
    lc = reduce_to_beam(PXE5, "narrow")
    # model.md quotes four significant figures, worked out from compliances it rounded to three (s11E = 15.0e-12,
    # s55E = 39.0e-12; exactly 15.0044e-12 and 39.0016e-12): half a unit of the fourth figure plus that rounding
    # is below 5e-4 relative for every constant (e15: 515/39.0 = 13.205 rounds to 13.21 where the exact
    # 515e-12 * 25.64e9 = 13.2046).
    rtol = 5e-4
    assert lc.c11 == pytest.approx(66.67e9, rel=rtol)
    assert lc.e31 == pytest.approx(-14.33, rel=rtol)
    assert lc.eps33 == pytest.approx(15.51e-9, rel=rtol)
    assert lc.c55 == pytest.approx(25.64e9, rel=rtol)
    assert lc.e15 == pytest.approx(13.21, rel=rtol)
    assert lc.eps11 == pytest.approx(9.14e-9, rel=rtol)
    s = np.linalg.inv(PXE5.cE)
    # model.md's compliances, to the three figures it quotes them (half a unit of the third figure: 3.4e-3).
    assert s[0, 0] == pytest.approx(15.0e-12, rel=3.4e-3)
    assert s[4, 4] == pytest.approx(39.0e-12, rel=1.3e-3)
    assert lc.rho == 7800.0


@pytest.mark.parametrize("reduction", ["narrow", "wide"])
def test_piezo_reduction_matches_stiffness_form(reduction):
    lc = reduce_to_beam(PXE5, reduction)
    e, epsS = _stress_charge(PXE5)
    c11, e31, eps33 = _reduced_by_stiffness(PXE5.cE, e, epsS, reduction)
    # Two exact routes in double precision through 6x6 inversions of a matrix of condition ~10 (1e-12 relative
    # covers a few hundred roundings; any modelling error would be of order 1e-2 or more).
    assert lc.c11 == pytest.approx(c11, rel=1e-12)
    assert lc.e31 == pytest.approx(e31, rel=1e-12)
    assert lc.eps33 == pytest.approx(eps33, rel=1e-12)
    # Transverse shear (both reductions): tau_xz = c55 gamma - e15 E_x with D_x, only strain 5 and field 1 coupled.
    c55 = PXE5.cE[4, 4]
    assert lc.c55 == pytest.approx(c55, rel=1e-12)
    assert lc.e15 == pytest.approx(e[0, 4], rel=1e-12)
    assert lc.eps11 == pytest.approx(epsS[0, 0], rel=1e-12)


def test_pxe5_wide_reduction_is_larger_as_model_md_says():
    lc = reduce_to_beam(PXE5, "wide")
    # model.md: "roughly 73 GPa and -20.5 C/m^2": its figures are given to +-0.5 GPa and +-0.05 C/m^2.
    assert lc.c11 == pytest.approx(73e9, abs=0.5e9)
    assert lc.e31 == pytest.approx(-20.5, abs=0.05)
    narrow = reduce_to_beam(PXE5, "narrow")
    # Constraining eps_y adds stiffness: the wide constants exceed the narrow ones (a strict inequality that a
    # sign error in s12 or d32 would reverse).
    assert lc.c11 > narrow.c11 and abs(lc.e31) > abs(narrow.e31) and lc.eps33 < narrow.eps33


def test_3d_e31_is_the_small_one():
    # model.md: the 3-D e31 of PXE-5 is about -3.2 C/m^2 (the classic mistake, a factor ~4.5 below the beam one).
    e, _ = _stress_charge(PXE5)
    assert e[2, 0] == pytest.approx(-3.2, abs=0.05)  # model.md quotes two figures
    assert reduce_to_beam(PXE5).e31 / e[2, 0] == pytest.approx(4.5, abs=0.05)


def test_bending_and_shear_moduli_of_the_quadratic_potential_and_dx_closure():
    lc = reduce_to_beam(PXE5)
    # Exact definitions (materials.py) ...
    assert lc.c11_bending == pytest.approx(lc.c11 + lc.e31 ** 2 / lc.eps33, rel=1e-15)
    # ... and model.md's figure for the D_x = 0 shear modulus, quoted to three figures (+-0.05 GPa).
    assert lc.c55_effective == pytest.approx(44.7e9, abs=0.05e9)
    assert lc.is_piezo


@pytest.mark.parametrize("reduction", ["narrow", "wide"])
def test_isotropic_reductions(reduction):
    E, nu, rho = ALU.E, ALU.nu, ALU.rho
    lc = reduce_to_beam(ALU, reduction)
    G = E / (2.0 * (1.0 + nu))
    # Textbook closed forms: narrow beam sigma_y = sigma_z = 0 gives E; cylindrical bending (eps_y = 0) the plate
    # modulus E / (1 - nu^2); the shear modulus G in both.  Floating point only (1e-14).
    expected = E if reduction == "narrow" else E / (1.0 - nu ** 2)
    assert lc.c11 == pytest.approx(expected, rel=1e-14)
    assert lc.c55 == pytest.approx(G, rel=1e-14)
    assert lc.rho == rho
    # Same through the independent stiffness route with the Lame stiffness matrix.
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), G
    cE = np.zeros((6, 6))
    cE[:3, :3] = lam
    cE[np.arange(3), np.arange(3)] = lam + 2 * mu
    cE[3, 3] = cE[4, 4] = cE[5, 5] = mu
    c11, _, _ = _reduced_by_stiffness(cE, np.zeros((3, 6)), np.eye(3), reduction)
    assert lc.c11 == pytest.approx(c11, rel=1e-12)  # a 2x2 solve with condition ~3
    # An elastic layer has no electric constants and no electric stiffening.
    assert (lc.e31, lc.e15, lc.eps33, lc.eps11) == (0.0, 0.0, 0.0, 0.0)
    assert not lc.is_piezo
    assert lc.c11_bending == lc.c11 and lc.c55_effective == lc.c55


def test_unknown_reduction_is_rejected():
    with pytest.raises(ValueError, match="medium"):
        reduce_to_beam(PXE5, "medium")


def test_positive_definiteness_check():
    check_positive_definite(PXE5)
    check_positive_definite(ALU)
    with pytest.raises(ValueError, match="nu"):
        check_positive_definite(Isotropic("bad", E=70e9, nu=0.5, rho=2700.0))
    # c12 > c11: an indefinite elastic stiffness.
    with pytest.raises(ValueError, match="cE"):
        check_positive_definite(Piezo.from_constants(
            "bad-c", c11=131.1e9, c12=179.84e9, c13=84.39e9, c33=123.1e9, c44=25.64e9, c66=25.64e9,
            d31=-215e-12, d33=500e-12, d15=515e-12, epsT11_rel=1800.0, epsT33_rel=2100.0, rho=7800.0))
    # d31 ten times PXE-5's: k31 = 4 > 1, the strain-charge matrix is indefinite although cE and epsT are not.
    with pytest.raises(ValueError, match="k31 = 4"):
        check_positive_definite(Piezo.from_constants(
            "bad-k", c11=131.1e9, c12=79.84e9, c13=84.39e9, c33=123.1e9, c44=25.64e9, c66=25.64e9,
            d31=-2150e-12, d33=500e-12, d15=515e-12, epsT11_rel=1800.0, epsT33_rel=2100.0, rho=7800.0))


def test_from_constants_layout():
    # Voigt placement of the data-sheet constants: d31 at (3,1), d15 at (1,5), d24 at (2,4); 6mm defaults.
    m = PXE5
    assert m.d[2, 0] == -215e-12 and m.d[2, 1] == -215e-12 and m.d[2, 2] == 500e-12
    assert m.d[0, 4] == 515e-12 and m.d[1, 3] == 515e-12
    assert m.cE[1, 1] == m.cE[0, 0] and m.cE[1, 2] == m.cE[0, 2] and m.cE[4, 4] == m.cE[3, 3]
    assert np.allclose(m.epsT, np.diag([1800.0, 1800.0, 2100.0]) * EPS0, rtol=1e-15, atol=0)
    # Nothing else: the whole matrices, written out by hand from the data sheet (IEEE 176 Voigt order
    # 11, 22, 33, 23, 13, 12; the shear d's in columns 4 (yz) and 5 (xz)).
    G = 1e9
    cE = np.array([[131.1, 79.84, 84.39, 0, 0, 0], [79.84, 131.1, 84.39, 0, 0, 0], [84.39, 84.39, 123.1, 0, 0, 0],
                   [0, 0, 0, 25.64, 0, 0], [0, 0, 0, 0, 25.64, 0], [0, 0, 0, 0, 0, 25.64]]) * G
    d = np.array([[0, 0, 0, 0, 515, 0], [0, 0, 0, 515, 0, 0], [-215, -215, 500, 0, 0, 0]]) * 1e-12
    assert np.array_equal(m.cE, cE) and np.array_equal(m.d, d)
    # The orthotropic (mm2) extras go where their names say and break the 6mm symmetry only there.
    o = Piezo.from_constants("mm2", c11=1.0, c12=2.0, c13=3.0, c33=4.0, c44=5.0, c66=6.0, d31=7.0, d33=8.0, d15=9.0,
                             epsT11_rel=10.0, epsT33_rel=11.0, rho=12.0, c22=13.0, c23=14.0, c55=15.0, d32=16.0,
                             d24=17.0, epsT22_rel=18.0)
    assert (o.cE[1, 1], o.cE[1, 2], o.cE[2, 1], o.cE[4, 4], o.cE[3, 3], o.cE[5, 5]) == (13.0, 14.0, 14.0, 15.0, 5.0, 6.0)
    assert (o.d[2, 1], o.d[1, 3], o.d[0, 4], o.d[2, 0]) == (16.0, 17.0, 9.0, 7.0)
    assert o.epsT[1, 1] == 18.0 * EPS0 and o.rho == 12.0


def test_wide_faces_reduces_the_faces_wide_and_the_core_narrow():
    from smartbeam.errors import InputError
    from smartbeam.model.materials import layer_reductions

    assert layer_reductions("wide-faces") == ("narrow", "wide")
    assert layer_reductions("narrow") == ("narrow", "narrow") and layer_reductions("wide") == ("wide", "wide")
    with pytest.raises(InputError, match="reduction 'plate'"):
        layer_reductions("plate")
    with pytest.raises(InputError, match="layer reduction 'wide-faces'"):
        reduce_to_beam(PXE5, "wide-faces")       # one layer is reduced one way or the other


def test_wide_faces_moves_f1_by_tenths_of_a_percent_as_model_md_says():
    # model.md quotes "tenths of a percent" for the wide reduction of the piezoelectric faces alone; the wide
    # reduction of every layer moves f1 by ~5 % (the core's E / (1 - nu^2): sqrt(1/(1 - 0.09)) - 1 = 4.8 % for
    # the core alone).  Strict bounds a wrong mapping (core wide, or faces narrow) would break.
    from smartbeam.model.build import build

    base = build(None)
    f1 = {r: build(base.case.with_changes(reduction=r)).modal.frequencies_hz[0] for r in ("wide", "wide-faces")}
    f1["narrow"] = base.modal.frequencies_hz[0]
    faces = f1["wide-faces"] / f1["narrow"] - 1.0
    assert 1e-3 < faces < 1e-2
    assert 0.04 < f1["wide"] / f1["narrow"] - 1.0 < 0.06
