"""Controller designs of smartbeam.control.designs on the built-in case: Riccati equations, gains, stability, LQG
separation and the small-gain damping of CGVF against first-order perturbation theory."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment

from smartbeam.control import designs as D
from smartbeam.control.closedloop import LinearLoop, linear_loop, open_loop
from smartbeam.model.build import build
from smartbeam.studies.study import design_scenario, loops_of
from smartbeam.control.studyconfig import SCENARIOS, study_config

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def model():
    bm = build()
    cfg = study_config(bm.case)
    ctrls = {sc: design_scenario(bm.ss, cfg.designs[sc], cfg) for sc in SCENARIOS}
    return bm, cfg, ctrls


def _fro(a):
    return float(np.linalg.norm(a))


# ---------------------------------------------------------------------------------------------------------------
# LQR: continuous algebraic Riccati equation and K = R^-1 B^T P
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("name", ["LQR-y", "LQR-x"])
def test_lqr_gain_solves_the_riccati_equation(model, scenario, name):
    bm, cfg, ctrls = model
    ss = bm.ss
    c = ctrls[scenario][name]
    A, B = ss.A, ss.B_phi
    P, Q, R = c.weights["P"], c.weights["Q"], c.weights["R"]
    # The Q stored is the one the paper's weighting defines (Eq. 16: C^T Qy C; after Eq. 18: scale*diag(w_i^2)),
    # rebuilt here from the case's parameters, so the test also catches a design fed the wrong Q.
    par = cfg.designs[scenario][name]
    if name == "LQR-y":
        Q_expected = ss.C.T @ np.diag(par["qy"]) @ ss.C
    else:
        d = np.zeros(ss.n_states)
        for i in par["modes"]:
            d[i - 1] = par["scale"] * ss.omega[i - 1] ** 2
        Q_expected = np.diag(d)
    # Q is built by a couple of products of the same numbers: equal to a few ulps of its largest entry.
    np.testing.assert_allclose(Q, Q_expected, rtol=0, atol=16 * EPS * np.abs(Q_expected).max())
    assert R == par["R"]

    residual = A.T @ P + P @ A - P @ B @ B.T @ P / R + Q
    terms = 2 * _fro(A.T @ P) + _fro(P @ B @ B.T @ P / R) + _fro(Q)
    rel = _fro(residual) / _fro(Q)
    # A backward-stable Schur solver leaves a residual of order n*eps times the size of the terms that cancel;
    # 1e3 n eps allows for the conditioning of this P (||terms|| / ||Q|| reaches ~1e4 for the output weighting,
    # whose Q = C^T C is scaled by the sensor's 1e5-1e6 V/m modal gains).
    assert _fro(residual) <= 1e3 * ss.n_states * EPS * terms
    # ... and relative to ||Q|| (the brief's measure), which with terms/||Q|| <= 1e4 bounds it by ~2e-8.
    assert rel < 1e-7
    # P is the stabilising solution: symmetric positive semi-definite, both up to the rounding of the Schur
    # solver (bounded like the residual: 1e3 n eps of ||P||).
    np.testing.assert_allclose(P, P.T, rtol=0, atol=1e3 * EPS * _fro(P))
    assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() >= -1e3 * ss.n_states * EPS * _fro(P)
    # K = R^-1 B^T P: one product of the same P, rounding of an n-term inner sum: 8 n eps of |K|.
    K = B.T @ P / R
    np.testing.assert_allclose(c.K, K, rtol=0, atol=8 * ss.n_states * EPS * np.abs(K).max())
    # The loop u = -K x is the controller's: D_c = -K on the full state.
    np.testing.assert_array_equal(c.D_c, -c.K)
    assert np.all(np.linalg.eigvals(A - B @ c.K).real < 0)


# ---------------------------------------------------------------------------------------------------------------
# Kalman-Bucy: filter Riccati equation (Eq. 27 at steady state) and L = M C_m^T V^-1
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("name", ["LQG-y", "LQG-x"])
def test_kalman_gain_solves_the_filter_riccati_equation(model, scenario, name):
    bm, cfg, ctrls = model
    ss = bm.ss
    c = ctrls[scenario][name]
    A, Cm = ss.A, ss.C[0:1]
    M, V, q = c.weights["M"], c.weights["V"], c.weights["q"]
    assert q == cfg.plant_noise and V == cfg.sensor_noise
    W = q * ss.B_u @ ss.B_u.T          # B_w E[w w^T] B_w^T with B_w = B_u (the tip force)
    np.testing.assert_allclose(c.weights["W"], W, rtol=0, atol=4 * EPS * np.abs(W).max())
    # Eq. (27) at steady state: A M + M A^T - M C^T V^-1 C M + B_w W B_w^T = 0.
    residual = A @ M + M @ A.T - M @ Cm.T @ Cm @ M / V + W
    terms = 2 * _fro(A @ M) + _fro(M @ Cm.T @ Cm @ M / V) + _fro(W)
    # Same backward-stability argument as for the LQR (terms / ||W|| is ~3 here).
    assert _fro(residual) <= 1e3 * ss.n_states * EPS * terms
    assert _fro(residual) / _fro(W) < 1e-9
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e3 * EPS * _fro(M))
    assert np.linalg.eigvalsh(0.5 * (M + M.T)).min() >= -1e3 * ss.n_states * EPS * _fro(M)
    L = M @ Cm.T / V   # one product of the same M: 8 n eps of |L|, as for K
    np.testing.assert_allclose(c.L, L, rtol=0, atol=8 * ss.n_states * EPS * np.abs(L).max())
    assert np.all(np.linalg.eigvals(A - c.L @ Cm).real < 0)
    # The LQG reuses its LQR's gain (Eq. 28).
    np.testing.assert_array_equal(c.K, ctrls[scenario]["LQR" + name[3:]].K)


# ---------------------------------------------------------------------------------------------------------------
# Stability of every designed loop
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_designed_linear_loop_is_stable(model, scenario):
    bm, cfg, ctrls = model
    loops = loops_of(bm.ss, ctrls[scenario], cfg)
    assert set(loops) == {"open", "CGVF", "CAVF", "LQR-y", "LQG-y", "LQR-x", "LQG-x"}
    for name, loop in loops.items():
        if not isinstance(loop, LinearLoop):
            # CAVF's sign law is not linear; its linear part (the plant with no feedback) is the open loop.
            assert name == "CAVF"
            assert np.all(np.linalg.eigvals(loop.A).real < 0)
            continue
        lam = loop.eigenvalues()
        assert lam.size == loop.A.shape[0]
        assert np.all(lam.real < 0), f"{scenario} {name}: unstable poles {lam[lam.real >= 0]}"


def test_collocated_velocity_feedback_damps_every_mode(model):
    """The sign convention s: u = -s G phi_s' adds damping to every mode of the collocated pair (not just mode 1),
    at the study's gain as well as at a large one (velocity feedback on a collocated pair is stable for G > 0)."""
    bm, cfg, _ = model
    ss = bm.ss
    for G in (cfg.designs["initial"]["CGVF"]["gain"], 10.0):
        lam = linear_loop(ss, D.cgvf(ss, G)).eigenvalues()
        assert np.all(lam.real < 0)
    # Flipping the sign of the feedback destabilises mode 1 for any gain: the convention is not arbitrary.
    s = D.actuation_sign(ss)
    A_wrong = ss.A + ss.B_phi @ np.array([[0.0, +s * 0.4]]) @ ss.C
    assert np.max(np.linalg.eigvals(A_wrong).real) > 0


