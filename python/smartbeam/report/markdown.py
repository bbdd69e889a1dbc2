"""report.md: every figure of case-study.md beside the paper's, the sensitivities and the evidence."""

from __future__ import annotations

import math

import numpy as np

from ..control.studyconfig import LOOPS
from ..studies.study import PAPER, StudyResult
from .figures import LABELS, PAPER_FIGURES


def _fmt(v, nd=3):
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "> record"
    return f"{v:.{nd}g}" if abs(v) < 1000 else f"{v:.0f}"


def _record_s(cfg) -> float:
    """The white-noise records' length: cfg.duration rounded up to whole hold intervals, as the study runs them."""
    return cfg.steps(cfg.duration) * cfg.dt


def _labels(cfg) -> dict:
    """LABELS with the record length of this run in the reduction's label."""
    out = dict(LABELS)
    out["first_mode_reduction_db"] = (f"first-resonance reduction (estimated from {_record_s(cfg):g} s FFTs, as the "
                                      "paper)", "dB")
    return out


def _nearest_hold(res: StudyResult, mm: float):
    """The noise-hold reading whose open-loop tip std is nearest ``mm`` (None without the readings)."""
    rows = (res.ambiguities or {}).get("noise_hold") or []
    return min(rows, key=lambda r: abs(r["open_tip_std_mm"] - mm)) if rows else None


def _reasons(res: StudyResult, extra: dict) -> dict:
    """Why a figure of ours differs from the paper's by more than ~15 %, per (figure, loop).  Each reason points to
    evidence the report itself prints (the sensitivity tables below the comparison), and every number in it is
    this run's.  They explain our model of the paper's beam against the paper: another beam gets none."""
    if not extra.get("builtin", True):
        return {}
    cfg = res.cfg
    ini = cfg.designs["initial"]
    off = ini["CAVF"]["off"]
    zeta1 = extra.get("damping", [math.nan])[0]
    g = cfg.designs["white-noise"]["CGVF"]["gain"]
    r = {
        ("settling_5pct_s", "CGVF"): "coupling: the narrow-beam constants give a weaker actuator/sensor pair than the "
                                     "paper's model; the wide-beam reading (table 'Beam reduction') settles faster",
        ("settling_10pct_s", "CGVF"): "as the 5 % figure: coupling strength (see 'Beam reduction')",
        ("settling_5pct_s", "LQG-y"): f"our Kalman filter (q = {cfg.plant_noise:g} N^2, V = {cfg.sensor_noise:g} V^2) "
                                      "converges within a few cycles, so LQG-y follows LQR-y; the paper's slower LQG-y "
                                      "suggests a slower estimator (unstated initial estimate or noise scaling)",
        ("settling_5pct_s", "LQR-x"): "within the spread of the R readings; see 'R in the initial-field case'",
        ("settling_5pct_s", "LQG-x"): "within the spread of the R readings; see 'R in the initial-field case'",
        ("voltage_std_v", "CGVF"): f"coupling: a weaker sensor reads a smaller voltage rate, so G = {g:g} commands less",
        ("voltage_std_v", "LQG-y"): "the estimator: our LQG-y uses less voltage than LQR-y, the paper's more"
                                    if res.metrics["LQG-y"]["voltage_std_v"] < res.metrics["LQR-y"]["voltage_std_v"]
                                    else "the estimator: our LQG-y's voltage against LQR-y's differs from the paper's",
    }
    if math.isfinite(off):
        r[("settling_5pct_s", "CAVF")] = (f"CAVF acts only for {off:g} s: after that the free first mode decays at "
                                          f"{zeta1 * 100:.3g} %, so the settling time is set by the amplitude left at "
                                          f"{off:g} s, i.e. by the coupling")
        r[("settling_10pct_s", "CAVF")] = f"as the 5 % figure: the amplitude left when CAVF switches off at {off:g} s"
    paper_open = PAPER["tip_std_mm"]["open"]
    near = _nearest_hold(res, paper_open)
    hold_note = (f" ({near['hold_s'] * 1e3:g} ms would give {near['open_tip_std_mm']:.3f} mm)"
                 if near is not None and abs(near["hold_s"] - cfg.noise_hold) > 1e-12 else "")
    r[("tip_std_mm", "open")] = (f"the paper's {paper_open:g} mm is one 2 s record (which scatters: our "
                                 f"{cfg.duration:g} s records spread over {_fmt(res.metrics['open']['tip_std_mm_mc_p5'])}-"
                                 f"{_fmt(res.metrics['open']['tip_std_mm_mc_p95'])} mm, 5-95 %); ours is the exact "
                                 f"stationary value for {cfg.noise_hold * 1e3:g} ms noise samples, whose interval the "
                                 f"paper does not give{hold_note}; compare the ratios to the open loop")
    return r


