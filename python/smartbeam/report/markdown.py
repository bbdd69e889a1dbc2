"""report.md: every figure of case-study.md beside the paper's, the sensitivities and the evidence."""

from __future__ import annotations

import math

import numpy as np

from ..control.studyconfig import LOOPS
from ..studies.study import PAPER, StudyResult
from .figures import LABELS, PAPER_FIGURES
from .modelfigs import BODE_FIGURE, CAVF_FIGURE, MODEL_FIGURE
from .reasons import reasons, record_s, reduction_reason
from .sections import model_section, readings_sections


def _fmt(v, nd=3):
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "> record"
    return f"{v:.{nd}g}" if abs(v) < 1000 else f"{v:.0f}"


def _record_s(cfg) -> float:
    return record_s(cfg)


def _labels(cfg) -> dict:
    """LABELS with the record length of this run in the reduction's label ("as the paper" only for its 2 s)."""
    out = dict(LABELS)
    rs = _record_s(cfg)
    out["first_mode_reduction_db"] = (f"first-resonance reduction (estimated from {rs:g} s FFTs"
                                      + (", as the paper)" if abs(rs - 2.0) < 1e-9 else ")"), "dB")
    return out


def _reasons(res: StudyResult, extra: dict) -> dict:
    return reasons(res, extra)


def _closest(rows, pairs, what) -> str:
    """Which reading of an ambiguity is nearest the paper: mean relative difference of its (ours, paper) pairs."""
    scores = []
    for r in rows:
        d = [abs(o - p) / p for o, p in pairs(r) if o is not None and math.isfinite(o)]
        scores.append(float(np.mean(d)) if d else math.inf)
    best = int(np.argmin(scores))
    others = ", ".join(f"{r['reading']}: {sc * 100:.0f} %" for r, sc in zip(rows, scores))
    return (f"Nearest the paper's {what}: **{rows[best]['reading']}** (mean difference from the paper; {others}).")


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
    L.extend(model_section(res, extra))
    L.append("## Our figures beside the paper's\n")
    if not extra.get("builtin", True):
        L.append("*This is not the paper's beam: the paper's figures are shown for orientation only.*\n")
    L.append("![comparison](comparison_with_paper.png)\n")
    L.append("| figure | loop | paper | smartbeam | difference | why, where above 15 % |\n| --- | --- | --- | --- | --- | --- |")
    reasons_ = _reasons(res, extra)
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
                if abs(rel) > 0.15 and extra.get("builtin", True):   # another beam: no explanations
                    why = (reduction_reason(res.metrics[name], p, cfg, f1, zeta1) if key == "first_mode_reduction_db"
                           else reasons_.get((key, name), ""))
            L.append(f"| {lab} [{unit}] | {name} | {p:g} | {_fmt(ours)} | {diff} | {why} |")
    for name in LOOPS[1:]:
        mm = res.metrics[name]
        p = PAPER["tip_std_mm"][name] / PAPER["tip_std_mm"]["open"]
        r = mm["tip_std_ratio"]
        L.append(f"| tip std / open loop, white noise [1] | {name} | {p:.2f} | {r:.2f} [{mm['tip_std_ratio_mc_p5']:.2f}, "
                 f"{mm['tip_std_ratio_mc_p95']:.2f}] | {(r - p) / p * 100:+.0f} % | "
                 f"{reasons_.get(('tip_std_mm', name), '') if abs(r - p) / p > 0.15 else ''} |")
    L.append(f"\nThe tip-std ratios are the exact stationary ratios (CAVF: from its long records); in square brackets the 5-95 % "
             f"range of the ratio record by record over the {cfg.seeds} records of {_record_s(cfg):g} s (the same "
             f"force in both loops), the spread of a single-record figure such as the paper's.  The absolute stds "
             f"depend on the noise's sample interval, which the paper does not give; the ratios do not.\n")
    L.append("### Beyond the paper's figures\n")
    L.append("| loop | peak V, initial | peak V, white noise | reduction exact [dB] | > limit |\n| --- | --- | --- | --- | --- |")
    for n in LOOPS:
        mm = res.metrics[n]
        L.append(f"| {n} | {_fmt(mm['peak_voltage_v'])} | {_fmt(mm.get('peak_voltage_white_noise_v'))} | "
                 f"{_fmt(mm.get('first_mode_reduction_db') if mm.get('first_mode_reduction_method') == 'exact' else None)} | "
                 f"{'**yes**' if mm['over_voltage_limit'] else 'no'} |")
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
    for f, cap in PAPER_FIGURES:
        L.append(f"### {cap}\n\n![{cap}]({f})\n")
    L.append(f"Figs. 3-6 on the paper's axes (+-1.5 mm, +-500 V); Figs. 3-4 with the 5 % and 10 % settling bands of "
             f"the initial tip ({res.x0_tip * 1e3:.3g} mm) and CAVF's switch-off.\n")
    L.append(f"![Frequency responses]({BODE_FIGURE})\n")
    L.append("Receptances: H1 = S_Fx/S_FF from the white-noise records, one plain (rectangular-window) FFT per record "
             f"({1 / _record_s(cfg):.3g} Hz bins); the cross and auto spectra are summed over the {cfg.seeds} records "
             "and then divided (the ratio of averaged spectra, not the mean of per-record ratios: table 'The FFT "
             "estimate'); the analytic receptance of each linear loop is overlaid.\n")
    L.append("## Closed-loop poles\n")
    L.append("| loop | scenario | poles: frequency [Hz] / damping ratio |\n| --- | --- | --- |")
    for n in LOOPS:
        ri, rw = res.poles["initial"].get(n), res.poles["white-noise"].get(n)
        fmt = lambda rows: "; ".join(f"{r['frequency_hz']:.2f} / {r['damping']:.4f}" for r in rows)  # noqa: E731
        if ri is not None and rw is not None and fmt(ri) == fmt(rw):
            L.append(f"| {n} | both | {fmt(ri)} |")
            continue
        for sc, rows in (("initial", ri), ("white noise", rw)):
            if rows is not None:
                L.append(f"| {n} | {sc} | {fmt(rows)} |")
    L.append("")
    L.extend(readings_sections(res, extra))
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
        L.append(f"| paper | - | {PAPER['settling_5pct_s']['CGVF']:g} | {PAPER['settling_10pct_s']['CGVF']:g} | - | "
                 f"{PAPER['tip_std_mm']['CGVF']:g} | {PAPER['voltage_std_v']['CGVF']:g} |\n")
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


