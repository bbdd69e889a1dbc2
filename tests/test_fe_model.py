"""The assembled model of the paper's beam: mesh convergence, symmetry and definiteness, reciprocity, energy, the
modal model against the full FE statics, and the two sensor-electrode models.

Float level: K has a condition number of order (omega_max/omega_1)^2 ~ 1e9 - 1e10 at 160 elements (2.5 mm
elements, axial waves in the faces against the first bending mode), so two solves that are equal in exact
arithmetic agree to ~1e-9 relative at best and 1e-7 at worst; quantities read off the modes (eigsh, tolerance at
machine precision) carry ~1e-10.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from smartbeam.model.assembly import assemble
from smartbeam.model.case import load_case
from smartbeam.model.element import TH_BOT, TH_CORE, TH_TOP, U0
from smartbeam.model.materials import reduce_to_beam
from smartbeam.model.modal import Modes, flexural_modes, modal_model, solve_modes
from smartbeam.model.statespace import state_space
from smartbeam.model.statics import fe_statics, modal_statics, static_tip_force_shape

CASE = load_case()
BETA_L = np.array([1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349])
SOLVE_RTOL = 1e-7


def with_electrode(case, electrode):
    patches = tuple(dataclasses.replace(p, electrode=electrode) if p.role == "sensor" else p for p in case.patches)
    return case.with_changes(patches=patches)


def swapped_roles(case):
    """The same beam with the actuator and sensor patches exchanged (same electrode model for the new sensor)."""
    electrode = case.patch("sensor").electrode
    patches = tuple(dataclasses.replace(p, role="sensor", electrode=electrode) if p.role == "actuator"
                    else dataclasses.replace(p, role="actuator", electrode="element-average")
                    for p in case.patches)
    return case.with_changes(patches=patches)


# --------------------------------------------------------------------------- mesh convergence

def test_mesh_convergence_of_the_papers_beam():
    meshes = (80, 160, 320, 640)
    f = {n: flexural_modes(assemble(CASE.with_changes(elements=n)), 4).frequencies_hz for n in meshes}
    # Consistent mass with this element converges from above here: every refinement lowers every frequency.
    for a, b in zip(meshes, meshes[1:]):
        assert np.all(f[a] > f[b]), (a, b, f[a] - f[b])
    # O(h^2): successive differences fall by 4.  At 80 elements (5 mm) the mesh is not yet asymptotic: the
    # interface shear lag at the patch ends decays over ~0.6 mm, and a one-point-integrated face represents it,
    # for Le much above that, as a sign-alternating wave along the patch (measured ratio 69 for mode 1, 4.4 for
    # mode 4 on 80/160/320).  From 160 on the ratio is 4 to 0.1 %; the next term, O(h^4)/O(h^2) ~ (beta_4 Le)^2,
    # and float (below) are inside 2 %.  Mode 1 is left out of the ratio: its differences at 320 -> 640
    # (3e-6 Hz, 2.5e-7 relative) are within reach of its float floor eps * lambda_max/lambda_1 ~ 1e-6.
    ratio = (f[160] - f[320]) / (f[320] - f[640])
    assert ratio[1:] == pytest.approx(np.full(3, 4.0), rel=0.02)
    # Richardson: the limits from (160, 320) and (320, 640) agree (what is left is the O(h^4) term).
    lim_a = f[320] - (f[160] - f[320]) / 3.0
    lim_b = f[640] - (f[320] - f[640]) / 3.0
    assert lim_a == pytest.approx(lim_b, rel=1e-6)
    # The paper's 160-element mesh: its discretisation error is within the element's dispersion error for a
    # wave of the bare cantilever's wavenumber, (beta_n Le)^2 / 8 (test_fe_closed_forms), i.e. below 0.06 %.
    err160 = f[160] / lim_b - 1.0
    bound = (BETA_L / 160) ** 2 / 8.0  # beta_n Le = (beta_n L) / N
    assert np.all(err160 > 0) and np.all(err160 <= bound), (err160, bound)
    assert np.all(bound < 6e-4)


# --------------------------------------------------------------------------- symmetry and definiteness

@pytest.mark.parametrize("electrode", ["element-average", "equipotential"])
def test_K_and_M_symmetric_positive_definite(electrode):
    fe = assemble(with_electrode(CASE, electrode))
    for name, A in (("K", fe.K), ("K_short", fe.K_short), ("M", fe.M)):
        D = A.toarray()
        # Assembled from exactly symmetric element matrices; only the order of the sums can differ.
        assert np.max(np.abs(D - D.T)) <= 1e-14 * np.max(np.abs(D)), name
        np.linalg.cholesky(D)  # raises LinAlgError unless positive definite
        # No structural zeros stored (a clean pattern for the factorisation).
        assert np.all(A.data != 0.0), name
    # The open-circuit sensor only adds stiffness: K - K_short is positive semi-definite.
    dK = (fe.K - fe.K_short).toarray()
    ev = np.linalg.eigvalsh(dK)
    assert ev.min() >= -1e-12 * ev.max() and ev.max() > 0


# --------------------------------------------------------------------------- reciprocity

def _face_strain_charge(case, fe, patch, q):
    """Charge onto the upper electrode of a short-circuited patch, from the kinematics of model.md directly:
    Q = -b * integral of D_z = -b e31 (poling sign) * sum_e Le eps_k0,e, eps_k0 the face's mid-plane strain."""
    lc = reduce_to_beam(patch.material, case.reduction)
    hc, hp, b = case.core_thickness, patch.thickness, case.width
    Le = case.length / case.elements
    sign = 1.0 if patch.poling == "up" else -1.0
    th, side = (TH_TOP, +1.0) if patch.face == "top" else (TH_BOT, -1.0)

    def val(node, dof):
        i = fe.dof_index[node, dof]
        return q[i] if i >= 0 else 0.0

    Q = 0.0
    for e in range(case.elements):
        xm = 0.5 * (fe.x_nodes[e] + fe.x_nodes[e + 1])
        if not patch.start < xm < patch.end:
            continue
        d = lambda dof: (val(e + 1, dof) - val(e, dof)) / Le
        eps0 = d(U0) + side * (0.5 * hc * d(TH_CORE) + 0.5 * hp * d(th))
        Q += -b * lc.e31 * sign * Le * eps0
    return Q


