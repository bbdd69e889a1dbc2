"""The margins of smartbeam.analysis.margins against independent computations (issue 7, items 3 and 7).

Nothing here reuses the module's numerics: the loop is rebuilt from the contract's arrays (the plant's
Ad, Bd, C, D and the controller's F, G, H, J, P, Q, S), its frequency response is checked against
python-control 0.10.2, and every margin is checked twice: against a dense-grid computation of our own (or
python-control's ``disk_margins``) and by closing the loop with the perturbation the margin claims to
tolerate (eigenvalues of the closed-loop matrix), just inside and just outside it.

The loop (sampling order owned by smartbeam.pipeline): y_k = C x_k + D w_{k-1}, w = [u_applied, F],
u_applied_k = u_{k-N}; the return ratio at the actuator input is L = -K P (negative feedback, 1 + L).

Tolerances, each with its reason:
* EPS = 1e-5 (relative) for "stable just inside, unstable just outside" a margin: the margins are refined to
  about 1e-9 or better (crossings to rounding by regula falsi, a peak by local grids and a parabola's vertex,
  at a smooth extremum), and a relative step of 1e-5 moves the critical closed-loop pole off the unit circle
  by 3e-8 or more on these loops, about seven orders above the rounding of the eigenvalues of a 40-state matrix (1e-15 of its norm).  A margin
  wrong by more than 1e-5 of itself fails one side.
* Frequency responses 1e-9 relative to the largest magnitude: two different evaluations of the same rational
  function; near a 0.1 %-damped resonance (zI - A) loses up to log10(1 / (zeta theta)) ~ 5 digits of 16.
* Time simulations 1e-12 of the peak: the same recursion in another arrangement, 60 steps.
* Our own dense grid: z = 1 plus 50 000 log-spaced theta = w T from 1e-7 to pi (3.5e-4 relative spacing,
  at least 10 points per half-power bandwidth of the least damped truth mode, zeta = 0.0041), each extremum
  refined with Brent.

What the literal phase-rotation check of the brief cannot show (kept here as reasoning, checked in a test):
a complex gain f = e^{-j phi} at the break of a real loop is a phase *lag* phi at positive frequencies and a
phase *lead* phi at negative ones (L(e^{-j theta}) = conj L(e^{j theta})), so the rotated loop goes unstable
at the smallest two-sided phase margin, which is not the delay margin's lag at its crossover.  On the ladder
designs the rotated loop is already unstable at phi = 0.99999 * delay_margin * theta_c (pole radius
1.0010 to 1.0043): their smallest two-sided phase margin is a *lead* of 22 to 48 deg at 9 to 11 Hz, while the
delay margin's lag is 115 to 152 deg.  What is checked
instead: with f = e^{-j phi_c}, phi_c = delay_margin * theta_c, the closed loop has a pole on the unit circle
at e^{j theta_c} (the crossover), inside for phi slightly below and outside slightly above; and the
two-sided phase margin, computed independently, is the rotation margin (stable below, unstable above).
"""

from __future__ import annotations

import math
import re

import control
import numpy as np
import pytest
import scipy.optimize as so
from threadpoolctl import threadpool_limits
from smartbeam.analysis.gate import GATE_DAMPING, GATE_MIN_DELAY_SAMPLES, GATE_MIN_DISK_ALPHA
from smartbeam.analysis.loops import (closed_loop, controller_matrices, controller_response, loop_response,
    plant_matrices, plant_response)
from smartbeam.analysis.margins import _refine_max, _roots, loop_margins
from smartbeam.discrete.contract import Options
from smartbeam.ids import LAW_SIGN
from smartbeam.pipeline import discretise

# The python-control references below are its own per-frequency solve, not slycot's (tests/conftest.py says why);
# the module fixtures are expensive: the whole file on one xdist worker (--dist loadgroup), so they are made once.
pytestmark = [pytest.mark.usefixtures("python_control_own_response"), pytest.mark.xdist_group("test_margins")]

LINEAR_IDS = ("lqg_x_initial", "lqg_x_white_noise", "lqg_y_initial", "lqg_y_white_noise", "cgvf_initial",
              "cgvf_white_noise")
SIGN_IDS = ("cavf_initial", "cavf_white_noise")
EPS = 1e-5

