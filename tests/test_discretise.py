"""Discretisation at a fixed rate (smartbeam.pipeline) and the Python reference loop (smartbeam.discrete.reference).

Tolerances, each with its reason:
* Riccati residuals 1e-12 (relative to the solution's norm): the doubling algorithm converges to rounding
  (about 1e-16 here); 1e-12 leaves four orders for other BLAS/LAPACK builds.
* Van Loan against quadrature 1e-9: 30-point Gauss-Legendre is exact to rounding for these smooth integrands
  (|A| T of order 1); the matrix exponential is exact to rounding.
* Reference loop against the closed-loop matrix 1e-12 of the peak: the same arithmetic in another order; the
  lightly damped loop amplifies rounding by at most its conditioning over the run (a few hundred).
* Convergence with the rate: the error must fall by at least a quarter per doubling of the rate (first order,
  the zero-order hold's half-sample delay, would halve it) and be below a stated bound at 20 kHz.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sla

from smartbeam.control.closedloop import linear_loop
from smartbeam.control.designs import actuation_sign
from smartbeam.discrete.reference import (FAULT_INPUT_OUT_OF_RANGE, FAULT_NON_FINITE_INPUT, FAULT_NON_FINITE_STATE,
    ReferenceController, run_loop, run_scenario)
from smartbeam.control.simulate import simulate_linear, zoh
from smartbeam.studies.study import design_scenario, initial_field
from smartbeam.analysis.loops import closed_loop
from smartbeam.discrete.contract import Options
from smartbeam.discrete.plants import design_matrices, discrete_plant
from smartbeam.discrete.riccati import dlqr, kalman_residual, lqr_residual, map_cost, map_noise
from smartbeam.errors import OptionError, StabilityError
from smartbeam.ids import LAW_SIGN
from smartbeam.pipeline import discretise, enforce

UNREACHED_V = 1e300   # a voltage limit no record here reaches: the loop unsaturated (the limit must be finite)
LINEAR_IDS = ("lqg_x_initial", "lqg_x_white_noise", "lqg_y_initial", "lqg_y_white_noise", "cgvf_initial",
              "cgvf_white_noise")


@pytest.fixture(scope="module")
def dset(model):
    """The paper's designs discretised (this file tests the discretisation; the shipped robust designs and the
    margins are tested in test_margins.py and test_robust.py)."""
    bm, cfg = model
    return discretise(bm, cfg, Options(designs="paper"))


# ---------------------------------------------------------------------------------------------- plants and maps

def test_design_plant_is_the_exact_zoh_of_the_state_space(model, dset):
    bm, _ = model
    Phi, Gam_u, Gam_F, C = design_matrices(dset.design)
    Ad, Bd = zoh(bm.ss.A, bm.ss.B, 1e-4)
    # Two exact ZOHs (per 2x2 block vs. the whole 8x8): equal to rounding of expm.
    assert np.allclose(Phi, Ad, rtol=0, atol=1e-12 * np.abs(Ad).max())
    assert np.allclose(np.hstack([Gam_u, Gam_F]), Bd, rtol=1e-10, atol=1e-14 * np.abs(Bd).max())
    assert np.array_equal(C[0], bm.ss.C[0]) and np.array_equal(C[1], bm.ss.C_tip[0])


def test_truth_plant_contains_the_design_modes_bit_for_bit(model, dset):
    bm, _ = model
    tr, de = dset.truth, dset.design
    assert tr.freq_hz.max() <= 5000.0 and tr.n_modes > de.n_modes
    idx = np.flatnonzero(tr.design_index >= 0)
    assert list(tr.design_index[idx]) == list(range(de.n_modes))
    assert np.array_equal(tr.blocks_A[idx], de.blocks_A) and np.array_equal(tr.blocks_B[idx], de.blocks_B)
    assert np.array_equal(tr.C[:, np.sort(np.concatenate([2 * idx, 2 * idx + 1]))], de.C)
    assert np.array_equal(tr.zeta[idx], bm.modal.zeta)
    others = tr.design_index < 0
    assert np.all(tr.zeta[others] == bm.case.residual_damping)
    # The first extensional mode of the asymmetric pair (about 3.2 kHz) is in the truth plant.
    ext = [f for f, k in zip(tr.freq_hz, tr.kinds) if k != "flexural"]
    assert len(ext) >= 1 and 3000.0 < ext[0] < 3500.0
    # The initial field on the design modes is the study's projection, exactly.
    assert np.array_equal(dset.x0_truth[2 * idx], dset.x0_design[0::2])
    assert dset.initial_tip_m == pytest.approx(1.5e-3, rel=1e-3)      # truncation of the static shape


def _quad(f, T, n=30):
    """Gauss-Legendre with n nodes: exact to rounding for these integrands (entire, |A| T of order 1)."""
    x, w = np.polynomial.legendre.leggauss(n)
    return sum(wi * f(0.5 * T * (xi + 1.0)) for xi, wi in zip(x, w)) * 0.5 * T


def test_van_loan_maps_against_quadrature():
    A = np.array([[0.0, 1.0], [-400.0, -2.0]])
    B = np.array([[0.0], [3.0]])
    Q = np.diag([5.0, 0.2])
    R = np.array([[0.7]])
    N = np.array([[0.1], [-0.05]])
    T = 0.05
    Qd, Rd, Nd = map_cost(A, B, Q, R, T, N)
    F = np.block([[A, B], [np.zeros((1, 3))]])
    W = np.block([[Q, N], [N.T, R]])
    ref = _quad(lambda t: sla.expm(F.T * t) @ W @ sla.expm(F * t), T)
    got = np.block([[Qd, Nd], [Nd.T, Rd]])
    assert np.allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    Wc = B @ B.T * 0.3
    ref = _quad(lambda t: sla.expm(A * t) @ Wc @ sla.expm(A.T * t), T)
    assert np.allclose(map_noise(A, Wc, T), ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


# ------------------------------------------------------------------------------------------------ LQG (lqrd/kalmd)

@pytest.mark.parametrize("cid", ["lqg_x_initial", "lqg_x_white_noise", "lqg_y_initial", "lqg_y_white_noise"])
def test_discrete_riccati_residuals_and_stabilising(dset, cid):
    c = dset.controllers[cid]
    i = c.info
    assert i["lqr_residual"] < 1e-12 and i["kalman_residual"] < 1e-12
    Phi, Gam, _, Cd = design_matrices(dset.design)
    Cm = Cd[0:1]
    # Recompute the residuals from the stored matrices (not trusting the stored numbers).
    assert lqr_residual(Phi, Gam, i["Qd"], i["Rd"], i["Nd"], i["X"]) < 1e-12
    assert kalman_residual(Phi, Cm, i["Wd"], i["Vd"], i["Pp"]) < 1e-12
    # The stabilising solutions: regulator and estimator poles inside the unit circle; X, Pp positive definite.
    assert np.abs(np.linalg.eigvals(Phi - Gam @ i["K"])).max() < 1.0
    assert np.abs(np.linalg.eigvals(Phi @ (np.eye(8) - i["M"] @ Cm))).max() < 1.0
    assert np.linalg.eigvalsh(i["Pp"]).min() > 0
    assert np.linalg.eigvalsh(i["X"]).min() > -1e-12 * np.abs(i["X"]).max()   # semidefinite (Q is singular)
    # Current form of the contract: F = I - M C, G = M, H = -K, J = 0, P = Phi, Q = Gamma, S = 0.
    assert np.array_equal(c.F, np.eye(8) - i["M"] @ Cm) and np.array_equal(c.H, -i["K"][0])
    assert np.array_equal(c.P, Phi) and not c.S.any() and c.J[0] == 0.0


def test_dare_agrees_with_scipy_where_scipy_solves(model, dset):
    """The doubling solver against scipy's QZ-based solver on a problem scipy handles (LQR-x at 10 kHz)."""
    i = dset.controllers["lqg_x_initial"].info
    Phi, Gam, _, _ = design_matrices(dset.design)
    X = sla.solve_discrete_are(Phi, Gam, i["Qd"], i["Rd"], s=i["Nd"])
    # scipy's own residual here is about 1e-15..1e-13 (it fails outright for some roundings of this problem).
    assert np.linalg.norm(X - i["X"]) <= 1e-9 * np.linalg.norm(X)


