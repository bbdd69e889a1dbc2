"""The control study of the paper's Section 4: designs, both scenarios, metrics, ambiguity readings.

The results are plain data (dicts of floats and arrays) for smartbeam.report.study to draw and tabulate.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..control import designs as D
from ..control.closedloop import (
    LinearLoop,
    SwitchedLoop,
    cavf_loop,
    linear_loop,
    open_loop,
    saturated_loop,
)
from ..control.designs import design_scenario
from ..control.metrics import (
    analytic_receptance,
    h1_estimate,
    peak_db,
    settling_time,
    slowest_period_s,
)
from ..control.noise import held_forces
from ..control.simulate import simulate_linear, simulate_switched, stationary_covariance
from ..control.studyconfig import LOOPS, StudyConfig
from ..errors import InputError
from ..model.build import BeamModel
from ..model.materials import REDUCTIONS
from ..model.statics import static_tip_force_shape
from ..progress import Progress  # noqa: F401  (re-exported: the study's progress lines)
from .modelfacts import frequency_responses, model_facts
from .sensitivity import cavf_amplitude_sweep, fft_estimator_sensitivity, lqg_sensor_noise_reading

# The paper's figures (case-study.md), for the side-by-side table.
PAPER = {
    "settling_5pct_s": {"open": 2.3, "CGVF": 0.5, "CAVF": 0.58, "LQR-y": 0.49, "LQG-y": 0.89, "LQR-x": 0.34,
                        "LQG-x": 0.34},
    "settling_10pct_s": {"CGVF": 0.38, "CAVF": 0.24},
    "tip_std_mm": {"open": 0.57, "CGVF": 0.26, "CAVF": 0.20, "LQR-y": 0.26, "LQG-y": 0.28, "LQR-x": 0.16,
                   "LQG-x": 0.20},
    "voltage_std_v": {"CGVF": 79.6, "CAVF": 250.0, "LQR-y": 97.4, "LQG-y": 118.0, "LQR-x": 80.0, "LQG-x": 72.0},
    "first_mode_reduction_db": {"CGVF": 8.6, "CAVF": 27.0, "LQR-y": 8.8, "LQG-y": 9.4, "LQR-x": 12.2,
                                "LQG-x": 10.7},
}


# A switching loop's stationary statistics: records this long, their start discarded (well over 5 closed-loop
# time constants of CAVF's first mode), this many of them.
STATIONARY_RECORD_S = 8.0
STATIONARY_SKIP_S = 2.0
STATIONARY_RECORDS = 10


def loops_of(ss, ctrls: dict, cfg: StudyConfig) -> dict:
    """name -> LinearLoop (exact simulation) or SwitchedLoop (sign law, saturation)."""
    out: dict[str, LinearLoop | SwitchedLoop] = {"open": open_loop(ss)}
    for name, c in ctrls.items():
        if isinstance(c, D.CAVFDesign):
            out[name] = cavf_loop(ss, c)
        elif cfg.saturate:
            out[name] = saturated_loop(ss, c, cfg.voltage_limit)
        else:
            out[name] = linear_loop(ss, c)
    return out


def poles_table(loop: LinearLoop) -> list:
    """Closed-loop poles as (frequency [Hz], damping ratio), one per complex pair or real pole, ascending."""
    lam = loop.eigenvalues()
    rows = []
    for l in lam:
        if l.imag < -1e-9 * abs(l):
            continue
        wn = abs(l)
        rows.append({"frequency_hz": float(wn / (2 * np.pi)), "damping": float(-l.real / wn) if wn else 1.0,
                     "real": float(l.real), "imag": float(l.imag)})
    return sorted(rows, key=lambda r: r["frequency_hz"])


def initial_field(bm: BeamModel, cfg: StudyConfig):
    """The modal initial state of the initial-field scenario: the static shape under the tip force that gives
    ``cfg.initial_tip`` in the full FE model, projected on the modes (eta = Phi^T M q, unit modal masses).
    Returns (x0, the tip value of the truncated projection, the force)."""
    q, F = static_tip_force_shape(bm.fe, cfg.initial_tip)
    eta = bm.modal.shapes.T @ (bm.fe.M @ q)
    x0 = np.concatenate([eta, np.zeros_like(eta)])
    return x0, float((bm.ss.C_tip @ x0)[0]), F


def _run(loop, cfg, n_steps, x0=None, force=None, noise=None):
    if isinstance(loop, LinearLoop):
        x = None if x0 is None else np.concatenate([x0, np.zeros(loop.A.shape[0] - x0.size)])
        return simulate_linear(loop, cfg.dt, n_steps, x0=x, force=force, hold=cfg.hold_steps if force is not None else 1,
                               sensor_noise=noise)
    return simulate_switched(loop, cfg.dt, n_steps, x0=x0, force=force, sensor_noise=noise)


def _is_lqg(name):
    return name.startswith("LQG")


@dataclass
class StudyResult:
    cfg: StudyConfig
    frequencies_hz: list
    x0_tip: float
    initial_force: float
    ctrls: dict
    loops: dict
    initial: dict = field(default_factory=dict)
    white: dict = field(default_factory=dict)
    receptance: dict = field(default_factory=dict)
    poles: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    ambiguities: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    model: dict = field(default_factory=dict)
    responses: dict = field(default_factory=dict)


def run_study(bm: BeamModel, cfg: StudyConfig, progress=None, ambiguities: bool = True) -> StudyResult:
    """Run the whole study of the paper's Section 4: both scenarios, every loop.

    Parameters
    ----------
    bm : BeamModel
        The model (:func:`smartbeam.build`).
    cfg : StudyConfig
        The study's designs and simulation settings (:func:`smartbeam.study_config`).
    progress : callable, optional
        Called with one line of text per stage (e.g. :class:`Progress` on stderr); default silent.
    ambiguities : bool
        Also score the readings of the paper's ambiguous values (R scales, noise sample interval).

    Returns
    -------
    StudyResult
        ``.metrics[loop]``: settling times [s], tip std [mm], voltage std [V], first-resonance reduction [dB]
        (exact and estimated), peak voltages [V]; the records, receptances [m/N] and closed-loop poles [1/s].
    """
    progress = progress or Progress(None)
    t_start = time.perf_counter()
    ss = bm.ss
    ctrls = {sc: design_scenario(ss, cfg.designs[sc], cfg) for sc in ("initial", "white-noise")}
    loops = {sc: loops_of(ss, ctrls[sc], cfg) for sc in ctrls}
    x0, x0_tip, F0 = initial_field(bm, cfg)
    res = StudyResult(cfg=cfg, frequencies_hz=bm.modal.frequencies_hz.tolist(), x0_tip=x0_tip, initial_force=F0,
                      ctrls=ctrls, loops=loops)
    progress(f"designed {len(ctrls['initial'])} controllers per scenario; initial field: tip force {F0:.4f} N, "
             f"modal projection's tip {x0_tip * 1e3:.4f} mm")

    for sc in ("initial", "white-noise"):
        res.poles[sc] = {n: poles_table(l) for n, l in loops[sc].items() if isinstance(l, LinearLoop)}
        for n, l in loops[sc].items():
            if isinstance(l, LinearLoop) and not np.all(l.eigenvalues().real < 0):
                from ..errors import CaseError

                design = n.replace("LQG", "LQR")
                extra = " and study.kalman" if n.startswith("LQG") else ""
                raise CaseError(f"study.{sc}.{design}", cfg.designs[sc].get(design),
                                f"gives an unstable {n} loop (largest real part of its poles "
                                f"{float(np.max(l.eigenvalues().real)):+.3g} 1/s): change this design{extra}")

    # --- Scenario 1: initial displacement field -------------------------------------------------------------
    n_set = cfg.steps(max(cfg.settling_record, cfg.duration))
    n_plot = cfg.steps(cfg.duration)
    quiet = slowest_period_s(ss.omega)  # settled: inside the band for a whole period of the slowest mode
    for name, loop in loops["initial"].items():
        rec = _run(loop, cfg, n_set, x0=x0)
        tip, u = rec.tip[0], rec.voltage[0]
        res.initial[name] = {"t": rec.t[:n_plot], "tip": tip[:n_plot], "voltage": u[:n_plot]}
        res.metrics.setdefault(name, {}).update({
            "settling_5pct_s": settling_time(rec.t, tip, 0.05, quiet_s=quiet),
            "settling_10pct_s": settling_time(rec.t, tip, 0.10, quiet_s=quiet),
            "peak_voltage_v": float(np.max(np.abs(u[:n_plot]))),
        })
    progress(f"initial field: {len(loops['initial'])} loops over {n_set * cfg.dt:.1f} s")

    # --- Scenario 2: white-noise tip force ------------------------------------------------------------------
    n_wn = cfg.steps(cfg.duration)
    seeds = list(range(cfg.first_seed, cfg.first_seed + cfg.seeds))
    std_F = math.sqrt(cfg.noise_variance)
    force = held_forces(seeds, n_wn, cfg.hold_steps, std_F)
    # The sensor noise's own seeds, far from the force's, so the two sequences are independent.
    vnoise = held_forces([s + 10_000_019 for s in seeds], n_wn, cfg.hold_steps, math.sqrt(cfg.sensor_noise))
    f_grid = np.linspace(0.05, 400.0, 8000)
    band1 = (0.0, 0.5 * (bm.modal.frequencies_hz[0] + bm.modal.frequencies_hz[1]))
    # The paper's way: one plain FFT (no window) of each 2 s record, 0.5 Hz bins, averaged over the records.
    nseg_paper = n_wn
    open_rec: Any = None         # the open loop's records, kept for the other loops' FFT estimates
    fft_cache: dict = {}
    for name, loop in loops["white-noise"].items():
        noise = vnoise if (_is_lqg(name) and cfg.lqg_sensor_noise) else None
        rec = _run(loop, cfg, n_wn, force=force, noise=noise)
        m = res.metrics.setdefault(name, {})
        tip_std = rec.tip.std(axis=1) * 1e3
        u_std = rec.voltage.std(axis=1)
        if name == "open":
            open_rec, open_std = rec, tip_std
        # The ratio to the open loop record by record (the same force in both): independent of the noise's
        # unstated scale, and its spread over the records is the spread of a single-record figure as the paper's.
        ratio = tip_std / open_std
        m.update({
            "tip_std_ratio_mc": float(ratio.mean()), "tip_std_ratio_mc_p5": float(np.percentile(ratio, 5)),
            "tip_std_ratio_mc_p95": float(np.percentile(ratio, 95)),
            "tip_std_mm_mc": float(tip_std.mean()), "tip_std_mm_mc_p5": float(np.percentile(tip_std, 5)),
            "tip_std_mm_mc_p95": float(np.percentile(tip_std, 95)),
            "voltage_std_v_mc": float(u_std.mean()),
            "peak_voltage_white_noise_v": float(np.max(np.abs(rec.voltage))),
        })
        if isinstance(loop, LinearLoop):
            P = stationary_covariance(loop, cfg.dt, cfg.hold_steps, cfg.noise_variance,
                                      cfg.sensor_noise if noise is not None else 0.0)
            m["tip_std_mm"] = float(math.sqrt(P[0, 0]) * 1e3)
            m["voltage_std_v"] = float(math.sqrt(P[1, 1]))
        else:
            # No Lyapunov equation for a switching loop: its stationary std from long records with their start
            # discarded (2 s records from rest read low, like the linear loops' Monte-Carlo means).
            n_long, n_skip = cfg.steps(STATIONARY_RECORD_S), cfg.steps(STATIONARY_SKIP_S)
            long_seeds = [s + 7_000_003 for s in seeds[:STATIONARY_RECORDS]]
            f_long = held_forces(long_seeds, n_long, cfg.hold_steps, std_F)
            lr = _run(loop, cfg, n_long, force=f_long)
            m["tip_std_mm"] = float(lr.tip[:, n_skip:].std() * 1e3)
            m["voltage_std_v"] = float(lr.voltage[:, n_skip:].std())
            m["stationary_estimate"] = {"records": len(long_seeds), "record_s": STATIONARY_RECORD_S,
                                        "discarded_s": STATIONARY_SKIP_S}
        f, H, coh = h1_estimate(rec.force, rec.tip, cfg.dt, nperseg=nseg_paper, window="boxcar",
                                 noverlap=0)
        sel = f <= 400.0
        entry = {"f_est": f[sel], "H_est": H[sel], "coherence": coh[sel], "record": {
            "t": rec.t, "tip": rec.tip[0], "voltage": rec.voltage[0]}}
        if isinstance(loop, LinearLoop):
            entry["f"] = f_grid
            entry["H"] = analytic_receptance(loop, f_grid)
        res.receptance[name] = entry
        if name != "open" and not estimate_too_short(cfg, float(bm.modal.frequencies_hz[0])):
            m["first_mode_reduction_fft"] = fft_estimator_sensitivity(rec.force, rec.tip, open_rec.force, open_rec.tip,
                                                                      cfg, band1, float(bm.modal.frequencies_hz[0]),
                                                                      fft_cache)
    progress(f"white noise: {len(loops['white-noise'])} loops x {cfg.seeds} records of {cfg.duration:g} s")

    # First-resonance reduction, exact (analytic, linear loops) and as the paper estimated it (2 s FFTs).
    open_exact = peak_db(f_grid, res.receptance["open"]["H"], band1)[0]
    open_est = peak_db(res.receptance["open"]["f_est"], res.receptance["open"]["H_est"], band1)[0]
    too_short = estimate_too_short(cfg, float(bm.modal.frequencies_hz[0]))
    for name in LOOPS[1:]:
        e = res.receptance[name]
        est = peak_db(e["f_est"], e["H_est"], band1)[0]
        m = res.metrics[name]
        m["first_mode_reduction_db_estimated"] = None if too_short else float(open_est - est)
        if too_short:
            m["first_mode_reduction_estimate_note"] = too_short
        # A switching loop has no analytic receptance: its figure is the estimate, and says so.
        exact = "H" in e
        m["first_mode_reduction_db"] = (float(open_exact - peak_db(f_grid, e["H"], band1)[0]) if exact
                                        else m["first_mode_reduction_db_estimated"])
        m["first_mode_reduction_method"] = "exact" if exact else "estimated"
    for name in LOOPS:
        res.metrics[name]["tip_std_ratio"] = res.metrics[name]["tip_std_mm"] / res.metrics["open"]["tip_std_mm"]
    res.metrics["open"]["voltage_std_v"] = 0.0
    res.metrics["open"]["peak_voltage_v"] = 0.0
    for name in LOOPS:
        m = res.metrics[name]
        m["over_voltage_limit"] = bool(max(m.get("peak_voltage_v", 0.0), m.get("peak_voltage_white_noise_v", 0.0))
                                       > cfg.voltage_limit)
    if ambiguities:
        res.ambiguities = ambiguity_readings(bm, cfg, x0)
        res.ambiguities["lqg_sensor_noise"] = lqg_sensor_noise_reading(ss, ctrls["white-noise"], cfg)
        res.ambiguities["cavf_amplitude"] = cavf_amplitude_sweep(ss, ctrls["initial"]["CAVF"], cfg, x0)
        progress("ambiguity readings: R scales, R in the white-noise case, noise sample interval, sensor noise, "
                 "CAVF's amplitude")
    res.model = model_facts(bm)
    res.responses = frequency_responses(ss, ctrls["white-noise"], np.geomspace(1.0, 1000.0, 500))
    res.timings["study_s"] = time.perf_counter() - t_start
    return res


def ambiguity_readings(bm: BeamModel, cfg: StudyConfig, x0) -> dict:
    """The paper's ambiguous values read several ways, each scored by the figures it produces."""
    ss = bm.ss
    quiet = slowest_period_s(ss.omega)
    out = {}
    # 1. Decimal points: R = 15 / 1.5 (output weighting) and R = 30 / 3.0 (state weighting), initial field.
    n_set = cfg.steps(max(cfg.settling_record, cfg.duration))
    rows = []
    base = cfg.designs["initial"]
    for label, Ry, Rx in (("as printed (R = 15, 30)", 15.0, 30.0), ("decimal point lost (R = 1.5, 3.0)", 1.5, 3.0)):
        p = {**base, "LQR-y": {**base["LQR-y"], "R": Ry}, "LQR-x": {**base["LQR-x"], "R": Rx}}
        ctrls = design_scenario(ss, p, cfg)
        row = {"reading": label, "R_y": Ry, "R_x": Rx}
        for name in ("LQR-y", "LQG-y", "LQR-x", "LQG-x"):
            loop = linear_loop(ss, ctrls[name])
            rec = _run(loop, cfg, n_set, x0=x0)
            row[name] = {"settling_5pct_s": settling_time(rec.t, rec.tip[0], 0.05, quiet_s=quiet),
                         "peak_voltage_v": float(np.max(np.abs(rec.voltage[0])))}
        rows.append(row)
    out["initial_R"] = rows
    # 2. White noise: which weighting's R does "R = 1" replace?
    wn = cfg.designs["white-noise"]
    ini = cfg.designs["initial"]
    rows = []
    for label, Ry, Rx in (("R = 1 for both", 1.0, 1.0), ("R = 1 for output weighting only", 1.0, ini["LQR-x"]["R"]),
                          ("R = 1 for state weighting only", ini["LQR-y"]["R"], 1.0)):
        p = {**wn, "LQR-y": {**wn["LQR-y"], "R": Ry}, "LQR-x": {**wn["LQR-x"], "R": Rx}}
        ctrls = design_scenario(ss, p, cfg)
        row = {"reading": label, "R_y": Ry, "R_x": Rx}
        for name in ("LQR-y", "LQG-y", "LQR-x", "LQG-x"):
            P = stationary_covariance(linear_loop(ss, ctrls[name]), cfg.dt, cfg.hold_steps, cfg.noise_variance)
            row[name] = {"tip_std_mm": float(math.sqrt(P[0, 0]) * 1e3), "voltage_std_v": float(math.sqrt(P[1, 1]))}
        rows.append(row)
    out["white_noise_R"] = rows
    # 3. The sample interval of the noise: the open-loop std grows as sqrt(interval); ratios to it do not move.
    rows = []
    ol = open_loop(ss)
    cg = linear_loop(ss, D.cgvf(ss, wn["CGVF"]["gain"]))
    for hold_s in NOISE_HOLD_READINGS_S:
        # A hold is a whole number of sub-steps: of the study's dt when it divides the hold, else of the largest
        # step below dt that does (1.25 ms at dt = 0.1 ms: 13 steps of 96 us, not 12 of 100 us, which would be
        # a 1.2 ms hold).  The loops are continuous, so their exact ZOH covariance is exact at any sub-step.
        m, dt_h = hold_substeps(hold_s, cfg.dt)
        po = stationary_covariance(ol, dt_h, m, cfg.noise_variance)
        pc = stationary_covariance(cg, dt_h, m, cfg.noise_variance)
        rows.append({"hold_s": hold_s, "hold_steps": m, "step_s": dt_h,
                     "open_tip_std_mm": float(math.sqrt(po[0, 0]) * 1e3),
                     "cgvf_tip_std_mm": float(math.sqrt(pc[0, 0]) * 1e3),
                     "cgvf_ratio": float(math.sqrt(pc[0, 0] / po[0, 0]))})
    out["noise_hold"] = rows
    return out