# The disk margin's worst frequency of the LQG-y and CGVF loops is z = 1 (theta = 0): alpha(theta) decreases
# monotonically to its DC value (0.306162, 0.303764, 0.458135).  margins.py at 22e7cbf missed it (its grid began
# at pi/6000, 0.833 Hz, and reported 0.306475, 0.304130, 0.458172); main's grid now carries theta = 1e-9.  The
# tests below that caught it (dense grid, disk just inside, disk interval within the gain interval, the gate
# message's frequency) run on these loops unmarked.
DC_WORST = {"lqg_y_initial", "lqg_y_white_noise", "cgvf_initial", "cgvf_white_noise"}


# ---------------------------------------------------------------------------------------------------- fixtures

@pytest.fixture(scope="module", autouse=True)
def _one_blas_thread():
    with threadpool_limits(1):
        yield


@pytest.fixture(scope="module")
def detuned(model):
    """LQG-y (white noise) at a Kalman detune of 2: below the gate."""
    bm, cfg = model
    return discretise(bm, cfg, Options(designs="ladder", kalman_detune=2.0), ids=("lqg_y_white_noise",))


# ------------------------------------------------------------------------------- the loop, rebuilt independently

def plant_ss(plant, N: int = 0):
    """(A, B, C) from the actuator command u to the sensor [V], from the contract's arrays: state
    [x; u_applied_{k-1}; delay line d_1..d_N], u_applied = d_N (u itself for N = 0)."""
    n = plant.nx
    m = n + 1 + N
    A = np.zeros((m, m))
    B = np.zeros((m, 1))
    C = np.zeros((1, m))
    A[:n, :n] = plant.Ad
    C[0, :n] = plant.C[0]
    C[0, n] = plant.D[0, 0]
    if N == 0:
        B[:n, 0] = plant.Bd[:, 0]
        B[n, 0] = 1.0
    else:
        B[n + 1, 0] = 1.0
        for j in range(1, N):
            A[n + 1 + j, n + j] = 1.0
        A[:n, n + N] = plant.Bd[:, 0]
        A[n, n + N] = 1.0
    return A, B, C


def controller_ss(ctrl):
    """(Ak, Bk, Ck, Dk) of the contract's step (GENERATED_HEADERS.md), substituted by hand:
    zc = F z + G y;  u = H zc + J y = (H F) z + (H G + J) y;
    z+ = P zc + Q u + S y = (P F + Q H F) z + (P G + S + Q (H G + J)) y."""
    F, G, H, J = ctrl.F, ctrl.G.reshape(-1, 1), ctrl.H.reshape(1, -1), float(ctrl.J[0])
    P, Q, S = ctrl.P, ctrl.Q.reshape(-1, 1), ctrl.S.reshape(-1, 1)
    Du = H @ G + J
    Cu = H @ F
    return P @ F + Q @ Cu, P @ G + S + Q @ Du, Cu, Du


def contract_run(ctrl, ys):
    """The contract's step literally (linear law, unsaturated, z_0 = 0): u_k for the samples ys."""
    z = np.zeros(ctrl.nz)
    out = []
    for y in ys:
        zc = ctrl.F @ z + ctrl.G * y
        u = float(ctrl.H @ zc + ctrl.J[0] * y)
        z = ctrl.P @ zc + ctrl.Q * u + ctrl.S * y
        out.append(u)
    return np.array(out)


def loop_A(plant, ctrl, f: complex = 1.0, N: int = 0):
    """Closed-loop matrix with the gain f at the actuator input (u_applied = f u before the delay)."""
    Ap, Bp, Cp = plant_ss(plant, N)
    Ak, Bk, Ck, Dk = controller_ss(ctrl)
    bu = f * Bp
    return np.block([[Ap + bu @ Dk @ Cp, bu @ Ck], [Bk @ Cp, Ak]])


def radius(plant, ctrl, f: complex = 1.0, N: int = 0) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(loop_A(plant, ctrl, f, N)))))


def loop_pc(plant, ctrl, N: int = 0):
    """L = -K P as python-control discrete StateSpace objects."""
    T = plant.ts_s
    P = control.ss(*plant_ss(plant, N), np.zeros((1, 1)), T)
    K = control.ss(*controller_ss(ctrl), T)
    return -(K * P)