def test_lqrd_gain_converges_to_the_continuous_gain(model):
    """As the sample shrinks, the discrete equivalent's gain tends to the continuous LQR's (first order in T)."""
    bm, cfg = model
    c = design_scenario(bm.ss, cfg.designs["initial"], cfg)["LQR-x"]
    errs = []
    for rate in (1e3, 1e4, 1e5):
        pl = discrete_plant(bm.modal, rate, "design")
        Phi, Gam, _, _ = design_matrices(pl)
        Qd, Rd, Nd = map_cost(bm.ss.A, bm.ss.B_phi, c.weights["Q"], np.array([[c.weights["R"]]]), 1 / rate)
        K, _ = dlqr(Phi, Gam, Qd, Rd, Nd, pl.omega)
        errs.append(np.abs(K - c.K).max() / np.abs(c.K).max())
    # First order: a factor 10 per decade (observed 0.243, 0.0244, 0.00245); ask for 5.
    assert errs[1] < errs[0] / 5 and errs[2] < errs[1] / 5 and errs[2] < 5e-3


# ---------------------------------------------------------------------------------------- stability and verdicts

def test_every_discrete_loop_is_stable_with_the_design_plant(dset):
    for cid, (d, _) in dset.checks.items():
        assert d.stable, d.verdict()
        assert d.max_radius < 1.0


