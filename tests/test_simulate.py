"""Simulation and figures of merit: the exact (lifted) simulation of linear loops against a plain per-step
recursion, the Lyapunov standard deviations against Monte-Carlo records, the H1 receptance estimate against the
analytic receptance, the sign law of CAVF and the settling-time function."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as sig

from smartbeam.control import designs as D
from smartbeam.control.closedloop import cavf_loop, linear_loop, open_loop
from smartbeam.control.metrics import analytic_receptance, h1_estimate, settling_time
from smartbeam.model.build import build
from smartbeam.control.noise import held_force, normals
from smartbeam.control.simulate import simulate_linear, simulate_switched, stationary_covariance
from smartbeam.studies.study import design_scenario, initial_field
from smartbeam.control.studyconfig import study_config

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def model():
    bm = build()
    cfg = study_config(bm.case)
    ctrls = {sc: design_scenario(bm.ss, cfg.designs[sc], cfg) for sc in ("initial", "white-noise")}
    return bm, cfg, ctrls


def _loop(model, name, scenario="white-noise"):
    bm, _, ctrls = model
    return open_loop(bm.ss) if name == "open" else linear_loop(bm.ss, ctrls[scenario][name])


# ---------------------------------------------------------------------------------------------------------------
# Exact simulation of a linear loop == plain per-step recursion
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["open", "CGVF", "LQR-x", "LQG-y"])
def test_lifted_simulation_equals_per_step_recursion(model, name):
    """simulate_linear (zero-order hold via python-control, lifted over hold blocks, all records at once) against
    scipy.signal.cont2discrete + a per-step loop, and python-control's forced_response on that discrete system;
    force held over 10 steps, held sensor noise (reaches the LQG's estimator), non-zero initial states."""
    loop = _loop(model, name)
    n = loop.A.shape[0]
    dt, hold, N, S = 1e-4, 10, 2000, 3
    F = np.stack([held_force(11 + s, N, hold, 0.02) for s in range(S)])
    V = np.stack([np.repeat(normals(71 + s, N // hold), hold) for s in range(S)])
    x0 = 1e-4 * np.random.default_rng(3).standard_normal((S, n))
    rec = simulate_linear(loop, dt, N, x0=x0, force=F, hold=hold, sensor_noise=V)

    Bw = np.hstack([loop.B_F, loop.B_v])
    Dw = np.hstack([np.zeros((3, 1)), loop.D_v])
    Ad, Bd, Cd, Dd, _ = sig.cont2discrete((loop.A, Bw, loop.C_out, Dw), dt, method="zoh")
    Y = np.empty((S, N, 3))
    for s in range(S):
        x = x0[s].copy()
        for k in range(N):
            w = np.array([F[s, k], V[s, k]])
            Y[s, k] = Cd @ x + Dd @ w
            x = Ad @ x + Bd @ w
    fr = control.forced_response(control.ss(Ad, Bd, Cd, Dd, dt), timepts=np.arange(N) * dt,
                                 inputs=np.vstack([F[1], V[1]]), initial_state=x0[1])

    # Tolerance, float64 rounding: each step rounds at ~eps; propagated through the stable recursion, an error
    # grows at most by the transient gain max_k ||Phi^k|| (~1e3 here: the state mixes eta and eta' = omega eta)
    # and accumulates at most linearly over the steps.  Relative to the record's largest value.
    growth = max(np.linalg.norm(np.linalg.matrix_power(Ad, k), 2) for k in range(0, N, 25))
    tol = N * EPS * growth
    assert tol < 1e-6
    for j, key in enumerate(("tip", "voltage", "sensor")):
        ref, got = Y[:, :, j], getattr(rec, key)
        scale = np.abs(ref).max()
        if scale == 0.0:  # the open loop's voltage
            assert np.all(got == 0.0)
            continue
        assert np.abs(got - ref).max() <= tol * scale, key
        assert np.abs(fr.outputs[j] - ref[1]).max() <= tol * scale, key
    np.testing.assert_array_equal(rec.force, F)
    np.testing.assert_allclose(rec.t, np.arange(N) * dt, rtol=0, atol=EPS * N * dt)


def test_simulate_linear_rejects_a_force_not_held_over_the_hold(model):
    loop = _loop(model, "CGVF")
    F = np.zeros((1, 100))
    F[0, 3] = 1.0
    with pytest.raises(ValueError, match="constant over each hold"):
        simulate_linear(loop, 1e-4, 100, force=F, hold=10)
    with pytest.raises(ValueError, match="multiple"):
        simulate_linear(loop, 1e-4, 105, force=np.zeros((1, 105)), hold=10)


# ---------------------------------------------------------------------------------------------------------------
# Lyapunov std == Monte-Carlo std of long records
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["open", "CGVF", "LQR-y", "LQG-x"])
def test_lyapunov_std_matches_monte_carlo(model, name):
    """Held white noise (smartbeam.control.noise.held_force, the study's variance and hold) on long records; the start
    (5 correlation times) is discarded, which leaves a deficit of exp(-10) ~ 5e-5 in the variance."""
    bm, cfg, ctrls = model
    loop = _loop(model, name)
    dt, hold = cfg.dt, cfg.hold_steps
    lqg_noise = name.startswith("LQG")
    P = stationary_covariance(loop, dt, hold, cfg.noise_variance, cfg.sensor_noise if lqg_noise else 0.0)

    # Correlation time: the slowest decay of the loop, 1/min|Re lambda| (= 1/(zeta_1 omega_1) = 0.8 s for the
    # open loop; shorter for the closed loops, where the first mode is better damped).
    tau = 1.0 / np.min(-loop.eigenvalues().real)
    if name == "open":
        assert math.isclose(tau, 1.0 / (bm.ss.zeta[0] * bm.ss.omega[0]), rel_tol=1e-6)
    # Records: 12 of them, together >= 1000 correlation times (and >= 240 s) after the discarded start, run in
    # batches of 4 to bound the memory of the lifted outputs.
    S, batch = 12, 4
    T_keep = max(20.0, 1000.0 * tau / S)
    T_skip = 5.0 * tau
    n_steps = cfg.steps(T_keep + T_skip)
    k0 = cfg.steps(T_skip)
    sq = np.zeros(2)
    for b in range(0, S, batch):
        seeds = range(1000 + b, 1000 + b + batch)
        F = np.stack([held_force(s, n_steps, hold, math.sqrt(cfg.noise_variance)) for s in seeds])
        V = None
        if lqg_noise:
            V = np.stack([math.sqrt(cfg.sensor_noise) * np.repeat(normals(5000 + s, n_steps // hold), hold)
                          for s in seeds])
        rec = simulate_linear(loop, dt, n_steps, force=F, hold=hold, sensor_noise=V)
        sq += [np.sum(rec.tip[:, k0:] ** 2), np.sum(rec.voltage[:, k0:] ** 2)]
    n_kept = S * (n_steps - k0)
    T_total = n_kept * dt

    # Sampling error of a standard deviation: for a narrow-band process with autocorrelation
    # exp(-|t|/tau) cos(omega t), Var(s^2) = (2/T) int R^2 = sigma^4 tau / T, i.e. N_eff = 2 T / tau independent
    # samples and a relative error of the std of 1/sqrt(2 N_eff) (1.6 % for the open loop).  Four standard
    # errors (a 6e-5 chance each; the records are seeded, so the test is deterministic).
    N_eff = 2.0 * T_total / tau
    assert N_eff >= 1990  # 1000 correlation times, up to the rounding to whole holds
    rel_tol = 4.0 / math.sqrt(2.0 * N_eff)
    for j, key in ((0, "tip"), (1, "voltage")):
        if P[j, j] == 0.0:  # the open loop's voltage
            assert sq[j] == 0.0
            continue
        mc = math.sqrt(sq[j] / n_kept)   # zero-mean process: the mean square over all kept samples
        assert abs(mc / math.sqrt(P[j, j]) - 1.0) < rel_tol, (key, mc, math.sqrt(P[j, j]), rel_tol)


def test_stationary_covariance_scales_with_the_hold(model):
    """Held noise of variance s^2 over h acts, below 1/h, like white noise of intensity s^2 h: the variance is
    proportional to the hold (the study's ambiguity reading of the sample interval).  The discrete result of
    stationary_covariance is checked against the continuous Lyapunov equation with that intensity."""
    bm, cfg, _ = model
    loop = _loop(model, "open")
    for hold in (1, 5, 10):
        h = hold * cfg.dt
        P = stationary_covariance(loop, cfg.dt, hold, cfg.noise_variance)
        # Continuous white noise of intensity q = s^2 h: A X + X A^T + B q B^T = 0.
        X = sla.solve_continuous_lyapunov(loop.A, -cfg.noise_variance * h * loop.B_F @ loop.B_F.T)
        var_c = float(loop.C_out[0] @ X @ loop.C_out[0])
        # The held noise's spectrum is the white one times sinc^2(f h): at mode 4 (372 Hz) with h = 1 ms that is
        # 0.35 (large), at mode 1 (11.6 Hz) 0.9996.  The tip variance is ~99 % mode 1, so the deviation is bounded
        # by the share of modes 2-4 (their modal variances (t_i f_i)^2 / (4 zeta_i omega_i^3), below) plus mode 1's
        # (1 - sinc^2); 1e-3 more for the modes' cross-correlation, which is of the order of the damping ratios.
        lam = bm.ss.omega
        share = (bm.modal.t_tip * bm.modal.f_tip) ** 2 / (bm.ss.zeta * lam ** 3)
        share_hi = share[1:].sum() / share.sum()
        bound = share_hi + (1 - np.sinc(bm.modal.frequencies_hz[0] * h) ** 2) + 1e-3
        assert abs(P[0, 0] / var_c - 1.0) < bound, (hold, P[0, 0] / var_c, bound)


# ---------------------------------------------------------------------------------------------------------------
# H1 receptance estimate == analytic receptance
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["open", "CGVF"])
def test_h1_estimate_matches_the_analytic_receptance(model, name):
    bm, cfg, _ = model
    loop = _loop(model, name)
    dt, hold = cfg.dt, cfg.hold_steps
    nseg = 65000                            # 6.5 s segments: 0.154 Hz bins (a whole number of holds)
    n_per = 6 * nseg
    S = 16
    F = np.stack([held_force(300 + s, n_per, hold, math.sqrt(cfg.noise_variance)) for s in range(S)])
    rec = simulate_linear(loop, dt, n_per, force=F, hold=hold)
    # Drop the first segment of each record (the start from rest is not stationary): 5 x 16 = 80 averages.
    k0 = nseg
    f, H, coh = h1_estimate(F[:, k0:], rec.tip[:, k0:], dt, nperseg=nseg, window="hann", noverlap=0)
    n_avg = S * (n_per - k0) // nseg

    # The sampled record relates the held (piecewise-constant over dt) force to the tip sampled at the step
    # starts: the zero-order hold multiplies the continuous receptance by exp(-j pi f dt) sinc(f dt) (half a
    # step of delay, 0.13 rad at 400 Hz); aliases of H beyond the 10 kHz sampling rate are below 1e-4 of |H|.
    Ha = analytic_receptance(loop, f) * np.exp(-1j * np.pi * f * dt) * np.sinc(f * dt)

    # Bias of the finite resolution: a Hann window of noise bandwidth B_e = 1.5 df smooths the spectra, so
    # E[H1] ~ H + (B_e^2 / 24) H'' (Bendat & Piersol's second-order bias).  Its relative size is computed from
    # the analytic H (second difference on a fine grid); bins where it exceeds 1 % are left out: that is the
    # first peak of the open loop (half-power band 0.40 Hz against B_e = 0.23 Hz; ~10 % bias at the peak).
    df = f[1] - f[0]
    Be = 1.5 * df
    h = df / 8
    Hc = lambda x: analytic_receptance(loop, x)  # noqa: E731
    d2 = (Hc(f + h) - 2 * Hc(f) + Hc(f - h)) / h ** 2
    bias = (Be ** 2 / 24) * np.abs(d2) / np.abs(Hc(f))
    # Antiresonances (the zeros of the tip receptance): |H| dips and the relative error is not meaningful;
    # leave out +/- 4 B_e around each.
    zeros = control.zeros(control.ss(loop.A, loop.B_F, loop.C_out[0:1], 0))
    fz = np.abs(zeros[np.abs(zeros.imag) > 0]) / (2 * np.pi)
    near_zero = np.any(np.abs(f[:, None] - fz[None, :]) < 4 * Be, axis=1)
    sel = (f >= 2.0) & (f <= 400.0) & ~near_zero & (bias < 0.01)
    if name == "CGVF":
        # The closed loop's first mode (zeta ~ 0.06) is resolved: nothing but antiresonances is left out.
        assert np.all(bias[(f >= 2.0) & (f <= 400.0)] < 0.01)
    assert sel.sum() > 2000

    # Random error of |H1| (and of its phase in rad): sqrt((1 - coh) / (2 n_avg coh)); the complex relative
    # error has two such components, so its modulus is Rayleigh-distributed and exceeds k sigma with
    # probability exp(-k^2 / 2): k = 6 over ~2500 bins is a 4e-5 chance.  Plus the bias bound and the ZOH
    # correction's neglected aliasing (1e-4).
    sigma = np.sqrt((1 - coh) / (2 * n_avg * coh))
    err = np.abs(H - Ha) / np.abs(Ha)
    tol = 6 * sigma + bias + 1e-4
    bad = sel & (err > tol)
    assert not np.any(bad), list(zip(f[bad][:5], err[bad][:5], tol[bad][:5]))
    # Overall accuracy on the selected bins (the estimate is not trivially within a large sigma).
    assert np.median(err[sel]) < 0.01
    # The first peak is where the estimate's resolution bias lies: the open loop's peak estimate reads low.
    if name == "open":
        k = np.argmax(np.abs(Ha) * (f < 20))
        assert np.abs(H[k]) < np.abs(Ha[k])


# ---------------------------------------------------------------------------------------------------------------
# CAVF sign law
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("filt", ["ideal", "bandpass"])
@pytest.mark.parametrize("window", [(0.0, 0.2), (0.05, 0.15)])
def test_sign_law_voltage_is_plus_minus_amplitude_in_the_window(model, filt, window):
    bm, cfg, _ = model
    ss = bm.ss
    A = 250.0
    d = D.cavf(ss, A, window[0], window[1], filt)
    loop = cavf_loop(ss, d)
    x0, _, _ = initial_field(bm, cfg)
    dt, N = cfg.dt, 3000
    rec = simulate_switched(loop, dt, N, x0=x0)
    u, t = rec.voltage[0], rec.t
    inside = (t >= window[0] - 1e-12) & (t < window[1] - 1e-12)
    assert inside.sum() == round((window[1] - window[0]) / dt)
    np.testing.assert_array_equal(u[~inside], 0.0)
    ui = u[inside]
    if window[0] == 0.0:
        # Released from rest: at t = 0 the first-mode velocity (and the band-pass output) is exactly 0 and
        # sign(0) = 0, so the first sample is 0 V; from the next sample on the beam moves.
        assert ui[0] == 0.0
        ui = ui[1:]
    np.testing.assert_array_equal(np.abs(ui), A)
    # The law switches (it is a relay on an oscillating signal, not stuck on one side): at least twice per
    # first-mode period inside the window.
    switches = np.count_nonzero(np.diff(np.sign(ui)))
    f1 = bm.modal.frequencies_hz[0]
    assert switches >= 2 * math.floor((window[1] - window[0]) * f1) - 2
    # And it removes energy: the tip amplitude at the window's end is below the free decay's.
    free = simulate_linear(open_loop(ss), dt, N, x0=x0)
    k = int(round(window[1] / dt))
    band = slice(k, min(N, k + int(1.0 / (f1 * dt))))
    assert np.abs(rec.tip[0, band]).max() < np.abs(free.tip[0, band]).max()


# ---------------------------------------------------------------------------------------------------------------
# Settling time
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("a,w,frac", [(2.0, 2 * np.pi * 10, 0.05), (0.7, 2 * np.pi * 3, 0.1), (5.0, 2 * np.pi * 40, 0.02)])
def test_settling_time_of_a_damped_cosine(a, w, frac):
    dt = 1e-5                      # 1e4 samples per period of the slowest case
    t = np.arange(0, 4 * np.log(1 / frac) / a, dt)
    y = np.exp(-a * t) * np.cos(w * t)
    ts = settling_time(t, y, frac, quiet_s=2 * np.pi / w)
    # |y| <= exp(-a t), equal to it at the crests: the last crossing of frac lies within one half-period before
    # the envelope's crossing ln(1/frac)/a (the crests of |cos| recur every pi/w), never after it.  Plus one sample.
    te = np.log(1 / frac) / a
    assert te - np.pi / w - dt <= ts <= te + dt
    # The same with an explicit reference and a scaled signal.
    assert settling_time(t, 3.0 * y, frac, reference=3.0, quiet_s=2 * np.pi / w) == ts
    assert settling_time(t, -y, frac, quiet_s=2 * np.pi / w) == ts


def test_settling_time_edge_cases():
    t = np.linspace(0, 1, 1001)
    # Never exceeds the fraction (a spike at t = 0 then small): 0 when the reference is larger than the signal.
    y = np.full_like(t, 0.01)
    assert settling_time(t, y, 0.05, reference=1.0, quiet_s=0.1) == 0.0
    # Still exceeding at the end of the record: inf.
    assert settling_time(t, np.exp(-0.1 * t), 0.05, quiet_s=0.1) == math.inf
    # A growing signal exceeds at the end: inf.
    assert settling_time(t, np.exp(t), 0.5, quiet_s=0.1) == math.inf
    # A step down inside the record: the last sample above is returned.
    y = np.where(t < 0.3, 1.0, 0.0)
    assert settling_time(t, y, 0.5, quiet_s=0.1) == t[t < 0.3][-1]
    # Zero initial value: no reference to take a fraction of.
    with pytest.raises(ValueError):
        settling_time(t, np.sin(t), 0.05, quiet_s=0.1)
    with pytest.raises(ValueError):
        settling_time(t, np.ones_like(t), 0.05, reference=0.0, quiet_s=0.1)


def test_settling_needs_a_quiet_period_of_the_slowest_mode():
    """Issue 14 item 4: a record ending near a zero crossing of an undecayed oscillation read as settled at about
    its own length (the open loop over 0.365 s said 0.364 s; its true 5 % settling is 2.36 s).  The paper's
    first mode, f1 = 8.2 Hz with zeta such that exp(-zeta w t) = 5 % at 2.36 s; a record ending 1 ms after a
    zero crossing: the old rule (only the last sample judged) gave the last crest's time."""
    f1, ts_true = 8.2, 2.36
    w = 2 * np.pi * f1
    a = np.log(20.0) / ts_true
    dt = 1e-4
    t_end = (np.floor(0.365 * f1 * 2) + 0.5) / (2 * f1) + 1e-3  # 1 ms past a zero crossing of cos
    t = np.arange(0.0, t_end, dt)
    y = np.exp(-a * t) * np.cos(w * t)
    assert abs(y[-1]) < 0.05 * y[0]  # the case of the issue: the last sample is inside the band
    assert settling_time(t, y, 0.05, quiet_s=1 / f1) == math.inf
    # A record long enough shows the decay: the time is the envelope's crossing, within half a period.
    t = np.arange(0.0, 4.0, dt)
    y = np.exp(-a * t) * np.cos(w * t)
    assert ts_true - 0.5 / f1 - dt <= settling_time(t, y, 0.05, quiet_s=1 / f1) <= ts_true + dt
    # Inside the band, but for less than a period at the end of the record: not shown.
    t = np.arange(0.0, ts_true + 0.5 / f1, dt)
    y = np.exp(-a * t) * np.cos(w * t)
    assert settling_time(t, y, 0.05, quiet_s=1 / f1) == math.inf
    with pytest.raises(ValueError, match="quiet_s"):
        settling_time(t, y, 0.05, quiet_s=math.nan)
