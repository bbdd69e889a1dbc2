"""The controllers on the real beam: the paper's designs and the shipped (robust) ones judged on the truth plant.

The study (smartbeam.studies.study) reproduces the paper: its designs on its 4-mode model, in continuous time.  This
module asks what those designs, and the ones smartbeam ships, do on the beam as built: the discrete loop at the
firmware's rate, closed around the truth plant (every FE mode up to the cut-off, statically corrected for the
rest; smartbeam.pipeline).  Everything is plain data for smartbeam.report.realbeam to tabulate and draw:

* per controller and scenario, the paper's design and the shipped one: verdict and margins on the truth plant
  (smartbeam.analysis.margins), their performance on the (corrected) design plant and on the truth plant -- tip std
  under the white-noise force (exact, from the held-noise Lyapunov equation), 5 % settling time and peak voltage
  of the initial field (unsaturated, as the study) -- and the shipped design's figures against the study's;
* the static actuator-to-sensor coupling by truth cut-off (5, 10, 20 kHz), without and with the correction,
  against the FE static solve, and the shipped designs' margins at each cut-off;
* CGVF on the differentiated sensor: its largest stable gain on the truth plant, continuous (ideal derivative)
  and discrete (the paper's design discretised), against G of the case;
* the effect of a computation delay (1 and 2 samples) on each shipped design's margins, and of ADC/DAC
  quantisation on the tip std (the quantisers are unit gains with a white rounding noise of LSB^2/12: they
  do not move the margins of a linear design, they add a noise floor);
* loop gains at the actuator for the plot.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from ..analysis.gate import GATE_DAMPING, GATE_MIN_DELAY_SAMPLES, GATE_MIN_DISK_ALPHA
from ..analysis.loops import (
    closed_loop,
    controller_matrices,
    loop_response,
    plant_matrices,
    stationary_std,
)
from ..analysis.margins import loop_margins
from ..analysis.stability import check, continuous_truth_growth, is_stable
from ..blas import single_thread
from ..control.metrics import settling_time, slowest_period_s
from ..discrete.contract import Options
from ..discrete.plants import static_gains, truth_plant
from ..ids import CONTROLLER_IDS, ID_PARTS, LAW_LINEAR
from ..pipeline import DiscreteSet

CUTOFFS_HZ = (5_000.0, 10_000.0, 20_000.0)
DELAYS = (1, 2)
QUANT_BITS = 12
SETTLING_RECORD_S = 5.0


# Steps per lifted block of the unforced initial-field record (initial_response): the powers A^0..A^(B-1) of the
# closed loop applied at once, one Python iteration per block instead of per step.
RESPONSE_BLOCK = 50


def initial_response(plant, ctrl, x0: np.ndarray, f0: float, n_steps: int):
    """(tip [m], voltage [V]) of the unsaturated linear loop released from the initial field: plant state x0,
    held input w_{-1} = [0, f0] (smartbeam.pipeline's sampling order), controller state Z0 y_0.

    The loop is unforced, so x_{bB+j} = A^j x_{bB}: the record is computed per block of RESPONSE_BLOCK steps
    (the same numbers as the step-by-step recursion to rounding, ~1e-14 of the record's largest value)."""
    A, _, C = closed_loop(plant, ctrl)
    n_p = A.shape[0] - ctrl.nz
    xs = np.zeros(A.shape[0])
    xs[:plant.nx] = x0
    if np.any(plant.D != 0.0):
        xs[plant.nx + 1] = f0
    y0 = float(plant.C[0] @ x0 + plant.D[0, 1] * f0)
    xs[n_p:] = ctrl.z0 * y0
    B = RESPONSE_BLOCK
    O = np.empty((B, 2, A.shape[0]))   # C A^j, j < B
    Ct = C[:2]
    for j in range(B):
        O[j] = Ct
        Ct = Ct @ A
    AB = np.linalg.matrix_power(A, B)
    nb = -(-n_steps // B)
    X = np.empty((nb, A.shape[0]))
    for b in range(nb):
        X[b] = xs
        xs = AB @ xs
    out = np.einsum("jpn,bn->bjp", O, X).reshape(nb * B, 2)[:n_steps]
    return out[:, 0], out[:, 1]


def quantisation_tip_std(plant, ctrl, hold: int, variance: float, adc_lsb: float, dac_lsb: float) -> float:
    """Tip std [m] with the white rounding noises of an ADC (LSB ``adc_lsb`` [V], on the sensor sample) and a
    DAC (``dac_lsb`` [V], on the applied voltage) added to the force's response: each a white sequence of
    variance LSB^2/12, independent of the signal (the usual model for a quantiser whose input moves by many
    LSBs between samples)."""
    from scipy.linalg import solve_discrete_lyapunov

    A, _, C = closed_loop(plant, ctrl)
    _, Bp, _ = plant_matrices(plant)
    Ak, Bk, _, Dk = controller_matrices(ctrl)
    # ADC noise enters where the controller reads y: through Bk (state) and Dk (voltage -> plant input)
    b_adc = np.concatenate([Bp[:, 0] * Dk[0, 0], Bk[:, 0]])[:, None]
    b_dac = np.concatenate([Bp[:, 0], np.zeros(Ak.shape[0])])[:, None]
    base = stationary_std(plant, ctrl, hold, variance)[0] ** 2
    ct = C[0:1]
    extra = 0.0
    for b, lsb in ((b_adc, adc_lsb), (b_dac, dac_lsb)):
        X = solve_discrete_lyapunov(A, b @ b.T * (lsb * lsb / 12.0))
        extra += (ct @ X @ ct.T).item()
    return math.sqrt(base + extra)


SIGN_LAW_SETTLING_S = 2.5     # initial-field record of the sign law (CAVF settles within 1 s)
SIGN_LAW_RECORDS = 2          # white-noise records of the sign law (no Lyapunov equation for it) ...
SIGN_LAW_RECORD_S = 8.0       # ... this long, the first SIGN_LAW_SKIP_S discarded (as the study's CAVF figures)
SIGN_LAW_SKIP_S = 2.0


def sign_law_records(plant, ctrl, n_steps: int, x0=None, f0: float = 0.0, force=None):
    """(tip [m], applied voltage [V]) records, shape (R, n_steps), of the contract's step (any law, saturated, no
    faults: the records stay in range) closed around ``plant`` in the sampling order of smartbeam.pipeline:
    R = 1 from the initial field (``x0``, held force ``f0``), or one per row of ``force`` (R, n_steps) from rest.

    Run by the compiled firmware loop (smartbeam._firmware.user_closed_loop: the contract's arrays, the
    firmware's own step, ~300x faster than a Python step loop) when the module is there and no record
    faults; otherwise by :func:`sign_law_records_python`, the same loop in numpy.  The two agree to
    rounding (tests/test_simulate.py: identical voltages, tips within 1e-12 of the largest)."""
    from ..compiled import firmware

    fw = firmware()
    if fw is None or ctrl.nz < 1 or plant.n_modes < 1:
        return sign_law_records_python(plant, ctrl, n_steps, x0=x0, f0=f0, force=force)
    k = fw.user_controller(ctrl.F, ctrl.G, ctrl.H, ctrl.J, ctrl.P, ctrl.Q, ctrl.S, ctrl.z0, u_max_v=ctrl.u_max_v,
                           y_max_v=ctrl.y_max_v, rate_hz=ctrl.rate_hz, law=ctrl.law,
                           amplitude_v=ctrl.amplitude_v, on_start_step=ctrl.on_start_step,
                           on_stop_step=ctrl.on_stop_step)
    p = fw.user_plant(plant.blocks_A, plant.blocks_B, plant.C, plant.D, rate_hz=plant.rate_hz)
    rows = [None] if force is None else list(np.asarray(force, dtype=float))
    tip = np.empty((len(rows), n_steps))
    u_rec = np.empty((len(rows), n_steps))
    for r, fr in enumerate(rows):
        k.reset()
        if x0 is not None:
            p.reset(np.asarray(x0, dtype=float), held_f=f0)
        else:
            p.reset()
        _, tip[r], _, u_rec[r], fault = fw.user_closed_loop(k, p, n_steps, forces=fr)
        if np.any(fault):   # out of range: the firmware stops the law; the Python loop is the contract's numbers
            return sign_law_records_python(plant, ctrl, n_steps, x0=x0, f0=f0, force=force)
    return tip, u_rec


def sign_law_records_python(plant, ctrl, n_steps: int, x0=None, f0: float = 0.0, force=None):
    """:func:`sign_law_records` in numpy, one Python iteration per step, vectorised over the R records."""
    Ap, Bp, Cp = plant_matrices(plant)
    R = 1 if force is None else force.shape[0]
    x = np.zeros((R, Ap.shape[0]))
    if x0 is not None:
        x[:, :plant.nx] = x0
        if Ap.shape[0] > plant.nx:
            x[:, plant.nx + 1] = f0
    F, G, H, J_1, P, Q, S = (np.asarray(getattr(ctrl, n), dtype=float) for n in "FGHJPQS")
    J = float(J_1[0])
    z = np.zeros((R, ctrl.nz))
    tip = np.empty((R, n_steps))
    u_rec = np.empty((R, n_steps))
    start, stop = ctrl.on_start_step, ctrl.on_stop_step
    for k in range(n_steps):
        y = x @ Cp[0]
        tip[:, k] = x @ Cp[1]
        if k == 0:
            z = np.outer(y, ctrl.z0)
        zc = z @ F.T + np.outer(y, G)
        v = zc @ H + J * y
        on = k >= start and (stop == -1 or k < stop)
        u = (v if ctrl.law == LAW_LINEAR else ctrl.amplitude_v * np.sign(v)) if on else np.zeros(R)
        u = np.clip(u, -ctrl.u_max_v, ctrl.u_max_v)
        z = zc @ P.T + np.outer(u, Q) + np.outer(y, S)
        fk = force[:, k] if force is not None else 0.0
        x = x @ Ap.T + np.outer(u, Bp[:, 0]) + np.outer(fk, Bp[:, 1]) if force is not None else \
            x @ Ap.T + np.outer(u, Bp[:, 0])
        u_rec[:, k] = u
    return tip, u_rec


def _quiet(plant) -> float:
    """settling_time's quiet time: the period of the plant's slowest mode."""
    return slowest_period_s(2.0 * np.pi * np.asarray(plant.freq_hz))


def _sign_law_perf(plant, ctrl, x0, f0, dset: DiscreteSet, scenario: str, noise: bool = True) -> dict:
    """The sign law's figures of its own scenario (no Lyapunov equation for it): the initial field's 5 % settling
    and peak voltage over SIGN_LAW_SETTLING_S, or the stationary tip std from the white-noise records."""
    from ..control.noise import held_forces

    if scenario == "initial":
        n = int(round(SIGN_LAW_SETTLING_S * plant.rate_hz))
        tip, u = sign_law_records(plant, ctrl, n, x0=x0, f0=f0)
        return {"stable": True, "settling_5pct_s": settling_time(np.arange(n) * plant.ts_s, tip[0], 0.05,
                                                                  quiet_s=_quiet(plant)),
                "peak_voltage_v": float(np.max(np.abs(u)))}
    if not noise:
        return {"stable": True}
    n_long, n_skip = (int(round(v * plant.rate_hz)) for v in (SIGN_LAW_RECORD_S, SIGN_LAW_SKIP_S))
    force = held_forces([7_000_003 + s for s in range(SIGN_LAW_RECORDS)], n_long, dset.noise_hold_steps,
                        dset.noise_std_n)
    tip_n, u_n = sign_law_records(plant, ctrl, n_long, force=force)
    return {"stable": True, "tip_std_mm": float(tip_n[:, n_skip:].std() * 1e3),
            "voltage_std_v": float(u_n[:, n_skip:].std()),
            "estimated": f"{SIGN_LAW_RECORDS} records of {SIGN_LAW_RECORD_S:g} s, first {SIGN_LAW_SKIP_S:g} s "
                         "discarded"}


def _perf(plant, ctrl, x0, f0, dset: DiscreteSet, cfg, n_settle: int) -> dict:
    if not is_stable(plant, ctrl):
        return {"stable": False}
    t = np.arange(n_settle) * plant.ts_s
    tip, u = initial_response(plant, ctrl, x0, f0, n_settle)
    s_tip, s_u, _ = stationary_std(plant, ctrl, dset.noise_hold_steps, cfg.noise_variance)
    return {"stable": True, "settling_5pct_s": settling_time(t, tip, 0.05, quiet_s=_quiet(plant)),
            "peak_voltage_v": float(np.max(np.abs(u))),
            "tip_std_mm": s_tip * 1e3, "voltage_std_v": s_u}


def largest_stable_gain(stable_at, g_lo: float = 1e-8, g_hi: float = 10.0, points: int = 64) -> float:
    """The largest G of [g_lo, g_hi] below which ``stable_at(G)`` holds all the way from g_lo (a log scan, then
    bisection to 1e-4 relative); g_hi if it never fails, 0 if it fails at g_lo."""
    gs = np.geomspace(g_lo, g_hi, points)
    if not stable_at(gs[0]):
        return 0.0
    prev = gs[0]
    for g in gs[1:]:
        if not stable_at(g):
            lo, hi = prev, g
            while hi / lo - 1.0 > 1e-4:
                mid = math.sqrt(lo * hi)
                lo, hi = (mid, hi) if stable_at(mid) else (lo, mid)
            return float(lo)
        prev = g
    return float(g_hi)


def continuous_cgvf_stable(ss_truth, d_su: float, gain: float) -> bool:
    """Whether the paper's ideal CGVF, u = -s G phi_s', is stable on the continuous truth plant whose sensor
    carries the static correction d_su (smartbeam.analysis.stability.continuous_truth_growth)."""
    from ..control.designs import cgvf

    growth = continuous_truth_growth(ss_truth, cgvf(ss_truth, gain), d_su)
    assert growth is not None  # None only for CAVF; a CGVF is linear
    return growth < 0.0


def evaluate(bm, cfg, dset: DiscreteSet, study_metrics: dict | None = None, progress=None) -> dict:
    """Everything of the module docstring for the robust set ``dset`` (smartbeam.pipeline, designs "robust"),
    as JSON-ready plain data.  ``study_metrics``: the continuous study's metrics by loop name (StudyResult
    .metrics) for the shipped designs' comparison; None leaves that column out."""
    from ..model.statespace import state_space
    from ..model.statics import fe_static_gains

    opts = dset.options
    n_settle = int(round(SETTLING_RECORD_S * opts.rate_hz))
    f0 = dset.initial_force_n
    rows = []
    for cid in CONTROLLER_IDS:
        if cid not in dset.controllers:
            continue
        name, scenario = ID_PARTS[cid]
        for kind, ctrl in (("paper", dset.paper.get(cid)), ("shipped", dset.controllers[cid])):
            if ctrl is None:
                continue
            row = {"id": cid, "controller": name, "scenario": scenario, "design": kind,
                   "detune": ctrl.info.get("detune"), "nz": ctrl.nz}
            if ctrl.law == LAW_LINEAR:
                gate = dset.gates.get(cid) if kind == "shipped" else None
                # the gate judged the shipped design on this truth plant already (with the set's delay)
                m = gate.margins if gate is not None and gate.margins.delay_samples == 0 else \
                    loop_margins(dset.truth, ctrl)
                row["truth"] = m.as_dict()
                row["design_plant"] = _perf(dset.design, ctrl, dset.x0_design, f0, dset, cfg, n_settle)
                row["truth_perf"] = _perf(dset.truth, ctrl, dset.x0_truth, f0, dset, cfg, n_settle)
                if kind == "shipped":
                    row["delay"] = {str(N): loop_margins(dset.truth, ctrl, N).as_dict() for N in DELAYS}
                    adc = 2.0 * ctrl.y_max_v / 2 ** QUANT_BITS
                    dac = 2.0 * ctrl.u_max_v / 2 ** QUANT_BITS
                    if row["truth_perf"]["stable"]:
                        row["quantisation"] = {
                            "bits": QUANT_BITS, "adc_lsb_v": adc, "dac_lsb_v": dac,
                            "tip_std_mm": quantisation_tip_std(dset.truth, ctrl, dset.noise_hold_steps,
                                                               cfg.noise_variance, adc, dac) * 1e3}
            else:
                chk = check(dset.truth, ctrl)
                row["truth"] = {"stable": chk.stable, "linear_parts_only": True, "max_radius": chk.max_radius}
                if kind == "shipped":
                    row["design_plant"] = _sign_law_perf(dset.design, ctrl, dset.x0_design, f0, dset, scenario)
                    row["truth_perf"] = _sign_law_perf(dset.truth, ctrl, dset.x0_truth, f0, dset, scenario,
                                                       noise=False)
            if kind == "shipped" and study_metrics is not None and name in study_metrics:
                sm = study_metrics[name]
                row["study"] = {k: sm.get(k) for k in ("settling_5pct_s", "peak_voltage_v", "tip_std_mm")}
                dp = row.get("design_plant", {})
                if dp.get("stable"):
                    figs = ("settling_5pct_s", "peak_voltage_v") if scenario == "initial" else ("tip_std_mm",)
                    row["vs_study"] = {k: (dp[k] / sm[k] - 1.0) if sm.get(k) and k in dp else None for k in figs}
            rows.append(row)
        if progress:
            progress(f"real beam: {cid}")

    # static coupling and the verdicts by cut-off
    G_fe = fe_static_gains(bm.fe)
    cut = []
    for fc in CUTOFFS_HZ:
        # the set's own truth plant at its cut-off; the others rebuilt from the FE model
        pl = dset.truth if fc == opts.truth_cutoff_hz else truth_plant(bm, opts, cutoff_hz=fc)
        G = static_gains(pl)
        entry: dict[str, Any] = {"cutoff_hz": fc, "n_modes": int(pl.n_modes),
                                 "static_uncorrected_v_per_v": float(G[0, 0] - pl.D[0, 0]),
                                 "static_corrected_v_per_v": float(G[0, 0]), "fe_static_v_per_v": float(G_fe[0, 0]),
                                 "controllers": {}}
        for cid, ctrl in dset.controllers.items():
            if ctrl.law == LAW_LINEAR:
                m = loop_margins(pl, ctrl)
                entry["controllers"][cid] = {"stable": m.stable, "disk_alpha": m.disk_alpha,
                                             "delay_margin_samples": m.delay_margin_samples}
        cut.append(entry)
    if progress:
        progress("real beam: static coupling and margins by cut-off")

    # CGVF on the differentiated sensor
    cg: dict[str, Any] = {}
    paper_cgvf = dset.paper.get("cgvf_white_noise") or dset.paper.get("cgvf_initial")
    if paper_cgvf is not None:
        assert dset.truth_modal is not None  # discretise() keeps it in every set
        g0 = float(paper_cgvf.info["gain"])
        ss_t = state_space(dset.truth_modal)
        d_su = float(dset.truth.D[0, 0])
        cg = {"gain": g0,
              "continuous_max_gain": largest_stable_gain(lambda g: continuous_cgvf_stable(ss_t, d_su, g)),
              "continuous_max_gain_uncorrected": largest_stable_gain(
                  lambda g: continuous_cgvf_stable(ss_t, 0.0, g)),
              "discrete_max_gain": largest_stable_gain(
                  lambda g: is_stable(dset.truth, replace(paper_cgvf, H=paper_cgvf.H * (g / g0),
                                                             J=paper_cgvf.J * (g / g0)))),
              "rate_hz": opts.rate_hz, "corner_hz": float(paper_cgvf.info["corner_hz"])}
        # the anti-collocated mode: the truth modes whose actuator-to-sensor residue has the other sign
        mm = dset.truth_modal
        res = mm.c_sens * -mm.b_act
        ref = np.sign(res[0])
        cg["anti_collocated_hz"] = [float(f) for f, r in zip(mm.frequencies_hz, res) if np.sign(r) == -ref]
    if progress:
        progress("real beam: CGVF's largest stable gain")

    # loop gains for the plot (white-noise designs)
    f = np.geomspace(1.0, 0.5 * opts.rate_hz * 0.999, 600)
    th = 2 * np.pi * f * dset.truth.ts_s
    curves = {}
    for cid in ("lqg_x_white_noise", "lqg_y_white_noise", "cgvf_white_noise"):
        if cid not in dset.controllers or cid not in dset.paper:
            continue
        c = {}
        for kind, ctrl in (("paper", dset.paper[cid]), ("shipped", dset.controllers[cid])):
            L = loop_response(dset.truth, ctrl, th)
            # an unstable loop has no disk margin: the figure draws |L| only (issue 15)
            c[kind] = {"abs_L": np.abs(L).tolist(), "stable": bool(is_stable(dset.truth, ctrl)),
                       "disk": (2.0 / np.abs((1 - L) / (1 + L))).tolist()}
        curves[cid] = c
    return {"rate_hz": opts.rate_hz, "truth_cutoff_hz": opts.truth_cutoff_hz, "design_modes": dset.design.n_modes,
            "residual_damping": float(bm.case.residual_damping), "truth_modes_hz": dset.truth.freq_hz.tolist(),
            "truth_kinds": list(dset.truth.kinds), "gate": {"min_disk_alpha": GATE_MIN_DISK_ALPHA,
                                                             "min_delay_samples": GATE_MIN_DELAY_SAMPLES,
                                                             "damping": list(GATE_DAMPING)},
            "rows": rows, "cutoffs": cut, "cgvf": cg, "loop_gain": {"f_hz": f.tolist(), "curves": curves},
            "static_fe": G_fe.tolist(), "design_D": dset.design.D.tolist(), "truth_D": dset.truth.D.tolist(),
            "rig": rig_evaluate(bm, cfg, dset, study_metrics) if dset.rig is not None else None}


def _study_figure(study_metrics: dict | None, name: str, key: str) -> float | None:
    """The continuous study's figure that :func:`performance`'s ``key`` is compared with: the loop's 5 % settling
    (initial-field design) or its stationary tip std over the open loop's (white-noise design); None without the
    study's metrics or when the study did not settle."""
    if not study_metrics or name not in study_metrics:
        return None
    m = study_metrics[name]
    if key == "tip_std_ratio":
        return float(m["tip_std_mm"] / study_metrics["open"]["tip_std_mm"]) if "open" in study_metrics else None
    v = m.get(key)
    return float(v) if v is not None and math.isfinite(v) else None


def rig_evaluate(bm, cfg, dset: DiscreteSet, study_metrics: dict | None = None) -> dict:
    """The rig designs' part of the report (issue 15): the electronics, per linear controller its method, the
    rig gate's points (margins by residual damping and by frequency scale), its performance on the rig truth
    against the continuous study, and the actuator-to-sensor response of the design and the truth plants."""
    from dataclasses import asdict

    from ..analysis.loops import plant_response

    rt = dset.rig
    gt = dset.gate_truth
    # evaluate() calls this for a rig set only, and discretise_rig sets both
    assert rt is not None and gt is not None, "rig_evaluate needs a DiscreteSet from discretise_rig"
    fw = dset.truth
    out: dict[str, Any] = {"rig": asdict(rt.rig), "truth_blocks": int(gt.n_modes),
           "truth_fe_modes": int(rt.mm.n_modes), "firmware_blocks": int(fw.n_modes) if fw is not None else None,
           "static_residual_v_per_v": float(rt.D_static[0, 0]), "controllers": {}}
    for cid, ctrl in dset.controllers.items():
        if ctrl.law != LAW_LINEAR:
            continue
        g = dset.gates[cid]
        pts = [{"label": p.label, "zeta": p.zeta, "freq_scale": p.freq_scale, **p.margins.as_dict(),
                "gains_stable": {str(k): v for k, v in p.gains_stable.items()}} for p in g.points]
        perf = performance(dset, cfg, ctrl)
        name, scenario = ID_PARTS[cid]
        key = "settling_5pct_s" if scenario == "initial" else "tip_std_ratio"
        ref = _study_figure(study_metrics, name, key)
        out["controllers"][cid] = {"method": ctrl.info.get("method"), "nz": ctrl.nz, "passed": g.passed,
                                   "failures": list(g.failures), "points": pts, "performance": perf,
                                   "study_figure": key, "study_value": ref,
                                   "vs_study": perf.get(key, math.nan) / ref - 1.0
                                   if perf.get("stable") and ref else None}
    out["ppf"] = ppf_reference(bm, cfg, dset)
    f = np.geomspace(0.1, 0.5 * dset.options.rate_hz * 0.999, 1500)
    th = 2 * np.pi * f * dset.truth.ts_s
    Pd = plant_response(dset.design, th)
    Pt = plant_response(gt, th)
    out["bode"] = {"f_hz": f.tolist(), "design_abs": np.abs(Pd).tolist(), "truth_abs": np.abs(Pt).tolist(),
                   "design_deg": np.degrees(np.unwrap(np.angle(Pd))).tolist(),
                   "truth_deg": np.degrees(np.unwrap(np.angle(Pt))).tolist(),
                   "truth_modes_hz": rt.mm.frequencies_hz.tolist(), "truth_kinds": list(rt.mm.kinds)}
    return out


# The classical reference beside the shipped designs (issue 15): PPF on mode 1, tuned by hand on the built-in case
# (a filter at 1.2 f_1 with damping 0.2, the gain the x2 actuator check leaves).
PPF_TUNING = {"gain": 12.0, "f_ratio": 1.2, "zeta_f": 0.2}


def ppf_reference(bm, cfg, dset: DiscreteSet) -> dict:
    """PPF on mode 1 (smartbeam.discrete.resonant, :data:`PPF_TUNING`) judged by the rig gate on the set's plants
    and measured as the shipped designs are (:func:`performance`)."""
    from ..analysis.gate import plant_cache, rig_gate
    from ..discrete.resonant import ppf

    assert dset.rig is not None, "ppf_reference needs a DiscreteSet from discretise_rig"
    ctrl = ppf(bm, cfg, dset.options.rate_hz, cid="ppf", name="PPF", scenario="initial",
               y_max=dset.sensor_range["y_max_v"], **PPF_TUNING)
    plants = dset.gate_plants if dset.gate_plants is not None else plant_cache(dset.rig)
    g = rig_gate(plants, ctrl, float(bm.case.residual_damping))
    nom = g.points[0].margins
    return {"method": ctrl.info["method"], "nz": ctrl.nz, "passed": g.passed, "failures": list(g.failures),
            "disk_alpha": nom.disk_alpha if nom.stable else 0.0, "performance": performance(dset, cfg, ctrl)}


def real_beam(bm, cfg, study_metrics: dict | None = None, progress=None) -> dict:
    """:func:`evaluate` of the case's default (robust) designs at the default rate and cut-off: the study
    report's section on the real beam.  BLAS is limited to one thread (small dense problems)."""
    from ..pipeline import discretise

    with single_thread():
        dset = discretise(bm, cfg, Options())
        if progress:
            progress("real beam: shipped designs discretised and gated")
        return evaluate(bm, cfg, dset, study_metrics, progress)


# --------------------------------------------------------------------------------------------------------------
# The figures issue 15 compares with the continuous study
# --------------------------------------------------------------------------------------------------------------

RIG_SETTLING_RECORD_S = 5.0


def _open_loop(rate_hz: float):
    from ..discrete.contract import DiscreteController
    from ..ids import LAW_LINEAR

    z = np.zeros(1)
    return DiscreteController(id="open", name="open", scenario="", rate_hz=rate_hz, law=LAW_LINEAR, amplitude_v=0.0,
                              on_start_step=0, on_stop_step=-1, u_max_v=1.0, y_max_v=1.0, F=np.eye(1), G=z, H=z,
                              J=z, P=np.zeros((1, 1)), Q=z, S=z)


def performance(dset, cfg, ctrl, plant=None, x0=None) -> dict:
    """The figures issue 15 compares with the continuous study, of the linear ``ctrl`` on ``plant`` (default the
    set's truth, at the case's damping): the 5 % settling time of the tip released from the initial field
    (unsaturated, as the study), its peak voltage, and the stationary tip std under the white-noise force over
    the open loop's (exact: the held-noise Lyapunov equation)."""
    from ..analysis.loops import stationary_std
    from ..analysis.stability import is_stable

    if plant is None:       # the rig truth the gate judged (rig designs), else the set's truth
        plant, x0 = (dset.gate_truth, dset.x0_gate_truth) if dset.gate_truth is not None else (dset.truth, dset.x0_truth)
    if not is_stable(plant, ctrl):
        return {"stable": False}
    n = int(round(RIG_SETTLING_RECORD_S * plant.rate_hz))
    tip, u = initial_response(plant, ctrl, x0, dset.initial_force_n, n)
    s = stationary_std(plant, ctrl, dset.noise_hold_steps, cfg.noise_variance)
    s0 = stationary_std(plant, _open_loop(plant.rate_hz), dset.noise_hold_steps, cfg.noise_variance)
    if not (np.isfinite(s[0]) and np.isfinite(s0[0])):
        raise FloatingPointError(f"{ctrl.id}: the held-noise Lyapunov equation gave no finite tip std")
    settle = settling_time(np.arange(n) * plant.ts_s, tip, 0.05, quiet_s=_quiet(plant))
    return {"stable": True, "settling_5pct_s": settle,
            "peak_voltage_v": float(np.max(np.abs(u))), "tip_std_mm": float(s[0] * 1e3),
            "open_tip_std_mm": float(s0[0] * 1e3), "tip_std_ratio": float(s[0] / s0[0]), "voltage_std_v": float(s[1])}