def test_paper_designs_are_unstable_on_the_corrected_truth_plant(dset):
    """The paper's designs discretised at 10 kHz, on the truth plant with the static correction (robustness.md
    section 2-3): both LQG designs lose stability through a slow real pole by mode 1 (their positive
    low-frequency gain against the full static coupling); CGVF on the differentiated sensor diverges at the
    Nyquist frequency by the highest truth mode; CAVF's linear parts are stable.  The continuous designs on the
    continuous corrected truth plant are unstable too: it is the designs, not the sampling."""
    ch = {cid: t for cid, (_, t) in dset.checks.items()}
    for cid in ("lqg_x_initial", "lqg_x_white_noise", "lqg_y_initial", "lqg_y_white_noise"):
        w = ch[cid].unstable[0]
        assert not ch[cid].stable and 1.0 < w.radius < 1.05 and abs(w.pole.imag) < 1e-9, ch[cid].verdict()
        assert "truth mode 1 (11.64 Hz" in w.nearest
        assert dset.continuous_truth[cid] > 0
    for cid in ("cgvf_initial", "cgvf_white_noise"):
        w = ch[cid].unstable[0]
        assert not ch[cid].stable and w.radius > 10 and "truth mode 14 (4557.27 Hz" in w.nearest
        assert dset.continuous_truth[cid] > 0
    for cid in ("cavf_initial", "cavf_white_noise"):
        assert ch[cid].stable and "linear parts" in ch[cid].what
    assert "radius" in ch["cgvf_initial"].verdict() and "UNSTABLE" in ch["cgvf_initial"].verdict()
    for cid, g in dset.gates.items():
        assert g.passed == cid.startswith("cavf")


def test_an_unstable_design_is_named(model):
    """At 2 kHz (Nyquist 1 kHz) CGVF's differentiator and the hold lose too much phase at mode 4."""
    bm, cfg = model
    ds = discretise(bm, cfg, Options(rate_hz=2000.0, truth_cutoff_hz=1000.0, designs="paper"),
                       ids=("cgvf_initial",))
    d = ds.checks["cgvf_initial"][0]
    assert not d.stable and "design mode 4 (372.72 Hz" in d.unstable[0].nearest
    with pytest.raises(StabilityError, match=r"(?s)design plant.*radius 1\.3.*design mode 4 \(372\.72 Hz"):
        enforce(ds, override_gate=True)


# --------------------------------------------------------------------------------------- convergence with rate

def _lyap_std(A, B, C, hold, var):
    """Stationary output std of x+ = A x + B F (F held over ``hold`` steps), averaged over the hold."""
    n = A.shape[0]
    Pm, Gm = np.eye(n), np.zeros((n, 1))
    for _ in range(hold):
        Pm, Gm = A @ Pm, A @ Gm + B
    X = sla.solve_discrete_lyapunov(Pm, var * Gm @ Gm.T, method="bilinear")
    Y, Pj, Gj = 0.0, np.eye(n), np.zeros((n, 1))
    for _ in range(hold):
        Y = Y + C @ (Pj @ X @ Pj.T + var * Gj @ Gj.T) @ C.T
        Pj, Gj = A @ Pj, A @ Gj + B
    return np.sqrt(np.diag(Y / hold))


