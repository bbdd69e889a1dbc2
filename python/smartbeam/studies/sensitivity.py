"""How far the study's figures move with what the paper leaves open or with how they are measured.

Each function returns plain data for the report (smartbeam.report.markdown) and results.json:

* :func:`cavf_amplitude_sweep`: CAVF's settling times of the initial field against the sign law's amplitude A.
  CAVF switches off at t_off; what the beam does afterwards is the free decay of whatever is left, and what is
  left lies anywhere inside the band in which the sign law chatters (the static tip deflection under +-A).  So
  the settling time is an ill-conditioned figure: it jumps with A (and would with any other detail), which the
  sweep shows and the report turns into a range.  The design's amplitude is rerun at a tenth of the step to
  show that the jumps are not a discretisation artefact.
* :func:`lqg_sensor_noise_reading`: the LQG loops' stationary std without and with the paper's measurement
  noise v of its Eq. (23) (y = C x + v, the Kalman design's V, held like the force): exact, from the held-noise
  Lyapunov equation.
* :func:`fft_estimator_sensitivity`: the first-resonance reduction estimated from the white-noise records two
  ways (H1 as the ratio of the record-averaged spectra, the study's estimator; and the mean of the per-record
  ratios |S_Fx / S_FF|), and with the records cut to a few lengths, which moves where the FFT bins fall
  against the resonance.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.closedloop import cavf_loop, linear_loop
from ..control.metrics import settling_time, slowest_period_s
from ..control.simulate import simulate_switched, stationary_covariance

CAVF_AMPLITUDES_V = tuple(float(a) for a in range(200, 310, 10))
FINE_STEP_DIVISOR = 10
# Record lengths for the bin sensitivity, as fractions of the study's record (whole hold intervals each).
BIN_FRACTIONS = (1.0, 0.95, 0.9, 0.85)


def static_tip_per_volt(ss) -> float:
    """The modal model's static tip deflection per actuator volt [m/V] (x' = 0: -C_tip A^-1 B_phi)."""
    return float(-(ss.C_tip @ np.linalg.solve(ss.A, ss.B_phi))[0, 0])


def cavf_amplitude_sweep(ss, design, cfg, x0, amplitudes=CAVF_AMPLITUDES_V) -> dict:
    """5 % and 10 % settling [s] and the tip left at switch-off [mm] for each amplitude A [V], the chatter band
    +-A * static tip per volt [mm], and the design's amplitude at dt / FINE_STEP_DIVISOR."""
    from dataclasses import replace

    n = cfg.steps(max(cfg.settling_record, cfg.duration))
    per_v = static_tip_per_volt(ss)
    quiet = slowest_period_s(ss.omega)  # settled: inside the band for a period of the slowest mode
    rows = []

    def run(amp, dt, steps):
        loop = cavf_loop(ss, replace(design, amplitude=amp))
        rec = simulate_switched(loop, dt, steps, x0=x0)
        tip = rec.tip[0]
        k_off = int(np.ceil(loop.t_off / dt - 1e-9)) if math.isfinite(loop.t_off) else None
        left = float(abs(tip[k_off]) * 1e3) if k_off is not None and k_off < steps else None
        return {"amplitude_v": amp, "settling_5pct_s": settling_time(rec.t, tip, 0.05, quiet_s=quiet),
                "settling_10pct_s": settling_time(rec.t, tip, 0.10, quiet_s=quiet), "tip_at_off_mm": left,
                "band_mm": abs(per_v) * amp * 1e3}

    for a in amplitudes:
        rows.append(run(a, cfg.dt, n))
    fine = run(design.amplitude, cfg.dt / FINE_STEP_DIVISOR, n * FINE_STEP_DIVISOR)
    fine["dt_s"] = cfg.dt / FINE_STEP_DIVISOR
    s5 = [r["settling_5pct_s"] for r in rows if math.isfinite(r["settling_5pct_s"])]
    s10 = [r["settling_10pct_s"] for r in rows if math.isfinite(r["settling_10pct_s"])]
    return {"t_off_s": design.t_off, "design_amplitude_v": design.amplitude, "static_tip_per_volt_m": per_v,
            "rows": rows, "fine_step": fine,
            "settling_5pct_range_s": [min(s5), max(s5)] if s5 else None,
            "settling_10pct_range_s": [min(s10), max(s10)] if s10 else None}