def _closest(rows, pairs, what) -> str:
    """Which reading of an ambiguity is nearest the paper: mean relative difference of its (ours, paper) pairs."""
    scores = []
    for r in rows:
        d = [abs(o - p) / p for o, p in pairs(r) if o is not None and math.isfinite(o)]
        scores.append(float(np.mean(d)) if d else math.inf)
    best = int(np.argmin(scores))
    others = ", ".join(f"{r['reading']}: {sc * 100:.0f} %" for r, sc in zip(rows, scores))
    return (f"Nearest the paper's {what}: **{rows[best]['reading']}** (mean difference from the paper; {others}).")


def _reduction_reason(m: dict, paper: float, cfg, f1_hz: float, zeta1: float) -> str:
    """Why a first-resonance reduction differs: the estimate's resolution, with our two values as evidence."""
    ex, est = m.get("first_mode_reduction_db"), m.get("first_mode_reduction_db_estimated")
    if est is None or ex is None:
        return m.get("first_mode_reduction_estimate_note", "no estimate")
    where = ("lies between them" if min(ex, est) <= paper <= max(ex, est) else
             "is below both: our loop damps the first mode more than the paper's, or its estimate smoothed the "
             "peaks more" if paper < min(ex, est) else "is above both")
    bin_hz, band = 1.0 / _record_s(cfg), 2.0 * zeta1 * f1_hz
    cmp = "wider than" if bin_hz > band else "narrower than"
    return (f"the way of estimating moves this figure: exact (analytic receptance) {ex:.1f} dB, estimated as the "
            f"paper did (plain {_record_s(cfg):g} s FFTs, {bin_hz:.3g} Hz bins {cmp} the first mode's {band:.2g} Hz "
            f"half-power band) {est:.1f} dB; the paper's figure {where}")


def _fmt(v, nd=3):
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "> record"
    return f"{v:.{nd}g}" if abs(v) < 1000 else f"{v:.0f}"