def _errors(model, rate, cid, predictor=False):
    """(initial-field tip error, white-noise tip-std error) of the discrete loop against the continuous design,
    on the design plant, unsaturated, relative to the continuous response's peak / std."""
    bm, cfg = model
    opts = Options(rate_hz=rate, truth_cutoff_hz=min(5000.0, rate / 2), predictor=predictor, designs="paper")
    ds = discretise(bm, cfg, opts, ids=(cid,))
    dc = ds.controllers[cid]
    cont = design_scenario(bm.ss, cfg.designs[dc.scenario], cfg)[dc.name]
    loop = linear_loop(bm.ss, cont)
    n, ts, hold = int(0.5 * rate), 1.0 / rate, int(round(cfg.noise_hold * rate))
    A, B, C = closed_loop(ds.design, dc)
    z0 = np.zeros(dc.nz)
    if dc.name == "CGVF":
        # The differentiator's state at rest for the released field (w = y): the continuous CGVF starts with
        # u = 0 (zero velocity); the firmware's reset (w = 0) adds a start-up kick (the 5 V of the released
        # field as a step into the differentiator: about 8 % of the tip response, at every rate).
        z0[:] = ds.design.C[0] @ ds.x0_design
    x = np.concatenate([ds.x0_design, z0])
    tip = np.empty(n)
    for k in range(n):
        tip[k] = C[0] @ x
        x = A @ x
    x0s = np.concatenate([ds.x0_design[0::2], ds.x0_design[1::2], np.zeros(loop.A.shape[0] - 8)])
    ref = simulate_linear(loop, ts, n, x0=x0s).tip[0]
    e_tip = np.abs(tip - ref).max() / np.abs(ref).max()
    s_d = _lyap_std(A, B, C[0:1], hold, cfg.noise_variance)[0]
    Ac, Bc = zoh(loop.A, loop.B_F, ts)
    s_c = _lyap_std(Ac, Bc, loop.C_out[0:1], hold, cfg.noise_variance)[0]
    return e_tip, abs(s_d - s_c) / s_c


@pytest.mark.parametrize("cid, rates, bound", [
    ("lqg_x_initial", (2000, 5000, 10000, 20000), 1e-3),
    ("lqg_y_white_noise", (2000, 5000, 10000, 20000), 2e-3),
    # CGVF is unstable with the design plant at 2 kHz (test_an_unstable_design_is_named); its differentiator
    # corner follows the rate (rate/5), so the discrete loop tends to the ideal-derivative CGVF.
    ("cgvf_white_noise", (5000, 10000, 20000), 1e-2),
])
def test_discrete_loops_converge_to_the_continuous_ones(model, cid, rates, bound):
    errs = [_errors(model, r, cid) for r in rates]
    for (a_tip, a_std), (b_tip, b_std) in zip(errs, errs[1:]):
        # Each step at least doubles the rate: the error must fall by a quarter at least (observed: by 0.4-0.7
        # per doubling for the tip, 0.25-0.5 for the std).
        assert b_tip < 0.75 * a_tip or b_tip < 1e-3 * bound
        assert b_std < 0.75 * a_std or b_std < 1e-3 * bound
    # Observed at 20 kHz: LQG-x 2.6e-4 (tip) / 7.4e-7 (std), LQG-y 7.0e-4 / 1.3e-4, CGVF 1.2e-3 / 9.0e-4.
    e_tip, e_std = errs[-1]
    assert e_tip < bound and e_std < bound