NOISE_HOLD_READINGS_S = (0.5e-3, 1e-3, 1.25e-3, 2e-3)


def hold_substeps(hold_s: float, dt: float) -> tuple:
    """(m, hold_s / m): the fewest sub-steps of at most ``dt`` that make up the hold exactly."""
    ratio = hold_s / dt
    m = int(round(ratio)) if abs(ratio - round(ratio)) <= 1e-9 * ratio else int(math.ceil(ratio))
    if m < 1:
        raise InputError(f"a noise hold of {hold_s:g} s is shorter than the step {dt:g} s")
    return m, hold_s / m


def estimate_too_short(cfg: StudyConfig, f1_hz: float):
    """Why a record of cfg.duration is too short for the FFT estimate of the first resonance (None: it is not):
    one plain FFT per record has bins of 1 / duration, and the peak needs at least two bins below f1."""
    record_s = cfg.steps(cfg.duration) * cfg.dt  # the records are whole hold intervals
    bin_hz = 1.0 / record_s
    if bin_hz > 0.5 * f1_hz:
        return (f"records of {record_s:g} s give FFT bins of {bin_hz:.3g} Hz, wider than half the first natural "
                f"frequency ({0.5 * f1_hz:.3g} Hz): too coarse to estimate the first resonance (records of at least "
                f"{2.0 / f1_hz:.3g} s are needed)")
    return None