def _markdown(res: StudyResult, extra: dict) -> str:
    cfg = res.cfg
    L = []
    L.append("# smartbeam control study: the case of Vasques & Dias Rodrigues (2006) reproduced\n")
    L.append(f"Case: {extra.get('case_name', '')} ({extra.get('case_source', '')}); "
             f"{extra.get('reduction', '')}-beam material constants; simulation step {cfg.dt:g} s; "
             f"white noise: variance {cfg.noise_variance:g} N^2 held over {cfg.noise_hold:g} s, "
             f"{cfg.seeds} records of {_record_s(cfg):g} s (seeds {cfg.first_seed}..{cfg.first_seed + cfg.seeds - 1}); "
             f"saturation {'on at +/-%g V' % cfg.voltage_limit if cfg.saturate else 'off (as in the paper)'}.\n")
    L.append("## Natural frequencies (sensor open-circuit)\n")
    L.append("| mode | f [Hz] | damping ratio |\n| --- | --- | --- |")
    for i, f in enumerate(res.frequencies_hz):
        L.append(f"| {i + 1} | {f:.3f} | {extra['damping'][i]:.4f} |")
    L.append("\nThe paper does not print its frequencies.\n")
    L.append("## Our figures beside the paper's\n")
    if not extra.get("builtin", True):
        L.append("*This is not the paper's beam: the paper's figures are shown for orientation only.*\n")
    L.append("![comparison](comparison_with_paper.png)\n")
    L.append("| figure | loop | paper | smartbeam | difference | why, where above 15 % |\n| --- | --- | --- | --- | --- | --- |")
    reasons = _reasons(res, extra)
    f1, zeta1 = res.frequencies_hz[0], extra.get("damping", [math.nan])[0]
    for key, (lab, unit) in _labels(cfg).items():
        for name in LOOPS:
            if name not in PAPER[key]:
                continue
            p = PAPER[key][name]
            # The paper estimated its reductions from FFTs of 2 s records: compare like with like.
            ours = res.metrics[name].get(key + "_estimated" if key == "first_mode_reduction_db" else key)
            if ours is None or math.isinf(ours):
                diff = "-"
                why = (res.metrics[name].get("first_mode_reduction_estimate_note", "record too short")
                       if key == "first_mode_reduction_db" else "record too short")
            else:
                rel = (ours - p) / p
                diff = f"{rel * 100:+.0f} %"
                why = ""
                if abs(rel) > 0.15:
                    why = (_reduction_reason(res.metrics[name], p, cfg, f1, zeta1) if key == "first_mode_reduction_db"
                           else reasons.get((key, name), ""))
            L.append(f"| {lab} [{unit}] | {name} | {p:g} | {_fmt(ours)} | {diff} | {why} |")
    L.append("\nRatios to the open loop (white noise, tip std): " + ", ".join(
        f"{n} {res.metrics[n]['tip_std_mm'] / res.metrics['open']['tip_std_mm']:.2f} (paper "
        f"{PAPER['tip_std_mm'][n] / PAPER['tip_std_mm']['open']:.2f})" for n in LOOPS[1:]) + ".\n")
    L.append("## Every loop\n")
    L.append(f"| loop | settling 5 % [s] | settling 10 % [s] | peak V, initial | tip std exact [mm] | tip std "
             f"{cfg.duration:g} s records [mm] (5-95 %) | voltage std [V] | peak V, white noise | reduction exact [dB] | "
             f"reduction {cfg.duration:g} s FFT [dB] | > limit |")
    L.append("| --- " * 11 + "|")
    for n in LOOPS:
        m = res.metrics[n]
        L.append(f"| {n} | {_fmt(m['settling_5pct_s'])} | {_fmt(m['settling_10pct_s'])} | {_fmt(m['peak_voltage_v'])} | "
                 f"{_fmt(m['tip_std_mm'])} | {_fmt(m['tip_std_mm_mc'])} ({_fmt(m['tip_std_mm_mc_p5'])}-"
                 f"{_fmt(m['tip_std_mm_mc_p95'])}) | {_fmt(m['voltage_std_v'])} | "
                 f"{_fmt(m.get('peak_voltage_white_noise_v'))} | "
                 f"{_fmt(m.get('first_mode_reduction_db') if m.get('first_mode_reduction_method') == 'exact' else None)} | "
                 f"{_fmt(m.get('first_mode_reduction_db_estimated'))} | {'**yes**' if m['over_voltage_limit'] else 'no'} |")
    est = next((res.metrics[n]["stationary_estimate"] for n in LOOPS if "stationary_estimate" in res.metrics[n]), None)
    if est is not None:
        L.append(f"\nCAVF is not linear: its std is estimated from {est['records']} records of {est['record_s']:g} s "
                 f"with their first {est['discarded_s']:g} s discarded (stationary, like the Lyapunov values of the "
                 f"linear loops), its reduction from the records.")
    note = res.metrics["CGVF"].get("first_mode_reduction_estimate_note")
    if note:
        L.append(f"\n**No FFT estimates in this run**: {note}.")
    L.append(f"\nLoops whose voltage exceeds {cfg.voltage_limit:g} V are flagged: the paper's runs are "
             f"unsaturated, and so are ours {'unless saturation is on (it is here)' if cfg.saturate else 'by default'}.\n")
    L.append(f"Initial field: the tip force {res.initial_force:.4f} N gives {cfg.initial_tip * 1e3:g} mm in the full FE "
             f"model; its projection on the {len(res.frequencies_hz)} modes gives {res.x0_tip * 1e3:.4f} mm at the tip "
             f"(the truncated modes carry the rest of the static shape).\n")
    L.append("## Figures\n")
    for f, cap in (("fig3_initial_velocity_feedback.png", "Fig. 3: initial field, CGVF and CAVF"),
                   ("fig4_initial_optimal.png", "Fig. 4: initial field, LQR and LQG"),
                   ("fig5_white_noise_velocity_feedback.png", "Fig. 5: white noise, CGVF and CAVF"),
                   ("fig6_white_noise_optimal.png", "Fig. 6: white noise, LQR and LQG"),
                   ("fig7_receptance_velocity_feedback.png", "Fig. 7: receptance, CGVF and CAVF"),
                   ("fig8_receptance_output_weighting.png", "Fig. 8: receptance, output weighting"),
                   ("fig9_receptance_state_weighting.png", "Fig. 9: receptance, state weighting")):
        L.append(f"### {cap}\n\n![{cap}]({f})\n")
    L.append("Receptances: H1 = S_Fx/S_FF from the white-noise records, one plain (rectangular-window) FFT per record "
             f"({1 / _record_s(cfg):.3g} Hz bins), averaged over the {cfg.seeds} records; the analytic receptance of each "
             "linear loop is overlaid.\n")
    L.append("## Closed-loop poles\n")
    for sc in ("initial", "white-noise"):
        L.append(f"### {sc}\n")
        L.append("| loop | poles: frequency [Hz] / damping ratio |\n| --- | --- |")
        for n, rows in res.poles[sc].items():
            L.append(f"| {n} | " + "; ".join(f"{r['frequency_hz']:.2f} / {r['damping']:.4f}" for r in rows) + " |")
        L.append("")
    a = res.ambiguities
    if a:
        L.append("## The paper's ambiguities: the readings and the evidence\n")
        L.append("### R in the initial-field case (decimal points)\n")
        L.append("| reading | LQR-y 5 % [s] | LQG-y 5 % [s] | LQR-x 5 % [s] | LQG-x 5 % [s] | peak V LQR-y / LQG-y / LQR-x / LQG-x |")
        L.append("| --- | --- | --- | --- | --- | --- |")
        for r in a["initial_R"]:
            L.append(f"| {r['reading']} | {_fmt(r['LQR-y']['settling_5pct_s'])} | {_fmt(r['LQG-y']['settling_5pct_s'])} | "
                     f"{_fmt(r['LQR-x']['settling_5pct_s'])} | {_fmt(r['LQG-x']['settling_5pct_s'])} | "
                     + " / ".join(_fmt(r[n]['peak_voltage_v']) for n in ("LQR-y", "LQG-y", "LQR-x", "LQG-x")) + " |")
        L.append("| paper | 0.49 | 0.89 | 0.34 | 0.34 | LQG-y 'too high', LQR-x 'inadmissible', LQG-x lower |\n")
        L.append(_closest(a["initial_R"], lambda r: [(r[n]["settling_5pct_s"], PAPER["settling_5pct_s"][n])
                                                     for n in ("LQR-y", "LQG-y", "LQR-x", "LQG-x")], "5 % settling times")
                 + f" This case uses R = {cfg.designs['initial']['LQR-y']['R']:g} (output) and "
                 f"{cfg.designs['initial']['LQR-x']['R']:g} (state weighting). The paper's voltage remarks, with this "
                 f"case's peaks: LQG-y 'too high' ({_fmt(res.metrics['LQG-y']['peak_voltage_v'])} V), LQR-x "
                 f"'inadmissible' ({_fmt(res.metrics['LQR-x']['peak_voltage_v'])} V), LQG-x lower "
                 f"({_fmt(res.metrics['LQG-x']['peak_voltage_v'])} V).\n")
        L.append("### R in the white-noise case\n")
        L.append("| reading | LQR-y std mm / V | LQG-y std mm / V | LQR-x std mm / V | LQG-x std mm / V |\n| --- | --- | --- | --- | --- |")
        for r in a["white_noise_R"]:
            L.append(f"| {r['reading']} | " + " | ".join(
                f"{r[n]['tip_std_mm']:.3f} / {r[n]['voltage_std_v']:.1f}" for n in ("LQR-y", "LQG-y", "LQR-x", "LQG-x")) + " |")
        L.append("| paper | 0.26 / 97.4 | 0.28 / 118 | 0.16 / 80 | 0.20 / 72 |\n")
        L.append(_closest(a["white_noise_R"], lambda r: [(r[n][k], PAPER[k2][n]) for n in ("LQR-y", "LQG-y", "LQR-x", "LQG-x")
                                                         for k, k2 in (("tip_std_mm", "tip_std_mm"),
                                                                       ("voltage_std_v", "voltage_std_v"))],
                          "standard deviations")
                 + f" This case uses R = {cfg.designs['white-noise']['LQR-y']['R']:g} (output) and "
                 f"{cfg.designs['white-noise']['LQR-x']['R']:g} (state weighting).\n")
        L.append("### Sample interval of the white noise\n")
        L.append("| held over [s] | open-loop tip std [mm] | CGVF tip std [mm] | CGVF / open |\n| --- | --- | --- | --- |")
        for r in a["noise_hold"]:
            L.append(f"| {r['hold_s']:g} | {r['open_tip_std_mm']:.3f} | {r['cgvf_tip_std_mm']:.3f} | {r['cgvf_ratio']:.3f} |")
        L.append(f"\nThis case holds the noise over {cfg.noise_hold:g} s. The standard deviations scale with the square "
                 f"root of the interval and their ratios do not move, so the interval only sets the scale; the paper's "
                 f"{PAPER['tip_std_mm']['open']:g} mm is one 2 s record, and our {cfg.duration:g} s records spread over "
                 f"{_fmt(res.metrics['open']['tip_std_mm_mc_p5'])}-{_fmt(res.metrics['open']['tip_std_mm_mc_p95'])} mm "
                 f"(5-95 %).\n")
    red = extra.get("reduction_sensitivity")
    if red:
        L.append("### Beam reduction of the material constants\n")
        L.append("| reduction | f1 [Hz] | CGVF 5 % [s] | CGVF 10 % [s] | CGVF peak V | CGVF tip std [mm] | CGVF voltage std [V] |\n| --- | --- | --- | --- | --- | --- | --- |")
        for r in red:
            L.append(f"| {r['reduction']} | {r['f1_hz']:.3f} | {_fmt(r['settling_5pct_s'])} | {_fmt(r['settling_10pct_s'])} | "
                     f"{_fmt(r['peak_voltage_v'])} | {_fmt(r['tip_std_mm'])} | {_fmt(r['voltage_std_v'])} |")
        L.append("| paper | - | 0.5 | 0.38 | - | 0.26 | 79.6 |\n")
        pairs = (("settling_5pct_s", PAPER["settling_5pct_s"]["CGVF"]), ("settling_10pct_s", PAPER["settling_10pct_s"]["CGVF"]),
                 ("tip_std_mm", PAPER["tip_std_mm"]["CGVF"]), ("voltage_std_v", PAPER["voltage_std_v"]["CGVF"]))
        inside = [k for k, p in pairs if min(red[0][k], red[-1][k]) <= p <= max(red[0][k], red[-1][k])]
        verdict = ("the two bracket all four of its CGVF figures" if len(inside) == len(pairs) else
                   f"the two bracket {len(inside)} of its four CGVF figures"
                   + (f" ({', '.join(inside)})" if inside else ""))
        L.append(f"The paper does not say which reduction it used; {verdict}. This case uses the "
                 f"{extra.get('reduction', '?')} reduction.\n")
    if extra.get("real_beam"):
        from .realbeam import markdown as real_beam_markdown

        L.append(real_beam_markdown(extra["real_beam"]))
    L.append(f"\nRun time: {res.timings.get('study_s', 0):.1f} s for the study, "
             f"{extra.get('total_s', 0):.1f} s with the figures.\n")
    return "\n".join(L)