def test_current_and_predictor_forms_both_stable_and_close(model):
    bm, cfg = model
    cur = discretise(bm, cfg, Options(designs="paper"), ids=("lqg_x_initial", "lqg_y_initial"))
    pre = discretise(bm, cfg, Options(predictor=True, designs="paper"), ids=("lqg_x_initial", "lqg_y_initial"))
    for cid in ("lqg_x_initial", "lqg_y_initial"):
        c, p = cur.controllers[cid], pre.controllers[cid]
        assert cur.checks[cid][0].stable and pre.checks[cid][0].stable
        # Separation: the same closed-loop poles on the design plant (regulator + estimator error).
        assert pre.checks[cid][0].max_radius == pytest.approx(cur.checks[cid][0].max_radius, abs=1e-9)
        assert np.array_equal(p.F, np.eye(8)) and not p.G.any() and np.array_equal(p.S, p.info["Lp"][:, 0])
        # The initial-field tip, unsaturated, on the design plant: the predictor's extra sample of delay
        # moves it by well under 2 % of the peak (observed 0.6 % for LQG-y, 0.05 % for LQG-x).
        tips = []
        for ds, ctrl in ((cur, c), (pre, p)):
            # unsaturated: a finite limit the record never reaches (an infinite one is refused, as by the firmware)
            r = run_loop(ds.design, replace(ctrl, u_max_v=UNREACHED_V), 5000, x0=ds.x0_design)
            tips.append(r.tip)
        assert np.abs(tips[0] - tips[1]).max() < 0.02 * np.abs(tips[0]).max()


# ------------------------------------------------------------------------------- CGVF and CAVF discretisations

def test_cgvf_differentiator_phase_loss_as_reported(dset):
    c = dset.controllers["cgvf_initial"]
    ts = c.ts_s
    f = dset.design.freq_hz
    zz = np.exp(1j * 2 * np.pi * f * ts)
    # The controller's response from y to u (F = I, G = 0: u = H z + J y, z+ = P z + S y).
    Hz = c.H[0] * c.S[0] / (zz - c.P[0, 0]) + c.J[0]
    s = c.info["sign"]
    D = Hz / (-s * c.info["gain"])                # the differentiator alone
    loss = 90.0 - np.degrees(np.angle(D))
    assert np.allclose(loss, c.info["phase_loss_deg"], atol=1e-9)
    assert np.allclose(np.abs(D) / (2 * np.pi * f), c.info["gain_ratio"], rtol=1e-9)
    assert c.info["corner_hz"] == 2000.0 and loss[-1] < 11.0          # 10.6 deg at mode 4 (372.7 Hz)


def test_cavf_discrete_form(dset, model):
    """The CAVF's discrete form from the case's design (amplitude, window) and the model (the first mode's
    sensor velocity coefficient), not from the built-in case's numbers."""
    bm, cfg = model
    ini, wn = dset.controllers["cavf_initial"], dset.controllers["cavf_white_noise"]
    d_ini, d_wn = cfg.designs["initial"]["CAVF"], cfg.designs["white-noise"]["CAVF"]
    assert ini.law == LAW_SIGN and ini.amplitude_v == d_ini["amplitude"]
    rate = dset.design.rate_hz
    # [on, off) in steps; an open window (off = inf) has no stop (-1).  Built-in case: [0, 0.2) s and [0, inf).
    assert (ini.on_start_step, ini.on_stop_step) == (round(d_ini["on"] * rate), round(d_ini["off"] * rate))
    assert math.isinf(d_wn["off"]) and (wn.on_start_step, wn.on_stop_step) == (round(d_wn["on"] * rate), -1)
    assert ini.info["velocity_source"] == "estimator"
    # v = -s c_1 eta_1'[k|k]: one non-zero entry of H, on eta_1' (the estimator's state is stacked, [eta; eta']:
    # eta_1' is entry r, r the design modes), equal to -s times the sensor's coefficient of eta_1'.
    r = dset.design.n_modes
    assert np.flatnonzero(ini.H).tolist() == [r]
    s = actuation_sign(bm.ss)
    assert ini.H[r] == pytest.approx(-s * bm.ss.C[1, r], rel=1e-12)
    # Same estimator as the LQG designs.
    lq = dset.controllers["lqg_x_initial"]
    assert np.array_equal(ini.F, lq.F) and np.array_equal(ini.P, lq.P) and np.array_equal(ini.Q, lq.Q)


