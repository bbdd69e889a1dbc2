"""The FE model against closed forms: a bare cantilever (Euler-Bernoulli, Timoshenko), the symmetric three-layer
beam of model.md, and the PVDF bimorph benchmark (Tzou 1989, Hwang & Park 1993).

Error orders used in the tolerances (derived here, not fitted):

* Dispersion of the element: linear C0 shapes, one-point shear, consistent mass.  For a flexural wave of wavenumber
  k in a slender beam the element's frequency is high by (k Le)^2 / 8 to leading order (worked out from the
  element's 2x2 Bloch matrix; the next term is O((k Le)^4)).  A cantilever mode n has k = beta_n / L, and its
  boundary layers only lower the coefficient, so (beta_n Le)^2 / 8 bounds its discretisation error.
* Tip compliance: with one-point shear the two-node element is the exact Timoshenko element with a residual
  bending flexibility, 1/(kGA)_eff = 1/(kGA) - Le^2/(12 EI) (MacNeal 1978; Hughes, Taylor & Kanoknukulchai 1977),
  so a cantilever of N elements has the *exact* nodal tip compliance
  L^3/(3EI) (1 - 1/(4 N^2)) + L/(kGA)  (one element: L^3/(4EI) + L/(kGA), by hand from the 2x2 stiffness).
* Shear and rotary inertia lower an Euler-Bernoulli frequency by about (beta_n r)^2 (1 + E/(k G)) / 2 (r the radius
  of gyration); twice that is used as a bound.
* Float: K of a slender beam has a condition number of order (omega_max / omega_1)^2 ~ 1e9 - 1e11, so a static
  solve is good to ~1e-7 relative at worst, not 1e-15.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from scipy.optimize import brentq

from smartbeam.model.assembly import assemble
from smartbeam.model.case import case_from_dict
from smartbeam.model.materials import EPS0, builtin_materials, reduce_to_beam
from smartbeam.model.modal import flexural_modes, solve_modes

ALU = builtin_materials()["aluminium"]
E_AL, NU_AL, RHO_AL = ALU.E, ALU.nu, ALU.rho
G_AL = E_AL / (2.0 * (1.0 + NU_AL))
KS = 5.0 / 6.0
# Roots of 1 + cos(bL) cosh(bL) = 0 (cantilever), to 10 figures.
BETA_L = np.array([1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349])
# Float level of a static solve on these stiffness matrices (module docstring).
SOLVE_RTOL = 1e-7


def _modal_block(modes=4):
    return {"modes": modes, "damping": [0.01] * modes}


def bare_case(L, h, b=0.015, elements=160):
    """A cantilever with the faces removed: no patches, an aluminium core of thickness h."""
    return case_from_dict({"beam": {"length": L, "width": b, "core": {"material": "aluminium", "thickness": h}},
                           "mesh": {"elements": elements}, "modal": _modal_block()})


def tip_compliance(fe, K=None):
    e = fe.force_vector()
    return float(e @ spla.splu((fe.K if K is None else K).tocsc()).solve(e))


def section(b, h):
    A, I = b * h, b * h ** 3 / 12.0
    return dict(EI=E_AL * I, kGA=KS * G_AL * A, rhoA=RHO_AL * A, rhoI=RHO_AL * I)


def euler_bernoulli_hz(L, EI, rhoA):
    return BETA_L ** 2 / L ** 2 * np.sqrt(EI / rhoA) / (2.0 * np.pi)


# --------------------------------------------------------------------------- Timoshenko cantilever, exact

def _timoshenko_det(omega, L, EI, kGA, rhoA, rhoI):
    """Frequency determinant of a clamped-free Timoshenko beam (rotary inertia and shear), below the cut-off
    omega_c = sqrt(kGA / rhoI).

    Equations (w deflection, phi rotation, gamma = w' - phi):  rhoA w'' = [kGA (w' - phi)]',
    rhoI phi'' = EI phi'' + kGA (w' - phi)  (dots on the left).  With w, phi ~ exp(s x) and time ~ exp(i omega t):
    kGA EI s^4 + omega^2 (kGA rhoI + rhoA EI) s^2 + rhoA omega^2 (rhoI omega^2 - kGA) = 0, with roots
    s = +-a, +-i b.  Basis w = cosh ax, sinh ax, cos bx, sin bx, with phi = ra sinh, ra cosh, rb sin, -rb cos,
    ra = (kGA a^2 + rhoA omega^2)/(kGA a), rb = (rhoA omega^2 - kGA b^2)/(kGA b).
    Clamp: w(0) = phi(0) = 0; free end: EI phi'(L) = 0, kGA (w'(L) - phi(L)) = 0.
    """
    w2 = omega ** 2
    qa, qb, qc = kGA * EI, w2 * (kGA * rhoI + rhoA * EI), rhoA * w2 * (rhoI * w2 - kGA)
    disc = np.sqrt(qb * qb - 4.0 * qa * qc)
    a = np.sqrt((-qb + disc) / (2.0 * qa))
    b = np.sqrt((qb + disc) / (2.0 * qa))
    ra = (kGA * a ** 2 + rhoA * w2) / (kGA * a)
    rb = (rhoA * w2 - kGA * b ** 2) / (kGA * b)
    ch, sh, c, s = np.cosh(a * L), np.sinh(a * L), np.cos(b * L), np.sin(b * L)
    one, zero = np.ones_like(a), np.zeros_like(a)
    rows = [
        [one, zero, one, zero],                                             # w(0)
        [zero, ra, zero, -rb],                                              # phi(0)
        [ra * a * ch, ra * a * sh, rb * b * c, rb * b * s],                 # phi'(L)
        [a * sh - ra * sh, a * ch - ra * ch, -b * s - rb * s, b * c + rb * c],  # w'(L) - phi(L)
    ]
    A = np.moveaxis(np.array(rows, dtype=float), (0, 1), (-2, -1))
    A = A / np.max(np.abs(A), axis=-1, keepdims=True)  # positive row scaling: the sign of det is kept
    return np.linalg.det(A)


def timoshenko_cantilever_hz(L, EI, kGA, rhoA, rhoI, n=4):
    """The first n natural frequencies [Hz], roots of the frequency determinant bracketed on a grid and
    refined with brentq (Timoshenko frequencies lie below the Euler-Bernoulli ones)."""
    w_eb = euler_bernoulli_hz(L, EI, rhoA) * 2.0 * np.pi
    grid = np.linspace(0.02 * w_eb[0], 1.02 * w_eb[n - 1], 8000)
    d = _timoshenko_det(grid, L, EI, kGA, rhoA, rhoI)
    idx = np.flatnonzero(np.sign(d[:-1]) != np.sign(d[1:]))[:n]
    assert idx.size == n
    f = lambda w: float(_timoshenko_det(np.array([w]), L, EI, kGA, rhoA, rhoI)[0])
    return np.array([brentq(f, grid[i], grid[i + 1], xtol=1e-13, rtol=1e-15) for i in idx]) / (2.0 * np.pi)


def test_timoshenko_frequency_equation_reduces_to_euler_bernoulli():
    """Self-check of the closed form: a slender beam is within the shear / rotary-inertia bound below Euler-
    Bernoulli, and that lowering is first order in the shear compliance and rotary inertia (divide both by 10:
    the lowering divides by 10, up to second-order terms ~1e-5 of it and the determinant's float noise)."""
    L, b, h = 0.4, 0.015, 0.0005
    s = section(b, h)
    f_eb = euler_bernoulli_hz(L, s["EI"], s["rhoA"])
    real = timoshenko_cantilever_hz(L, **s)
    r2 = (BETA_L / L) ** 2 * h ** 2 / 12.0
    bound = r2 * (1.0 + E_AL / (KS * G_AL))  # twice the first-order shear + rotary-inertia lowering
    assert np.all(real < f_eb) and np.all(f_eb - real <= bound * f_eb)
    stiffer = timoshenko_cantilever_hz(L, s["EI"], 10.0 * s["kGA"], s["rhoA"], 0.1 * s["rhoI"])
    assert (f_eb - stiffer) == pytest.approx((f_eb - real) / 10.0, rel=0.02)


# --------------------------------------------------------------------------- bare beam

def test_bare_cantilever_euler_bernoulli_frequencies():
    L, b, h, N = 0.4, 0.015, 0.0005, 320  # L/h = 800: shear and rotary inertia below 7e-5 for mode 4
    fe = assemble(bare_case(L, h, b, N))
    f = flexural_modes(fe, 4).frequencies_hz
    s = section(b, h)
    rel = f / euler_bernoulli_hz(L, s["EI"], s["rhoA"]) - 1.0
    Le = L / N
    disc = (BETA_L * Le / L) ** 2 / 8.0                                        # dispersion bound (docstring)
    shear = (BETA_L / L) ** 2 * h ** 2 / 12.0 * (1.0 + E_AL / (KS * G_AL))    # shear + rotary inertia bound
    assert np.all(rel <= disc), (rel, disc)
    assert np.all(rel >= -shear), (rel, shear)


def test_thick_cantilever_converges_to_timoshenko_at_second_order():
    L, b, h = 0.05, 0.015, 0.01  # L/h = 5: Timoshenko frequencies 3 % (mode 1) to 40 % (mode 4) below EB
    s = section(b, h)
    f_t = timoshenko_cantilever_hz(L, **s)
    f_eb = euler_bernoulli_hz(L, s["EI"], s["rhoA"])
    assert np.all(f_t < 0.98 * f_eb)  # the case is genuinely thick: shear matters
    err = {}
    for N in (160, 320):
        m = solve_modes(assemble(bare_case(L, h, b, N)), count=8)
        # A thick beam has extensional modes among the lowest: compare the flexural ones.
        err[N] = m.frequencies_hz[m.flexural][:4] / f_t - 1.0
    # Consistent mass and the one-point shear element converge from above here; O(h^2): halving Le divides the
    # error by 4 (the O(h^4) term and the closed form's 1e-13 root tolerance move the ratio by < 1 %).
    assert np.all(err[320] > 0) and np.all(err[160] > err[320])
    assert err[160] / err[320] == pytest.approx(np.full(4, 4.0), rel=0.01)
    assert np.all(err[320] < 1e-4)


@pytest.mark.parametrize("L, h, N", [(0.4, 0.002, 160), (0.05, 0.01, 40), (0.4, 0.002, 1)])
def test_bare_tip_compliance(L, h, N):
    b = 0.015
    s = section(b, h)
    fe = assemble(bare_case(L, h, b, N))
    w = tip_compliance(fe)
    eb, shear = L ** 3 / (3.0 * s["EI"]), L / s["kGA"]
    # The exact nodal result of the element (MacNeal's residual bending flexibility), to float precision.
    assert w == pytest.approx(eb * (1.0 - 1.0 / (4.0 * N ** 2)) + shear, rel=SOLVE_RTOL)
    # Hence the continuum Timoshenko compliance L^3/(3EI) + L/(kGA) within the O(1/N^2) discretisation error.
    assert abs(w / (eb + shear) - 1.0) <= 1.0 / (4.0 * N ** 2) + SOLVE_RTOL


def test_no_shear_locking_with_five_elements():
    # A locking element would be ~100x too stiff here (model.md, full integration, L/h = 200).
    L, b, h, N = 0.4, 0.015, 0.002, 5
    s = section(b, h)
    fe = assemble(bare_case(L, h, b, N))
    w = tip_compliance(fe)
    eb = L ** 3 / (3.0 * s["EI"])
    assert abs(w / eb - 1.0) < 0.01
    f1 = flexural_modes(fe, 1).frequencies_hz[0]
    f1_eb = euler_bernoulli_hz(L, s["EI"], s["rhoA"])[0]
    assert abs(f1 / f1_eb - 1.0) < 0.01
    # and it is the element's own 1/(4 N^2) = 1 %, nothing spurious: see test_bare_tip_compliance.
    assert w / eb == pytest.approx(1.0 - 1.0 / (4.0 * N ** 2) + L / s["kGA"] / eb, rel=SOLVE_RTOL)


# --------------------------------------------------------------------------- symmetric three-layer beam

def sandwich_case(L, hc, hp, b=0.015, elements=160, material="PXE-5", polings=("up", "up"), materials=None,
                  core="aluminium"):
    """Two identical piezo faces along the whole length, both declared actuators (each driven, or shorted at 0 V)."""
    def face(f, pol):
        return {"name": f, "role": "actuator", "face": f, "start": 0.0, "length": L, "thickness": hp,
                "material": material, "poling": pol}
    d = {"beam": {"length": L, "width": b, "core": {"material": core, "thickness": hc}},
         "patches": [face("top", polings[0]), face("bottom", polings[1])],
         "mesh": {"elements": elements}, "modal": _modal_block()}
    if materials:
        d["materials"] = materials
    return case_from_dict(d)


def sandwich_EI(b, core, hc, face, hp):
    """model.md: EI = b [E_c h_c^3/12 + sum over the two faces (c11 h_p z_p^2 + c11_tilde h_p^3/12)]."""
    zp = 0.5 * (hc + hp)
    c11_tilde = face.c11 + face.e31 ** 2 / face.eps33  # written out, not the library's c11_bending
    return b * (core.c11 * hc ** 3 / 12.0 + 2.0 * (face.c11 * hp * zp ** 2 + c11_tilde * hp ** 3 / 12.0))


def test_symmetric_three_layer_bending_stiffness():
    """Closed circuit (K_short).  Constraining the three rotations to one turns the element into a Timoshenko
    element with exactly model.md's EI and kGA = sum k G_k A_k (faces with the D_x = 0 modulus); a constraint only
    stiffens, so that element's exact compliance L^3/(3EI)(1 - 1/(4N^2)) + L/(sum kGA) is a strict lower bound.
    The faces share the shear with the core: at worst the core carries it alone, L^3/(3EI) + L/(k G_c A_c) above."""
    L, b, hc, hp, N = 1.6, 0.015, 0.002, 0.001, 640  # L/H = 400: both bounds within 1e-5 of L^3/(3EI)
    pz, al = reduce_to_beam(builtin_materials()["PXE-5"]), reduce_to_beam(ALU)
    EI = sandwich_EI(b, al, hc, pz, hp)
    fe = assemble(sandwich_case(L, hc, hp, b, N))
    w = tip_compliance(fe, fe.K_short)
    eb = L ** 3 / (3.0 * EI)
    kGA_all = KS * b * (al.c55 * hc + 2.0 * (pz.c55 + pz.e15 ** 2 / pz.eps11) * hp)  # faces: D_x = 0 modulus
    kGA_core = KS * b * al.c55 * hc
    lower = eb * (1.0 - 1.0 / (4.0 * N ** 2)) + L / kGA_all
    upper = eb + L / kGA_core
    assert lower * (1.0 - SOLVE_RTOL) <= w <= upper
    assert upper / eb - 1.0 < 1e-5 and 1.0 - lower / eb < 1e-6  # so EI itself is checked to 1e-5


def actuation_tip(fe, V_top, V_bot, K=None):
    """Tip deflection for the two faces driven at V_top, V_bot (force on the structure -sum g phi)."""
    g_top, g_bot = (el.g for el in fe.electrodes)
    e = fe.force_vector()
    q = spla.splu((fe.K_short if K is None else K).tocsc()).solve(-(g_top * V_top + g_bot * V_bot))
    return float(e @ q)


def test_symmetric_three_layer_uniform_actuation():
    """V_top = +V, V_bot = -V, both faces poled up.  phi is the upper minus the lower electrode's potential
    (assembly docstring), so E_z = -phi/h_p: the top face has E_z = -V/h_p, the bottom +V/h_p.  Blocked, the top
    face carries sigma_x = -e31 E_z = e31 V/h_p (a force b e31 V at z = +(h_c+h_p)/2), the bottom the opposite,
    giving the moment M = sum N z = b e31 V (h_c + h_p); with M = EI w'' - M_p = 0 along the free beam the tip
    deflection is M L^2/(2 EI), signed: e31 < 0, V > 0 give M < 0, the top face extends and the tip goes down."""
    L, b, hc, hp, V = 0.4, 0.015, 0.002, 0.001, 1.0
    pz, al = reduce_to_beam(builtin_materials()["PXE-5"]), reduce_to_beam(ALU)
    EI = sandwich_EI(b, al, hc, pz, hp)
    M = b * pz.e31 * V * (hc + hp)
    expected = M * L ** 2 / (2.0 * EI)
    assert expected < 0
    w = {N: actuation_tip(assemble(sandwich_case(L, hc, hp, b, N)), +V, -V) for N in (20, 160)}
    # Linear elements represent the uniform curvature exactly: no discretisation error.  What is left are the
    # layerwise boundary layers at the clamp and the tip (each face's own rotation), of relative size
    # O((H/L)^2) = 1e-4 at L/H = 100 (measured ~1e-6), and float (SOLVE_RTOL).
    assert w[160] == pytest.approx(expected, rel=1e-4)
    assert w[20] == pytest.approx(w[160], rel=1e-6)
    # Same voltage on both faces (same poling): equal and opposite membrane forces about the mid-plane cancel
    # in bending; the beam only stretches, and the tip does not move (symmetry; float level of the moment).
    assert abs(actuation_tip(assemble(sandwich_case(L, hc, hp, b, 160)), +V, +V)) < 1e-9 * abs(expected)


# --------------------------------------------------------------------------- PVDF bimorph

PVDF_E, PVDF_E31, PVDF_EPS, PVDF_NU = 2e9, 0.046, 0.1062e-9, 0.3


def pvdf_table():
    """A PVDF with an isotropic compliance (E, nu), d31 = d32 = e31/E, and epsT33 = eps + d31 e31, so that the
    narrow reduction gives c11 = 1/s11 = E, e31 = d31/s11, eps33 = epsT33 - d31^2/s11 = eps exactly.  d33 = -2 d31
    and d15 = 0 (they do not enter a bimorph in bending); the coupling k31^2 = d31 e31/epsT33 ~ 1 %."""
    E, nu = PVDF_E, PVDF_NU
    S = np.zeros((6, 6))
    S[:3, :3] = -nu / E
    S[np.arange(3), np.arange(3)] = 1.0 / E
    S[3, 3] = S[4, 4] = S[5, 5] = 2.0 * (1.0 + nu) / E
    C = np.linalg.inv(S)
    d31 = PVDF_E31 / E
    epsT = (PVDF_EPS + d31 * PVDF_E31) / EPS0
    return {"kind": "piezo", "c11": C[0, 0], "c12": C[0, 1], "c13": C[0, 2], "c33": C[2, 2], "c44": C[3, 3],
            "c66": C[5, 5], "d31": d31, "d33": -2.0 * d31, "d15": 0.0, "epsT11_rel": epsT, "epsT33_rel": epsT,
            "rho": 1780.0}


def test_pvdf_bimorph_tip_deflection():
    L, b, hp, hc = 0.100, 0.005, 0.5e-3, 1e-6
    case = sandwich_case(L, hc, hp, b, 100, material="PVDF", polings=("up", "down"),
                         materials={"PVDF": pvdf_table()})
    lc = reduce_to_beam(case.patches[0].material, case.reduction)
    # The inline data reduce to the benchmark's constants (float: a 6x6 inversion and back, ~1e-15).
    assert lc.c11 == pytest.approx(PVDF_E, rel=1e-12)
    assert lc.e31 == pytest.approx(PVDF_E31, rel=1e-12)
    assert lc.eps33 == pytest.approx(PVDF_EPS, rel=1e-12)
    fe = assemble(case)
    # 1 V across the series pair: 0.5 V on each layer, the same sign of phi (upper minus lower potential) on
    # both, opposite polings, so one layer extends and the other contracts.
    w = actuation_tip(fe, 0.5, 0.5)
    d31, H = PVDF_E31 / PVDF_E, 2 * hp
    tzou = 1.5 * d31 * 1.0 * (L / H) ** 2
    assert tzou == pytest.approx(0.345e-6, rel=1e-12)
    # The model's closed form (uniform moment, no discretisation error) with the two things Tzou's formula leaves
    # out: the 1 um core (lever arm h_c + h_p, and EI) and the quadratic-potential stiffening of each layer's own
    # bending (c11 + e31^2/eps33, +1 % on a quarter of EI).
    al = reduce_to_beam(ALU)
    EI = sandwich_EI(b, al, hc, lc, hp)
    M = b * lc.e31 * 0.5 * (hc + hp)
    exact = abs(M) * L ** 2 / (2.0 * EI)
    assert abs(w) == pytest.approx(exact, rel=1e-4)  # boundary layers O((H/L)^2) = 1e-4 at L/H = 100
    # Against the published 0.345 um: those two effects lower it by 0.25 % + 0.1 %; 0.5 % bounds them.
    assert abs(w) == pytest.approx(tzou, rel=5e-3)
    # The split: the quadratic potential adds k^2 = e31^2/(eps33 c11) to the layers' own bending, a quarter of
    # EI; the core changes EI and the lever arm by (EI(h_c)/EI(0)) h_p/(h_c + h_p).  Their product (~3e-6) and
    # the boundary layers (~1e-6) are what is left.
    quad = lc.e31 ** 2 / (lc.eps33 * lc.c11) / 4.0
    EI_plain = lambda h_core: b * (al.c11 * h_core ** 3 / 12.0 + 2.0 * lc.c11 * hp * (0.5 * (h_core + hp)) ** 2
                                   + 2.0 * lc.c11 * hp ** 3 / 12.0)
    core = EI_plain(hc) / EI_plain(0.0) * hp / (hc + hp) - 1.0
    assert abs(w) < tzou and tzou / abs(w) - 1.0 == pytest.approx(quad + core, abs=2e-5)