@pytest.mark.parametrize("freq_hz", [0.0, 40.0, 150.0])
@pytest.mark.parametrize("role", ["actuator", "sensor"])
def test_reciprocity_charge_per_tip_force_equals_tip_per_volt(role, freq_hz):
    """Maxwell-Betti for the electromechanical pair (assembly docstring): with the patch short-circuited, the
    charge per unit tip force equals the tip deflection per volt on that patch.  The actuator's partner, the
    sensor, stays open (K of the model); for the sensor patch shorted the actuator is driven at 0 V (K_short).
    The charge is computed from the strains, not from the coupling vector, so g is checked against the
    kinematics too.  Also dynamically, with K - omega^2 M (frequencies off the resonances 11.6, 71.5, 196 Hz)."""
    fe = assemble(CASE)
    patch = CASE.patch(role)
    el = fe.electrode(role)
    K = fe.K if role == "actuator" else fe.K_short
    D = (K - (2 * np.pi * freq_hz) ** 2 * fe.M).tocsc()
    lu = spla.splu(D)
    e = fe.force_vector()
    w_per_volt = e @ lu.solve(-el.g)
    q_force = lu.solve(e)
    Q_per_force = _face_strain_charge(CASE, fe, patch, q_force)
    assert Q_per_force == pytest.approx(-el.g @ q_force, rel=1e-12)  # g is b e31 d(eps0)/dq exactly
    assert Q_per_force == pytest.approx(w_per_volt, rel=SOLVE_RTOL)
    if freq_hz == 0.0 and role == "actuator":
        # Signs (assembly docstring): the top actuator poled up extends under +phi and bends the tip down.
        assert w_per_volt < 0