def loop_fast(plant, ctrl, theta, N: int = 0):
    """L(e^{j theta}) vectorised from the same arrays (per mode 2x2 solve, controller batched solve);
    checked against python-control in test_own_loop_response_matches_python_control."""
    z = np.exp(1j * np.asarray(theta, dtype=float))
    P = np.zeros(z.shape, dtype=complex)
    for i in range(plant.n_modes):
        a, b = plant.blocks_A[i], plant.blocks_B[i][:, 0]
        c = plant.C[0, 2 * i:2 * i + 2]
        det = (z - a[0, 0]) * (z - a[1, 1]) - a[0, 1] * a[1, 0]
        x1 = ((z - a[1, 1]) * b[0] + a[0, 1] * b[1]) / det
        x2 = (a[1, 0] * b[0] + (z - a[0, 0]) * b[1]) / det
        P += c[0] * x1 + c[1] * x2
    P += plant.D[0, 0] / z
    P *= z ** (-N)
    Ak, Bk, Ck, Dk = controller_ss(ctrl)
    n = Ak.shape[0]
    M = z[:, None, None] * np.eye(n)[None] - Ak[None]
    X = np.linalg.solve(M, np.broadcast_to(Bk.astype(complex), (z.size, n, 1)))
    K = (Ck[None] @ X)[:, 0, 0] + Dk[0, 0]
    return -K * P


GRID = np.concatenate([[0.0], np.geomspace(1e-7, math.pi, 50_000)])


def _brent_roots(fun, th, v):
    i = np.flatnonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)
    return np.array([so.brentq(fun, th[j], th[j + 1], xtol=1e-15, rtol=1e-15) for j in i])


def own_margins(plant, ctrl, N: int = 0) -> dict:
    """Disk margin, gain interval, delay margin and two-sided phase margin on GRID, refined."""
    def L(t):
        return loop_fast(plant, ctrl, np.atleast_1d(t), N)

    Lg = L(GRID)
    a = 2.0 * np.abs(1.0 + Lg) / np.abs(1.0 - Lg)
    i = int(np.argmin(a))
    t_a, alpha = GRID[i], a[i]
    if 0 < i < GRID.size - 1:
        r = so.minimize_scalar(lambda t: float((2.0 * np.abs(1 + L(t)) / np.abs(1 - L(t)))[0]),
                               bounds=(GRID[i - 1], GRID[i + 1]), method="bounded", options={"xatol": 1e-14})
        if r.fun < alpha:
            t_a, alpha = float(r.x), float(r.fun)
    Lc = L(t_a)[0]
    psi = float(np.angle((1.0 + Lc) / (1.0 - Lc)))          # f = (1 + a/2 e^{j psi}) / (1 - a/2 e^{j psi}) = -1/L
    # gain interval: the real-axis crossings, with z = 1 and z = -1
    tc = np.concatenate([[0.0, math.pi], _brent_roots(lambda t: L(t)[0].imag, GRID[1:], Lg[1:].imag)])
    ks = -1.0 / L(tc).real
    lo = max([k for k in ks if 0.0 <= k < 1.0], default=0.0)
    hi = min([k for k in ks if k > 1.0], default=math.inf)
    # gain crossovers: delay margin (lag only) and the two-sided phase margin
    tg = _brent_roots(lambda t: abs(L(t)[0]) - 1.0, GRID, np.abs(Lg) - 1.0)
    lag = (np.angle(L(tg)) - math.pi) % (2.0 * math.pi)
    d = lag / tg
    k = int(np.argmin(d)) if tg.size else -1
    pm = float(np.min(np.minimum(lag, 2.0 * math.pi - lag))) if tg.size else math.inf
    return {"alpha": float(alpha), "theta_alpha": float(t_a), "psi": psi, "gain": (lo, hi),
            "delay": float(d[k]) if tg.size else math.inf, "theta_c": float(tg[k]) if tg.size else math.nan,
            "pm": pm}


@pytest.fixture(scope="module")
def truth(ladder):
    return ladder.truth


@pytest.fixture(scope="module")
def reported(ladder):
    return {c: loop_margins(ladder.truth, ladder.controllers[c]) for c in LINEAR_IDS}


@pytest.fixture(scope="module")
def own(ladder):
    return {c: own_margins(ladder.truth, ladder.controllers[c]) for c in LINEAR_IDS}


def disk_point(alpha: float, psi: float) -> complex:
    d = 0.5 * alpha * np.exp(1j * psi)
    return complex((1.0 + d) / (1.0 - d))