# ---------------------------------------------------------------------------------------------------------------
# LQG separation
# ---------------------------------------------------------------------------------------------------------------
def _match(a, b):
    """Pair the eigenvalues of a with those of b (minimum total distance)."""
    cost = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(cost)
    return a[i], b[j]


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("name", ["LQG-y", "LQG-x"])
def test_lqg_closed_loop_poles_are_regulator_and_estimator_poles(model, scenario, name):
    bm, _, ctrls = model
    ss = bm.ss
    c = ctrls[scenario][name]
    loop = linear_loop(ss, c)
    n = ss.n_states
    assert loop.A.shape == (2 * n, 2 * n)
    lam = loop.eigenvalues()
    expected = np.concatenate([np.linalg.eigvals(ss.A - ss.B_phi @ c.K), np.linalg.eigvals(ss.A - c.L @ ss.C[0:1])])
    a, b = _match(lam, expected)
    # Eigenvalue error ~ eps ||A_cl|| times each eigenvalue's condition number 1/|w^H v| (left/right vectors);
    # the loop matrix is non-normal (||A_cl|| ~ 1e7, condition numbers ~ 1e3), so the bound is computed, not
    # guessed, with a factor 100 for the two separate eigen-solves.
    w, vl, vr = sla.eig(loop.A, left=True, right=True)
    kappa = 1.0 / np.abs(np.sum(vl.conj() * vr, axis=0))
    tol = 100 * EPS * np.linalg.norm(loop.A, 2) * kappa.max()
    assert tol < 1e-3 * np.abs(lam).min()  # the bound is still meaningful against the poles themselves
    np.testing.assert_allclose(a, b, rtol=0, atol=tol)