def test_reciprocity_between_two_unlike_patches():
    """Electrical reciprocity with equipotential electrodes on an asymmetric pair (actuator top 1 mm on 5-35 mm,
    sensor bottom 0.5 mm on 10-60 mm).  With both shorted, Q = Cm V with the symmetric mutual capacitance
    Cm = diag(C) + G^T (K_short - omega^2 M)^-1 G (from Q = C phi - g^T q).  Open sensor: V_s/V_a = -Cm_sa/Cm_ss;
    roles exchanged: V_a/V_s = -Cm_as/Cm_aa.  Hence Cm_ss H_sa = Cm_aa H_as."""
    patches = list(CASE.patches)
    patches[0] = dataclasses.replace(patches[0], start=0.005, length=0.030, thickness=0.001)
    patches[1] = dataclasses.replace(patches[1], start=0.010, length=0.050, thickness=0.0005, electrode="equipotential")
    case1 = CASE.with_changes(patches=tuple(patches))
    patches2 = [dataclasses.replace(patches[0], role="sensor", electrode="equipotential"),
                dataclasses.replace(patches[1], role="actuator", electrode="element-average")]
    case2 = CASE.with_changes(patches=tuple(patches2))
    fe1, fe2 = assemble(case1), assemble(case2)
    gA, gS = fe1.electrode("actuator").g, fe1.electrode("sensor").g
    CA, CS = fe1.electrode("actuator").capacitance, fe1.electrode("sensor").capacitance
    for freq in (0.0, 30.0, 150.0):
        w2 = (2 * np.pi * freq) ** 2
        H_sa = fe1.electrode("sensor").c @ spla.spsolve((fe1.K - w2 * fe1.M).tocsc(), -gA)
        H_as = fe2.electrode("sensor").c @ spla.spsolve((fe2.K - w2 * fe2.M).tocsc(), -fe2.electrode("actuator").g)
        lu = spla.splu((fe1.K_short - w2 * fe1.M).tocsc())
        Cm_ss = CS + gS @ lu.solve(gS)
        Cm_aa = CA + gA @ lu.solve(gA)
        Cm_sa = gS @ lu.solve(gA)
        assert Cm_ss * H_sa == pytest.approx(Cm_aa * H_as, rel=SOLVE_RTOL)
        assert Cm_ss * H_sa == pytest.approx(-Cm_sa, rel=SOLVE_RTOL)
        # The electrodes' sensing rows are c = G / C (one shared potential).
        assert np.allclose(fe1.electrode("sensor").c, gS / CS, rtol=1e-14, atol=0)


def _transfer(ss, s, row=0):
    """C[row] (s I - A)^-1 B_phi of the modal state space."""
    n = ss.A.shape[0]
    return (ss.C_all[row] @ np.linalg.solve(s * np.eye(n) - ss.A, ss.B_phi))[0]


def test_modal_state_space_actuator_to_sensor_is_unchanged_by_exchanging_the_roles():
    """The paper's pair is symmetric about the core's mid-plane (identical collocated patches); exchanging the
    roles of the two patches (and, by the mirror z -> -z, reversing both polings and both voltage senses) gives
    the same structure, so by reciprocity and symmetry the actuator-volt-to-sensor-voltage transfer of the modal
    state space is unchanged, at every frequency, for both electrode models."""
    for electrode in ("element-average", "equipotential"):
        case1 = with_electrode(CASE, electrode)
        ss1 = state_space(modal_model(case1, assemble(case1)))
        case2 = swapped_roles(case1)
        ss2 = state_space(modal_model(case2, assemble(case2)))
        assert ss1.omega == pytest.approx(ss2.omega, rel=1e-10)
        for f in (0.0, 5.0, 11.6, 50.0, 300.0):
            s = 2j * np.pi * f
            assert _transfer(ss1, s) == pytest.approx(_transfer(ss2, s), rel=1e-8)
        # and the tip force's path: w_tip per volt is the charge per tip force of the modal model (b = Phi^T g).
        mm = modal_model(case1, assemble(case1))
        assert np.sum(mm.t_tip * -mm.b_act / mm.omega ** 2) == pytest.approx(
            np.sum(-mm.b_act * mm.f_tip / mm.omega ** 2), rel=1e-14)