def theta_of(m_hz: float, plant) -> float:
    return 2.0 * math.pi * m_hz * plant.ts_s


# ---------------------------------------------------------------------------- the rebuilt loop itself (item 4)

def test_controller_ss_is_the_contract_step(ladder):
    rng = np.random.default_rng(7)
    ys = rng.standard_normal(60)
    for cid in LINEAR_IDS:
        ctrl = ladder.controllers[cid]
        Ak, Bk, Ck, Dk = controller_ss(ctrl)
        z, u = np.zeros((Ak.shape[0], 1)), []
        for y in ys:
            u.append((Ck @ z + Dk * y)[0, 0])
            z = Ak @ z + Bk * y
        ref = contract_run(ctrl, ys)
        assert np.max(np.abs(np.array(u) - ref)) <= 1e-12 * np.max(np.abs(ref)), cid


def test_controller_matrices_and_response_match_python_control(ladder):
    th = np.geomspace(1e-5, math.pi * (1 - 1e-9), 400)
    for cid in LINEAR_IDS:
        ctrl = ladder.controllers[cid]
        K = control.ss(*controller_ss(ctrl), ctrl.ts_s)
        ref = K(np.exp(1j * th))
        ref = np.asarray(ref).reshape(-1)
        got = controller_response(ctrl, th)
        assert np.max(np.abs(got - ref)) <= 1e-9 * np.max(np.abs(ref)), cid
        # and the module's own state-space form is the same map (compared through its impulse response)
        Ak, Bk, Ck, Dk = controller_matrices(ctrl)
        mine = controller_ss(ctrl)
        h_mod = [float(Dk[0, 0])] + [(Ck @ np.linalg.matrix_power(Ak, j) @ Bk)[0, 0] for j in range(20)]
        h_own = [float(mine[3][0, 0])] + [(mine[2] @ np.linalg.matrix_power(mine[0], j) @ mine[1])[0, 0]
                                          for j in range(20)]
        assert np.allclose(h_mod, h_own, rtol=0, atol=1e-12 * np.max(np.abs(h_own))), cid


@pytest.mark.parametrize("N", [0, 1, 3])
def test_plant_matrices_against_a_simulation_of_the_sampling_order(truth, N):
    """y_k = C x_k + D w_{k-1}, w_k = [u_{k-N}, F_k], x_{k+1} = Ad x_k + Bd w_k, from rest (w_{-1} = 0)."""
    assert np.any(truth.D != 0.0)            # the feedthrough is there to be tested
    rng = np.random.default_rng(11 + N)
    steps = 60
    u = rng.standard_normal(steps)
    F = rng.standard_normal(steps)
    x = np.zeros(truth.nx)
    w_prev = np.zeros(2)
    ref = []
    for k in range(steps):
        ref.append(truth.C @ x + truth.D @ w_prev)
        w = np.array([u[k - N] if k >= N else 0.0, F[k]])
        x = truth.Ad @ x + truth.Bd @ w
        w_prev = w
    ref = np.array(ref)
    A, B, C = plant_matrices(truth, N)
    assert A.shape == (truth.nx + 2 + N,) * 2
    s = np.zeros(A.shape[0])
    got = []
    for k in range(steps):
        got.append(C @ s)
        s = A @ s + B @ np.array([u[k], F[k]])
    got = np.array(got)
    for row in range(2):
        assert np.max(np.abs(got[:, row] - ref[:, row])) <= 1e-12 * np.max(np.abs(ref[:, row])), (N, row)


@pytest.mark.parametrize("N", [0, 2])
def test_plant_response_against_python_control(truth, N):
    th = np.concatenate([np.geomspace(1e-5, math.pi * (1 - 1e-9), 300),
                         2 * math.pi * truth.freq_hz * truth.ts_s])            # on the resonances too
    Pc = control.ss(*plant_ss(truth, N), np.zeros((1, 1)), truth.ts_s)
    ref = np.asarray(Pc(np.exp(1j * th))).reshape(-1)
    got = plant_response(truth, th, N)
    assert np.max(np.abs(got - ref) / np.abs(ref)) <= 1e-9