# ---------------------------------------------------------------------------------------------------------------
# CGVF at a small gain: first-order perturbation theory
# ---------------------------------------------------------------------------------------------------------------
def _mode_damping(lam, omega):
    """Damping ratio -Re/|lambda| of the upper-half-plane pole nearest each open-loop frequency."""
    up = lam[lam.imag > 0]
    out = []
    for w in omega:
        l = up[np.argmin(np.abs(np.abs(up) - w))]
        out.append(-l.real / abs(l))
    return np.array(out)


@pytest.mark.parametrize("G", [1e-3, 1e-4])
def test_small_gain_cgvf_adds_the_first_order_damping(model, G):
    """Derivation (conventions of statespace.py and designs.py): mode i obeys
    eta_i'' + 2 zeta_i omega_i eta_i' + omega_i^2 eta_i = -b_i u + f_i F, with b = mm.b_act (B_phi = [0; -b]).
    CGVF: u = -s G phi_s' = -s G sum_j c_j eta_j'.  The diagonal term moves -b_i u = s G b_i c_i eta_i' + ... to the
    left as a damping coefficient 2 zeta_i omega_i - s G c_i b_i, so to first order in G

        d(zeta_i) = -s G c_i b_i / (2 omega_i)  =  s G c_i beta_i / (2 omega_i)   with beta_i = B_phi[r+i] = -b_i.

    (With b read as the entry of B_phi, this is the brief's s G c_i b_i / (2 omega_i).)  For a single mode the
    damping change is exact (|lambda| stays omega_i); the couplings j != i enter at second order in G."""
    bm, _, _ = model
    ss, mm = bm.ss, bm.modal
    r = mm.n_modes
    s = D.actuation_sign(ss)
    c, b = mm.c_sens, mm.b_act
    beta = ss.B_phi[r:, 0]
    np.testing.assert_array_equal(beta, -b)
    np.testing.assert_array_equal(ss.C[1, r:], c)
    dz_first = -s * G * c * b / (2 * ss.omega)
    assert np.all(dz_first > 0)  # the collocated pair: every mode gains damping

    lam = linear_loop(ss, D.cgvf(ss, G)).eigenvalues()
    lam0 = open_loop(ss).eigenvalues()
    dz = _mode_damping(lam, ss.omega) - _mode_damping(lam0, ss.omega)

    # Tolerance: the size of the second-order eigenvalue shift, computed from the perturbation dA = -s G B_phi C_v
    # in the open loop's eigenbasis (E = V^-1 dA V): |d2 lambda_k| = |sum_{l != k} E_kl E_lk / (lambda_k - lambda_l)|.
    # A second-order shift of lambda_k moves zeta_k = -Re/|lambda| by at most 2 |d2 lambda_k| / |lambda_k|
    # (real part, plus zeta_k times the change of |lambda_k|, zeta_k < 1).  Plus the float floor of eigenvalues
    # of a matrix of norm ~omega_4^2: 100 eps ||A|| / omega_k.
    w0, V = np.linalg.eig(ss.A)
    E = np.linalg.solve(V, (-s * G * ss.B_phi @ ss.C[1:2]) @ V)
    tol = []
    for w in ss.omega:
        k = int(np.argmin(np.where(w0.imag > 0, np.abs(np.abs(w0) - w), np.inf)))
        d2 = sum(E[k, l] * E[l, k] / (w0[k] - w0[l]) for l in range(w0.size) if l != k)
        tol.append(2 * abs(d2) / abs(w0[k]) + 100 * EPS * np.linalg.norm(ss.A, 2) / abs(w0[k]))
    tol = np.array(tol)
    # The bound is small against the effect: the test can tell a wrong factor or sign (<= 2 % of d(zeta)).
    assert np.all(tol < 0.02 * dz_first)
    np.testing.assert_array_less(np.abs(dz - dz_first), tol)