def test_modes_mass_normalised_and_state_space_layout():
    bm_fe = assemble(CASE)
    modes = flexural_modes(bm_fe, 4)
    Phi = modes.shapes
    # eigsh at machine-precision tolerance: orthonormality to ~1e-10.
    assert Phi.T @ (bm_fe.M @ Phi) == pytest.approx(np.eye(4), abs=1e-10)
    assert Phi.T @ (bm_fe.K @ Phi) == pytest.approx(np.diag(modes.omega ** 2), rel=1e-9, abs=1e-9 * modes.omega[-1] ** 2)
    assert np.all(modes.flexural) and np.all(modes.transverse_fraction > 0.99)
    mm = modal_model(CASE, bm_fe, modes)
    ss = state_space(mm)
    r = 4
    assert np.array_equal(ss.A[:r, r:], np.eye(r)) and np.array_equal(ss.A[r:, :r], -np.diag(mm.omega ** 2))
    assert np.allclose(ss.A[r:, r:], -np.diag(2 * mm.zeta * mm.omega), rtol=1e-15, atol=0)
    assert np.array_equal(ss.B_phi[r:, 0], -mm.b_act) and np.array_equal(ss.B_u[r:, 0], mm.f_tip)
    assert np.array_equal(ss.C[0, :r], mm.c_sens) and np.array_equal(ss.C[1, r:], mm.c_sens)
    assert np.array_equal(ss.C_tip[0, :r], mm.t_tip)
    assert mm.zeta.tolist() == list(CASE.damping)
    # DC gains of the state space are the modal statics, and carry the full FE model's signs and sizes (the 4-mode
    # truncation misses the static flexibility of the dropped modes: 0.07 % in compliance, ~1 % in the coupled
    # figures, see test_modal_statics_converge_to_fe_statics; 2 % bounds it).
    dc = lambda Cr, B: float(Cr @ np.linalg.solve(-ss.A, B)[:, 0])
    ms, fs = modal_statics(mm), fe_statics(bm_fe)
    assert dc(ss.C_tip[0], ss.B_phi) == pytest.approx(ms.tip_per_volt, rel=1e-12)
    assert dc(ss.C_tip[0], ss.B_u) == pytest.approx(ms.tip_compliance, rel=1e-12)
    assert dc(ss.C[0], ss.B_u) / dc(ss.C_tip[0], ss.B_u) / 1e3 == pytest.approx(ms.sensor_v_per_mm, rel=1e-12)
    assert dc(ss.C_tip[0], ss.B_phi) == pytest.approx(fs.tip_per_volt, rel=0.02)
    assert dc(ss.C_tip[0], ss.B_u) == pytest.approx(fs.tip_compliance, rel=0.02)
    assert dc(ss.C[0], ss.B_u) == pytest.approx(fs.sensor_v_per_mm * 1e3 * fs.tip_compliance, rel=0.02)


# --------------------------------------------------------------------------- energy

def _dense_modes(fe):
    lam, vec = sla.eigh(fe.K.toarray(), fe.M.toarray())
    return np.sqrt(lam), vec


def test_energy_conserved_in_the_undamped_free_response():
    """Scenario 1's release, undamped: the exact solution by superposition of *all* modes of the FE model
    (open-circuit sensor, so the energy is kinetic + strain + the sensor's electric energy, all in q^T K q).
    Evaluated with the physical matrices the energy stays F w_tip / 2 (Clapeyron) at all times."""
    case = CASE.with_changes(elements=80)
    fe = assemble(case)
    q0, F = static_tip_force_shape(fe, 1.5e-3)
    e = fe.force_vector()
    assert e @ q0 == pytest.approx(1.5e-3, rel=1e-12)
    E0 = 0.5 * F * (e @ q0)
    assert 0.5 * q0 @ (fe.K @ q0) == pytest.approx(E0, rel=SOLVE_RTOL)
    omega, Phi = _dense_modes(fe)
    eta0 = Phi.T @ (fe.M @ q0)
    for t in (3.7e-3, 0.05, 0.4321, 1.1):
        q = Phi @ (eta0 * np.cos(omega * t))
        v = Phi @ (-omega * eta0 * np.sin(omega * t))
        E = 0.5 * v @ (fe.M @ v) + 0.5 * q @ (fe.K @ q)
        # dense eigh gives each omega_i^2 to ~eps * lambda_max (1e-7 relative for mode 1, which carries most of
        # the energy), while q^T K q uses K itself: the float floor of the exchange is SOLVE_RTOL.
        assert E == pytest.approx(E0, rel=SOLVE_RTOL)
        assert 0.5 * v @ (fe.M @ v) > 1e-3 * E0  # the energy genuinely moves between kinetic and potential