@pytest.mark.parametrize("N", [0, 2])
def test_closed_loop_matches_the_rebuilt_loop(ladder, N):
    """margins.closed_loop (with a complex gain too) has the spectral radius of the independently built loop."""
    for cid in LINEAR_IDS:
        ctrl = ladder.controllers[cid]
        for f in (1.0, 1.2 * np.exp(-0.3j)):
            A = closed_loop(ladder.truth, ctrl, N, f)[0]
            r_mod = float(np.max(np.abs(np.linalg.eigvals(A))))
            assert r_mod == pytest.approx(radius(ladder.truth, ctrl, f, N), abs=1e-10), (cid, f)


def test_own_loop_response_matches_python_control(ladder):
    th = np.concatenate([[0.0], np.geomspace(1e-7, math.pi * (1 - 1e-9), 300)])
    for cid in LINEAR_IDS[::2]:
        ctrl = ladder.controllers[cid]
        ref = np.asarray(loop_pc(ladder.truth, ctrl)(np.exp(1j * th))).reshape(-1)
        got = loop_fast(ladder.truth, ctrl, th)
        assert np.max(np.abs(got - ref) / np.abs(ref)) <= 1e-9, cid
        assert np.max(np.abs(loop_response(ladder.truth, ctrl, th[1:]) - ref[1:]) / np.abs(ref[1:])) <= 1e-9


# ---------------------------------------------------------------------------------------- disk margin (item 1)

@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_disk_margin_value_is_python_controls_at_the_reported_frequency(ladder, reported, cid):
    """python-control's disk_margins at the reported frequency gives the reported alpha: the value and its
    frequency belong together."""
    m = reported[cid]
    w = np.array([2.0 * math.pi * m.disk_freq_hz])
    DM, _, _ = control.disk_margins(loop_pc(ladder.truth, ladder.controllers[cid]), w, skew=0.0, returnall=True)
    assert float(DM[0]) == pytest.approx(m.disk_alpha, rel=1e-8)
    assert m.disk_phase_deg == pytest.approx(math.degrees(2.0 * math.atan(m.disk_alpha / 2.0)), rel=1e-12)


@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_disk_margin_is_the_minimum_of_python_controls_on_a_dense_grid(ladder, reported, own, cid):
    """No frequency of a dense grid (z = 1, 2500 log-spaced points, 200 points around our own worst frequency
    and the reported one) has a smaller disk margin than the reported alpha (the grid minimum is an upper bound
    of the true one; 1e-9: rounding only)."""
    m, o = reported[cid], own[cid]
    T = ladder.truth.ts_s
    th = np.concatenate([[0.0], np.geomspace(1e-7, math.pi * (1 - 1e-9), 2500)] +
                        [t * (1.0 + np.linspace(-1e-2, 1e-2, 100)) for t in (o["theta_alpha"],
                                                                           theta_of(m.disk_freq_hz, ladder.truth))])
    th = np.unique(th[(th >= 0) & (th < math.pi)])
    DM, _, _ = control.disk_margins(loop_pc(ladder.truth, ladder.controllers[cid]), th / T, skew=0.0,
                                    returnall=True)
    j = int(np.argmin(DM))
    assert DM[j] >= m.disk_alpha * (1.0 - 1e-9), (
        f"python-control: alpha = {DM[j]:.9f} at {th[j] / (2 * math.pi * T):.4g} Hz < reported "
        f"{m.disk_alpha:.9f} at {m.disk_freq_hz:.4g} Hz")
    # and our own refined minimum agrees with python-control's grid minimum
    assert o["alpha"] <= DM[j] * (1 + 1e-9)
    if cid in DC_WORST:                        # the worst point of these loops is z = 1 (see DC_WORST)
        assert o["theta_alpha"] == 0.0 and m.disk_freq_hz < 1e-3


@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_disk_margin_stable_for_every_gain_on_the_disk_just_inside(ladder, reported, own, cid):
    """Complex gains f on the boundary of D(alpha (1 - EPS)) (240 angles, the real axis and the worst angle of
    our own grid): every loop stable."""
    m, o = reported[cid], own[cid]
    ctrl, tr = ladder.controllers[cid], ladder.truth
    a = m.disk_alpha * (1.0 - EPS)
    worst = 0.0
    for psi in np.concatenate([np.linspace(-math.pi, math.pi, 240, endpoint=False), [o["psi"], 0.0, math.pi]]):
        worst = max(worst, radius(tr, ctrl, disk_point(a, psi)))
    assert worst < 1.0, f"unstable inside the reported disk: max pole radius {worst:.9f}"