def lqg_sensor_noise_reading(ss, ctrls: dict, cfg) -> list:
    """The white-noise LQG loops' exact stationary tip [mm] and voltage [V] std without and with the sensor noise
    of the paper's Eq. (23) (variance cfg.sensor_noise per held sample, the Kalman design's V)."""
    rows = []
    for label, var in (("no sensor noise (the paper's figures as read so far)", 0.0),
                       (f"sensor noise of Eq. (23), V = {cfg.sensor_noise:g} V^2 held over {cfg.noise_hold:g} s",
                        cfg.sensor_noise)):
        row = {"reading": label, "sensor_variance_v2": var}
        for name in ("LQG-y", "LQG-x"):
            P = stationary_covariance(linear_loop(ss, ctrls[name]), cfg.dt, cfg.hold_steps, cfg.noise_variance, var)
            row[name] = {"tip_std_mm": float(math.sqrt(P[0, 0]) * 1e3), "voltage_std_v": float(math.sqrt(P[1, 1]))}
        rows.append(row)
    return rows


def _spectra(F: np.ndarray, X: np.ndarray, n: int, Fk: np.ndarray | None = None):
    """Plain FFTs of the first n samples of every record: (conj(F_k) X_k, |F_k|^2, F_k) per record and bin;
    ``Fk``: the force's FFT when it is known already."""
    Fk = np.fft.rfft(F[:, :n], axis=1) if Fk is None else Fk
    Xk = np.fft.rfft(X[:, :n], axis=1)
    return np.conj(Fk) * Xk, np.abs(Fk) ** 2, Fk


def _peak_ratio_db(f, Sxy, Sxx, band, per_record: bool) -> float:
    ok = Sxx.sum(axis=0) > 1e-20 * Sxx.sum(axis=0).max()
    sel = ok & (f >= band[0]) & (f <= band[1])
    if per_record:
        H = np.mean(np.abs(Sxy[:, sel] / Sxx[:, sel]), axis=0)
    else:
        H = np.abs(Sxy[:, sel].sum(axis=0) / Sxx[:, sel].sum(axis=0))
    return float(20.0 * np.log10(H.max()))


def fft_estimator_sensitivity(force: np.ndarray, tip: np.ndarray, open_force: np.ndarray, open_tip: np.ndarray,
                              cfg, band, f1_hz: float, cache: dict | None = None) -> dict:
    """A loop's first-resonance reduction [dB] against the open loop's from the same records: with the study's
    estimator (H1 as the ratio of the record-summed spectra, one plain FFT per record: the numbers of
    smartbeam.control.metrics.h1_estimate) at each length of BIN_FRACTIONS, and as the mean of the per-record
    |H1| at the full length.  ``cache`` keeps the open loop's spectra between loops."""
    cache = {} if cache is None else cache
    n_full = force.shape[1]
    # the study drives every loop with the open loop's forces (the same seeds): their FFTs are the open loop's
    same_force = force.shape == open_force.shape and np.array_equal(force, open_force)
    hold = cfg.hold_steps
    by_len = []
    per_rec = None
    for frac in BIN_FRACTIONS:
        n = max(hold, int(round(frac * n_full / hold)) * hold)
        f = np.fft.rfftfreq(n, cfg.dt)
        if f[1] > 0.5 * f1_hz:   # bins too coarse for the first resonance (study.estimate_too_short)
            continue
        if n not in cache:
            cache[n] = _spectra(open_force, open_tip, n)
        So, Soo, Fo = cache[n]
        S, Sff, _ = _spectra(force, tip, n, Fo if same_force else None)
        by_len.append({"record_s": n * cfg.dt, "bin_hz": float(f[1]),
                       "reduction_db": _peak_ratio_db(f, So, Soo, band, False) - _peak_ratio_db(f, S, Sff, band, False)})
        if n == n_full:
            per_rec = _peak_ratio_db(f, So, Soo, band, True) - _peak_ratio_db(f, S, Sff, band, True)
    vals = [r["reduction_db"] for r in by_len]
    return {"by_record_length": by_len, "per_record_mean_db": per_rec,
            "range_db": [min(vals), max(vals)] if vals else None}