def test_energy_balance_of_the_damped_modal_model():
    """The modal state space with the case's damping: E(0) - E(T) equals the energy dissipated, the integral of
    sum 2 zeta_i omega_i eta_i'^2 = x^T Qd x, computed exactly (no time stepping): W = int_0^T e^{A^T t} Qd e^{A t}
    dt solves the Lyapunov equation A^T W + W A = e^{A^T T} Qd e^{A T} - Qd (A is stable)."""
    fe = assemble(CASE)
    mm = modal_model(CASE, fe)
    ss = state_space(mm)
    r = mm.n_modes
    q0, _ = static_tip_force_shape(fe, 1.5e-3)
    x0 = np.concatenate([mm.shapes.T @ (fe.M @ q0), np.zeros(r)])
    Wen = np.diag(np.concatenate([mm.omega ** 2, np.ones(r)])) / 2.0   # E = x^T Wen x
    Qd = np.zeros((2 * r, 2 * r))
    Qd[r:, r:] = np.diag(2.0 * mm.zeta * mm.omega)                     # power dissipated = x^T Qd x
    for T in (0.01, 0.2, 1.0):
        Phi = sla.expm(ss.A * T)
        xT = Phi @ x0
        W = sla.solve_continuous_lyapunov(ss.A.T, Phi.T @ Qd @ Phi - Qd)
        dissipated = x0 @ W @ x0
        E0, ET = x0 @ Wen @ x0, xT @ Wen @ xT
        assert ET < E0
        # An 8x8 expm (|A T| up to 2e3) and Lyapunov solve: ~1e-12 relative; 1e-9 leaves room.
        assert E0 - ET == pytest.approx(dissipated, rel=1e-9)
    # Undamped, the same exact integration conserves the energy (|A T| ~ 1e3: ~1e-13).
    ss0 = state_space(dataclasses.replace(mm, zeta=np.zeros(r)))
    for T in (0.0123, 0.4321):
        xT = sla.expm(ss0.A * T) @ x0
        assert xT @ Wen @ xT == pytest.approx(x0 @ Wen @ x0, rel=1e-10)


# --------------------------------------------------------------------------- modal statics -> FE statics

def _modes_from_dense(fe):
    omega, Phi = _dense_modes(fe)
    w = fe.transverse_dofs()
    frac = np.einsum("ij,ij->j", Phi[w], fe.M[w][:, w] @ Phi[w])
    return Modes(omega=omega, shapes=Phi, flexural=frac > 0.5, transverse_fraction=frac)


def test_modal_statics_converge_to_fe_statics():
    fe = assemble(CASE)
    ref = fe_statics(fe)
    errs = []
    for r in (4, 8, 16, 32, 64):
        modes = solve_modes(fe, count=r)
        st = modal_statics(modal_model(CASE, fe, modes, damping=[0.01] * r))
        errs.append(np.array([st.tip_compliance / ref.tip_compliance - 1.0,
                              st.sensor_v_per_mm / ref.sensor_v_per_mm - 1.0,
                              st.tip_per_volt / ref.tip_per_volt - 1.0]))
    errs = np.array(errs)
    # The tip compliance is sum t_i^2 / omega_i^2 of positive terms: it grows to the FE value from below.
    assert np.all(errs[:, 0] < 0) and np.all(np.diff(errs[:, 0]) > 0)
    # The coupled figures converge too (not term by term monotone: each mode's sign is its own).
    assert np.all(np.abs(errs[-1]) < np.abs(errs[0]) / 10)
    assert np.all(np.abs(errs[-1]) < 1e-3)
    # All the modes: the modal sums are the FE statics exactly (80 elements, dense eigh).
    fe80 = assemble(CASE.with_changes(elements=80))
    modes = _modes_from_dense(fe80)
    n = modes.omega.size
    st = modal_statics(modal_model(CASE, fe80, modes, damping=[0.01] * n))
    ref80 = fe_statics(fe80)
    for name in ("tip_compliance", "sensor_v_per_mm", "tip_per_volt"):
        # dense eigh resolves lambda_1 only to ~eps * lambda_max/lambda_1 ~ 1e-7 (measured 3e-8): float level.
        assert getattr(st, name) == pytest.approx(getattr(ref80, name), rel=SOLVE_RTOL), name