def test_cavf_bandpass_variant_is_a_stable_filter(model):
    bm, cfg = model
    designs = {sc: {**d, "CAVF": {**d["CAVF"], "filter": "bandpass"}} for sc, d in cfg.designs.items()}
    ds = discretise(bm, replace(cfg, designs=designs), Options(), ids=("cavf_initial",))
    c = ds.controllers["cavf_initial"]
    assert c.info["velocity_source"] == "bandpass" and c.nz == 3 and not c.Q.any()
    assert ds.checks["cavf_initial"][0].stable and np.abs(c.own_poles()).max() < 1.0


# ------------------------------------------------------------------------------------------- reference loop

def test_reference_loop_equals_the_closed_loop_matrix_unsaturated(dset):
    """run_loop against margins.closed_loop's matrix, the truth plant's feedthrough on the held input and the
    initial field's held force included.  The paper's designs are unstable on the corrected truth plant: LQG-x
    grows slowly enough (4.8 and 30 1/s) for 0.3 s records; CGVF (radius 60) runs on its design plant."""
    from smartbeam.interop import plant_state

    f0 = dset.initial_force_n
    for cid, plant, x0 in (("lqg_x_initial", dset.truth, dset.x0_truth), ("cgvf_initial", dset.design, dset.x0_design),
                           ("lqg_x_white_noise", dset.truth, dset.x0_truth)):
        c = replace(dset.controllers[cid], u_max_v=UNREACHED_V, y_max_v=math.inf)
        r = run_loop(plant, c, 3000, x0=x0, held_force_n=f0)
        A, _, C = closed_loop(plant, c)
        x = np.concatenate([plant_state(plant, x0, f0), np.zeros(c.nz)])
        x[-c.nz:] = c.z0 * (C[2] @ x)  # the contract's first step: z = Z0 y
        tip, u = np.empty(3000), np.empty(3000)
        for k in range(3000):
            tip[k], u[k] = C[0] @ x, C[1] @ x
            x = A @ x
        assert np.allclose(r.tip, tip, rtol=0, atol=1e-12 * np.abs(tip).max())
        assert np.allclose(r.u, u, rtol=0, atol=1e-12 * np.abs(u).max())


def test_reference_controller_faults_window_and_saturation(dset):
    c = ReferenceController(dset.controllers["cgvf_initial"])
    assert c.step(0.0) == 0.0 and c.k == 1
    u = c.step(1.0)                              # a 1 V step into a 3 kV/V differentiator: saturates
    assert u == -300.0 and c.k == 2
    assert c.step(float("nan")) == 0.0 and c.fault == FAULT_NON_FINITE_INPUT and c.k == 2
    assert c.step(0.1) == 0.0 and c.fault == FAULT_NON_FINITE_INPUT           # latched
    c.reset()
    assert c.fault == 0 and c.k == 0 and not c.z.any()
    assert c.y_max == 500.0                      # 10 x the largest open-loop / reversal voltage, 1-2-5
    assert c.step(1.01 * c.y_max) == 0.0 and c.fault == FAULT_INPUT_OUT_OF_RANGE
    big = replace(dset.controllers["cgvf_initial"], J=np.array([1e308]), H=np.array([1e308]))
    b = ReferenceController(big)
    assert b.step(10.0) == 0.0 and b.fault == FAULT_NON_FINITE_STATE
    # The sign law's window: u = 0 from step STOP on, the state still updating.
    cav = ReferenceController(dset.controllers["cavf_initial"])
    cav.k = 1999
    assert abs(cav.step(1.0)) == 250.0
    z = cav.z.copy()
    assert cav.step(1.0) == 0.0 and not np.array_equal(cav.z, z)


def test_white_noise_force_is_the_contracts(dset):
    from smartbeam.control.noise import held_force, uniforms

    f = held_force(7, 35, dset.noise_hold_steps, dset.noise_std_n)
    u = uniforms(7, 0, 8)
    g = np.sqrt(-2 * np.log(u[0::2])) * np.cos(2 * np.pi * u[1::2])
    assert np.array_equal(f, 0.02 * np.repeat(g, 10)[:35]) and dset.noise_hold_steps == 10
    assert dset.noise_std_n == pytest.approx(0.02, rel=1e-15)