def reduction_sensitivity(bm_case: BeamModel, cfg: StudyConfig) -> list:
    """CGVF's figures with the narrow-, the wide-beam and the faces-only wide material constants (the paper does
    not say which; smartbeam.model.materials); ``bm_case`` is the case's own model, reused for its own reduction."""
    from ..model.build import build

    rows = []
    for red in REDUCTIONS:
        bm = bm_case if red == bm_case.case.reduction else build(bm_case.case.with_changes(reduction=red))
        ss = bm.ss
        loop = linear_loop(ss, D.cgvf(ss, cfg.designs["initial"]["CGVF"]["gain"]))
        x0, _, _ = initial_field(bm, cfg)
        rec = _run(loop, cfg, cfg.steps(max(cfg.settling_record, cfg.duration)), x0=x0)
        wl = linear_loop(ss, D.cgvf(ss, cfg.designs["white-noise"]["CGVF"]["gain"]))
        P = stationary_covariance(wl, cfg.dt, cfg.hold_steps, cfg.noise_variance)
        rows.append({"reduction": red, "f1_hz": float(bm.modal.frequencies_hz[0]),
                     "settling_5pct_s": settling_time(rec.t, rec.tip[0], 0.05, quiet_s=slowest_period_s(ss.omega)),
                     "settling_10pct_s": settling_time(rec.t, rec.tip[0], 0.10,
                                                       quiet_s=slowest_period_s(ss.omega)),
                     "peak_voltage_v": float(np.max(np.abs(rec.voltage[0]))),
                     "tip_std_mm": float(math.sqrt(P[0, 0]) * 1e3), "voltage_std_v": float(math.sqrt(P[1, 1]))})
    return rows