@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_disk_margin_unstable_for_a_gain_on_the_disk_just_outside(ladder, reported, own, cid):
    """On the boundary of D(alpha (1 + EPS)) some complex gain destabilises the loop: at the reported
    frequency's angle psi (from our own L there) the closed loop has a pole outside the unit circle."""
    m = reported[cid]
    ctrl, tr = ladder.controllers[cid], ladder.truth
    Lr = loop_fast(tr, ctrl, [theta_of(m.disk_freq_hz, tr)])[0]
    psi = float(np.angle((1.0 + Lr) / (1.0 - Lr)))
    f = disk_point(m.disk_alpha * (1.0 + EPS), psi)
    assert radius(tr, ctrl, f) > 1.0
    # the same gain on the reported disk itself puts a closed-loop pole on the unit circle at that frequency
    lam = np.linalg.eigvals(loop_A(tr, ctrl, disk_point(m.disk_alpha, psi)))
    zc = np.exp(1j * theta_of(m.disk_freq_hz, tr))
    assert np.min(np.abs(lam - zc)) < 1e-6


# --------------------------------------------------------------------------------------- gain interval (item 2)

@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_gain_interval_by_eigenvalue_scan(ladder, reported, own, cid):
    m, o = reported[cid], own[cid]
    ctrl, tr = ladder.controllers[cid], ladder.truth
    lo, hi = m.gain_interval
    assert lo == pytest.approx(o["gain"][0], abs=1e-9) and hi == pytest.approx(o["gain"][1], rel=1e-8)
    top = hi if math.isfinite(hi) else 1e3
    inside = np.concatenate([np.geomspace(max(lo, 1e-6) * (1 + EPS), top * (1 - EPS), 150), [1.0]])
    bad = [k for k in inside if not radius(tr, ctrl, k) < 1.0]
    assert not bad, f"unstable inside the reported gain interval at k = {bad[:5]}"
    if math.isfinite(hi):
        assert radius(tr, ctrl, hi * (1.0 + EPS)) > 1.0
    if lo > 0.0:
        assert radius(tr, ctrl, lo * (1.0 - EPS)) > 1.0
    else:
        # k_lo = 0: the open loop must be stable (plant and controller), so no finite lower end exists
        assert np.max(np.abs(np.linalg.eigvals(controller_ss(ctrl)[0]))) < 1.0
        assert np.max(np.abs(tr.open_loop_poles())) < 1.0


@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_disk_gain_interval_lies_inside_the_gain_interval(reported, cid):
    """A real gain is a complex one: the disk's real-axis diameter must lie in the gain interval (rounding)."""
    m = reported[cid]
    (lo, hi), (dlo, dhi) = m.gain_interval, m.disk_gain_interval
    assert lo <= dlo * (1 + 1e-12) and dhi <= hi * (1 + 1e-12), (m.gain_interval, m.disk_gain_interval)


# -------------------------------------------------------------------------------------- delay margin (item 3)

@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_delay_margin_against_own_grid_and_integer_delays(ladder, reported, own, cid):
    m, o = reported[cid], own[cid]
    ctrl, tr = ladder.controllers[cid], ladder.truth
    assert m.delay_margin_samples == pytest.approx(o["delay"], rel=1e-8)
    assert theta_of(m.delay_freq_hz, tr) == pytest.approx(o["theta_c"], rel=1e-8)
    n_max = int(math.ceil(m.delay_margin_samples)) - 1
    for N in range(0, n_max + 1):
        assert radius(tr, ctrl, 1.0, N) < 1.0, f"unstable with {N} samples of delay < {m.delay_margin_samples:.3f}"
        A = closed_loop(tr, ctrl, delay_samples=N)[0]
        assert np.max(np.abs(np.linalg.eigvals(A))) < 1.0, N