def test_scenario_runs_of_the_reference(dset):
    """The paper's designs on the corrected truth plant: CAVF stays in range and fault-free; CGVF's spillover
    shows as a limit cycle at the voltage limit rather than as divergence, and the saturation watchdog stops it
    (fault 4 when its leaky count reaches SAT_WATCHDOG_STEPS, 0 V from then on)."""
    from smartbeam.discrete.reference import FAULT_SATURATED

    r = run_scenario(dset, "cavf_white_noise", "white-noise", 5000, seed=1)
    assert not r.fault.any() and np.isfinite(r.tip).all()
    assert np.abs(r.sensor).max() < dset.controllers["cavf_white_noise"].y_max_v
    c = dset.controllers["cgvf_initial"]
    r = run_scenario(dset, "cgvf_initial", "initial", 5000)
    assert r.fault.any()
    k = int(np.argmax(r.fault != 0))
    w = c.watchdog_steps
    assert r.fault[k] == FAULT_SATURATED and k >= w - 1 and np.all(r.fault[k:] == FAULT_SATURATED)
    clipped = np.abs(r.u[:k]) == c.u_max_v
    assert clipped.sum() >= w - 1 and clipped[-w:].mean() > 0.5 and not r.u[k:].any()  # (+ the faulting step)


# ------------------------------------------------------------------------------------------------ bad options

@pytest.mark.parametrize("kw, option, text", [
    ({"rate_hz": 0.0}, "--rate", "> 0"),
    ({"rate_hz": -10000.0}, "--rate", "> 0"),
    ({"rate_hz": float("nan")}, "--rate", "finite"),
    ({"truth_cutoff_hz": 6000.0}, "--truth-cutoff", "Nyquist"),
    ({"truth_cutoff_hz": 0.0}, "--truth-cutoff", "> 0"),
    ({"cgvf_corner_hz": 6000.0}, "--cgvf-corner", "rate/2"),
])
def test_bad_options(kw, option, text):
    with pytest.raises(OptionError, match=text) as ei:
        Options(**kw).validate()
    assert ei.value.option == option and isinstance(ei.value, ValueError)


def test_bad_options_needing_the_model(model):
    bm, cfg = model
    with pytest.raises(OptionError, match="highest design mode"):
        discretise(bm, cfg, Options(designs="ladder", truth_cutoff_hz=300.0))
    with pytest.raises(OptionError, match="whole number of steps"):
        discretise(bm, cfg, Options(rate_hz=2500.0, truth_cutoff_hz=1000.0))
    with pytest.raises(OptionError, match="unknown"):
        discretise(bm, cfg, Options(), ids=("lqr_x_initial",))


def test_cgvf_starts_at_rest_on_its_first_sample(model, dset):
    """Z0: the differentiator starts at rest on the first sample, so switching CGVF on under the initial field's
    static deflection commands no derivative kick (a zero state would see the 5 V on the sensor as a step and
    clamp at 300 V), and the discrete loop's voltage follows the continuous study's."""
    c = dset.controllers["cgvf_initial"]
    ref = ReferenceController(c)
    assert all(ref.step(3.7) == 0.0 for _ in range(50))  # a constant input: no derivative, ever
    r = run_scenario(dset, "cgvf_initial", "initial", 20000, plant="design")
    assert r.u[0] == 0.0 and abs(r.u[1]) < 0.1 * np.abs(r.u).max()
    # The continuous study's CGVF over the same 2 s: the peak voltages agree within the discretisation's
    # effect at 10 kHz (half a sample of hold and the 2 kHz differentiator corner: a few percent of phase at the
    # first modes, whose motion sets the peak), bounded here by 5 %.
    bm, cfg = model
    ctrl = design_scenario(bm.ss, cfg.designs["initial"], cfg)["CGVF"]
    x0, _, _ = initial_field(bm, cfg)
    cont = simulate_linear(linear_loop(bm.ss, ctrl), 1e-4, 20000, x0=x0)
    peak_c, peak_d = np.abs(cont.voltage[0]).max(), np.abs(r.u).max()
    assert peak_c < 250.0                                 # unsaturated: the comparison means something
    assert abs(peak_d - peak_c) <= 0.05 * peak_c, (peak_d, peak_c)
    # Estimators still start from zero (the paper's x^(0) = 0).
    assert not dset.controllers["lqg_x_initial"].z0.any()