# --------------------------------------------------------------------------- the two electrode models

def test_electrode_models_per_element_condensation_is_stiffer_and_hardly_changes_the_voltage():
    """K_avg - K_eq = sum_e g_e g_e^T / C_e - G G^T / C = sum_e C_e (c_e - c)(c_e - c)^T with c_e = g_e/C_e and
    c = G/C, which is positive semi-definite (Cauchy-Schwarz): per-element condensation is the stiffer model.
    Courant-Fischer then bounds each eigenvalue: 0 <= lambda_avg,i - lambda_eq,i <= lambda_max(Phi_i^T dK Phi_i),
    Phi_i the first i mass-normalised equipotential modes.  The sensing rows are identical (equal elements), so
    the static voltages differ only through dK: dV = c^T K_avg^-1 dK q_eq, and Cauchy-Schwarz with dK <= K_avg
    gives |dV| <= sqrt(c^T K_avg^-1 c) sqrt(q_eq^T dK q_eq): the sensor's own flexibility times the electric
    energy the per-element model stores in the potential differences between its element electrodes."""
    fe_a = assemble(with_electrode(CASE, "element-average"))
    fe_e = assemble(with_electrode(CASE, "equipotential"))
    dK = (fe_a.K - fe_e.K).tocsc()
    # dK is the sum of C_e (c_e - c)(c_e - c)^T on the sensor's DoFs.
    sup = np.unique(dK.nonzero()[0])
    ev = np.linalg.eigvalsh(dK[sup][:, sup].toarray())
    assert ev.min() >= -1e-12 * ev.max()
    c_a, c_e = fe_a.electrode("sensor").c, fe_e.electrode("sensor").c
    assert np.allclose(c_a, c_e, rtol=1e-13, atol=1e-13 * np.abs(c_e).max())

    r = 6
    m_a, m_e = flexural_modes(fe_a, r), flexural_modes(fe_e, r)
    lam_a, lam_e = m_a.omega ** 2, m_e.omega ** 2
    for i in range(1, r + 1):
        P = m_e.shapes[:, :i]
        bound = np.linalg.eigvalsh(P.T @ (dK @ P)).max()
        # eigsh relative accuracy ~1e-12 of lambda: that much slack on both sides.
        assert -1e-10 * lam_e[i - 1] <= lam_a[i - 1] - lam_e[i - 1] <= bound + 1e-10 * lam_e[i - 1]
    rel_f = m_a.frequencies_hz / m_e.frequencies_hz - 1.0
    assert np.all(rel_f >= -1e-10) and np.all(rel_f[:4] < 1e-3)  # "a fraction of a percent" (model.md)

    s_a, s_e = fe_statics(fe_a), fe_statics(fe_e)
    assert s_a.tip_compliance <= s_e.tip_compliance  # stiffer
    e = fe_a.force_vector()
    lu_a = spla.splu(fe_a.K.tocsc())
    q_e = spla.splu(fe_e.K.tocsc()).solve(e)
    V_a, V_e = c_a @ lu_a.solve(e), c_e @ q_e
    y = lu_a.solve(c_a)  # the displacement under a unit 'sensor load' (adjoint field of the voltage)
    loose = np.sqrt(c_a @ y) * np.sqrt(q_e @ (dK @ q_e))
    tight = np.sqrt(y @ (dK @ y)) * np.sqrt(q_e @ (dK @ q_e))  # Cauchy-Schwarz in the dK semi-inner product
    assert abs(V_a - V_e) <= tight * (1 + SOLVE_RTOL) and tight <= loose * (1 + SOLVE_RTOL)
    assert loose < 2e-2 * abs(V_e) and tight < 1e-3 * abs(V_e)  # so the voltage per newton is the same to 0.1 %
    assert s_a.sensor_v_per_mm == pytest.approx(s_e.sensor_v_per_mm, rel=1e-3)