@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_delay_margin_is_the_lag_at_the_crossover(ladder, reported, cid):
    """f = e^{-j phi}, phi = delay_margin * theta_c: a closed-loop pole sits on the unit circle at
    e^{j theta_c}; it is inside for phi (1 - EPS) and outside for phi (1 + EPS) (module docstring: only this
    pole, the rotated loop as a whole is not stable below)."""
    m = reported[cid]
    ctrl, tr = ladder.controllers[cid], ladder.truth
    tc = theta_of(m.delay_freq_hz, tr)
    phi = m.delay_margin_samples * tc
    zc = np.exp(1j * tc)
    Lc = loop_fast(tr, ctrl, [tc])[0]
    assert abs(Lc) == pytest.approx(1.0, abs=1e-9)
    assert abs(np.exp(-1j * phi) * Lc + 1.0) < 1e-8
    lam = np.linalg.eigvals(loop_A(tr, ctrl, np.exp(-1j * phi)))
    assert np.min(np.abs(lam - zc)) < 1e-6
    near = []
    for s in (1.0 - EPS, 1.0 + EPS):
        lam = np.linalg.eigvals(loop_A(tr, ctrl, np.exp(-1j * phi * s)))
        near.append(abs(lam[np.argmin(np.abs(lam - zc))]))
    assert near[0] < 1.0 < near[1], near


@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_phase_rotation_margin_is_the_two_sided_phase_margin(ladder, reported, own, cid):
    """The rotation e^{-j phi} at the break is tolerated up to the two-sided phase margin (own grid), which is
    at most the delay margin's lag and at least the disk margin's phase."""
    m, o = reported[cid], own[cid]
    ctrl, tr = ladder.controllers[cid], ladder.truth
    pm = o["pm"]
    assert pm <= m.delay_margin_samples * theta_of(m.delay_freq_hz, tr) * (1 + 1e-9)
    assert 2.0 * math.atan(o["alpha"] / 2.0) <= pm * (1 + 1e-9)
    assert radius(tr, ctrl, np.exp(-1j * pm * (1.0 - EPS))) < 1.0
    assert radius(tr, ctrl, np.exp(-1j * pm * (1.0 + EPS))) > 1.0


# ------------------------------------------------------------------------------ unstable loops, sign law, gate

@pytest.mark.parametrize("cid", LINEAR_IDS)
def test_unstable_loop_reports_no_margin(ladder, cid):
    """The paper's designs are unstable on the truth plant (independent eigenvalues): no margin."""
    ctrl = ladder.paper[cid]
    r = radius(ladder.truth, ctrl)
    assert r > 1.0
    m = loop_margins(ladder.truth, ctrl)
    assert m.stable is False and m.disk_alpha == 0.0 and m.gain_interval == (1.0, 1.0)
    assert m.delay_margin_samples == 0.0
    assert m.max_radius == pytest.approx(r, abs=1e-10)


@pytest.mark.parametrize("cid", SIGN_IDS)
def test_sign_law_has_no_margins(ladder, cid):
    ctrl = ladder.controllers[cid]
    assert ctrl.law == LAW_SIGN
    with pytest.raises(ValueError, match="linear law only"):
        loop_margins(ladder.truth, ctrl)


def test_shipped_designs_pass_the_gate_by_independent_margins(ladder, own):
    for cid in LINEAR_IDS:
        g = ladder.gates[cid]
        assert g.passed and not g.failures, cid
        assert own[cid]["alpha"] >= GATE_MIN_DISK_ALPHA and own[cid]["delay"] >= GATE_MIN_DELAY_SAMPLES, cid
        for z in GATE_DAMPING:
            assert radius(ladder.truth_at(z), ladder.controllers[cid]) < 1.0, (cid, z)


def test_gate_failure_names_margin_shortfall_and_frequency(detuned):
    cid = "lqg_y_white_noise"
    g = detuned.gates[cid]
    ctrl = detuned.controllers[cid]
    assert not g.passed
    o = own_margins(detuned.truth, ctrl)
    assert o["alpha"] < GATE_MIN_DISK_ALPHA
    msg = [f for f in g.failures if f.startswith("disk margin")]
    assert len(msg) == 1, g.failures
    mm = re.fullmatch(r"disk margin alpha = ([0-9.]+) < 0\.3 \(short by ([0-9.]+)\) at ([0-9.]+) Hz", msg[0])
    assert mm, msg[0]
    alpha, short, hz = (float(v) for v in mm.groups())
    # printed to 3 decimals: within half a unit of the last digit of the independent value (the DC miss is
    # 1e-3 relative, below that resolution)
    assert abs(alpha - o["alpha"]) <= 5e-4 + 1e-3 * o["alpha"]
    assert abs(short - (GATE_MIN_DISK_ALPHA - o["alpha"])) <= 5e-4 + 1e-3 * o["alpha"]
    assert hz == pytest.approx(round(g.margins.disk_freq_hz, 1))
    # the delay margin passes for this design (so it is not named) and the damping sweep failures carry radii
    assert (o["delay"] >= GATE_MIN_DELAY_SAMPLES) == (not any(f.startswith("delay margin") for f in g.failures))
    sweep = [f for f in g.failures if f.startswith("unstable at residual damping")]
    for zs, rs in re.findall(r"([0-9.]+) \(pole radius ([0-9.]+)\)", "".join(sweep)):
        assert radius(detuned.truth_at(float(zs)), ctrl) == pytest.approx(float(rs), abs=1e-6)
    for z in GATE_DAMPING:
        named = any(f" {z:g} (pole radius" in f for f in sweep)
        assert named == (radius(detuned.truth_at(z), ctrl) >= 1.0), z


def test_gate_failure_frequency_is_the_worst_frequency(detuned):
    g = detuned.gates["lqg_y_white_noise"]
    o = own_margins(detuned.truth, detuned.controllers["lqg_y_white_noise"])
    true_hz = o["theta_alpha"] / (2.0 * math.pi * detuned.truth.ts_s)
    assert true_hz < 0.05                      # this loop's worst point is DC (z = 1)
    assert g.margins.disk_freq_hz == pytest.approx(true_hz, abs=0.05)
    assert g.margins.disk_alpha == pytest.approx(o["alpha"], rel=1e-6)


# --------------------------------------------------------------------------------- the refinements (loop_margins)

def test_roots_to_rounding_on_every_bracket_at_once():
    """margins._roots on 2 cos(3 theta) - 0.4 (roots (+-acos(0.2) + 2 pi n) / 3, known in closed form), all
    brackets of a coarse grid at once: every root within 4 ulps of theta, in at most 6 evaluations (4 here: the
    secant's superlinear convergence; 40 bisections were the previous refinement)."""
    th = np.linspace(1e-3, math.pi, 40)
    f = 2.0 * np.cos(3.0 * th) - 0.4
    i = np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)
    calls = []

    def fun(t, rows):
        calls.append(rows.size)
        return 2.0 * np.cos(3.0 * t) - 0.4, np.full(t.shape, 2.0)

    got = _roots(fun, th[i], th[i + 1], f[i], f[i + 1])
    a = math.acos(0.2)
    exact = np.sort([r for n in range(3) for r in ((a + 2 * math.pi * n) / 3, (-a + 2 * math.pi * (n + 1)) / 3)
                     if r < math.pi])
    assert got.size == exact.size == 3
    assert np.all(np.abs(got - exact) <= 4 * np.spacing(exact)), got - exact
    assert len(calls) <= 6, calls


def test_roots_stop_where_the_function_is_rounding():
    """A bracket from theta = 1e-9 whose function is rounding-level noise there (as Im L of a DC-blocked loop,
    which tends to 0 at DC) does not run to the iteration cap: the root is taken where the value is zero to
    rounding of the bracket's scale, inside the bracket."""
    rng = np.random.default_rng(0)
    lo, hi = np.array([1e-9]), np.array([5e-4])
    calls = []

    def fun(t, rows):
        calls.append(1)
        return -(t - 1e-9) * 4.0 + 1e-18 * rng.standard_normal(t.shape), np.zeros(t.shape)

    got = _roots(fun, lo, hi, np.array([1e-18]), np.array([-2e-3]))
    assert lo[0] <= got[0] <= hi[0] and got[0] < 1e-9 + 1e-15
    assert len(calls) <= 5, len(calls)


def test_refine_max_finds_a_resonance_peak():
    """margins._refine_max on |1 / (e^{j theta} - p)| with p = 0.999 e^{j 0.3} (a 0.1 %-damped pole, peak
    1 / (1 - |p|) at theta = 0.3 exactly) from a grid 40 half-widths coarse around it: the peak value to 1e-13
    relative and its frequency to 1e-6 relative (a smooth maximum fixes its place only to the square root of
    the rounding)."""
    p = 0.999 * np.exp(0.3j)

    def f(t):
        return 1.0 / np.abs(np.exp(1j * np.asarray(t)) - p)

    th = np.linspace(0.01, math.pi, 80)
    t, v = _refine_max(f, th, f(th))
    assert v == pytest.approx(1.0 / (1.0 - 0.999), rel=1e-13)
    assert t == pytest.approx(0.3, rel=1e-6)
