"""The study's report folder: figures in the manner of the paper's Figs. 3-9, report.md with every figure of
case-study.md beside the paper's, and results.json with every number.

Written atomically file by file into a temporary folder that replaces ``out`` at the end, so an interrupted run
never leaves a half-written report.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from ..control.studyconfig import LOOPS
from ..errors import InputError
from ..fileio import atomic_savefig, atomic_write_text
from ..studies.study import PAPER, StudyResult

LABELS = {
    "settling_5pct_s": ("5 % settling time, initial field", "s"),
    "settling_10pct_s": ("10 % settling time, initial field", "s"),
    "tip_std_mm": ("tip displacement std, white noise", "mm"),
    "voltage_std_v": ("control voltage std, white noise", "V"),
    "first_mode_reduction_db": ("first-resonance reduction (estimated from FFTs of the records, as the paper)", "dB"),
}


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


# results.json: SCHEMA_VERSION counts incompatible changes of its layout (a key renamed, moved or given another
# meaning or unit); adding keys does not change it. Version 1: the layout of smartbeam 0.2.
SCHEMA_VERSION = 1


def study_input_hash(case_data: bytes, cfg) -> str:
    """``sha256:`` of what a study's numbers depend on (:func:`smartbeam.provenance.input_hash`): the case file's
    bytes and the effective study configuration (after the command-line overrides)."""
    from .. import provenance

    return provenance.input_hash("smartbeam-study-inputs-v1", case_data, "config", _clean(dict(cfg.__dict__)))


def results_json(res: StudyResult, extra: dict) -> dict:
    """The content of results.json: first what made it (``schema_version``, ``generator``,
    ``generator_version``, ``input_hash``), then every number of the report (SI units, or the unit in the key:
    ``_mm``, ``_db``, ``_hz``)."""
    from .._version import __version__

    loops = {}
    for name in LOOPS:
        m = dict(res.metrics[name])
        if name == "open":
            m.pop("first_mode_reduction_db", None)
        loops[name] = m  # infinities (a record too short to settle) become null in _clean
    return {
        "schema_version": SCHEMA_VERSION,
        "generator": "smartbeam",
        "generator_version": __version__,
        "input_hash": extra.get("input_hash"),
        "frequencies_hz": res.frequencies_hz,
        "loops": loops,
        "paper": PAPER,
        "initial_field": {"tip_force_n": res.initial_force, "tip_of_modal_projection_m": res.x0_tip,
                          "requested_tip_m": res.cfg.initial_tip},
        "closed_loop_poles": res.poles,
        "ambiguities": res.ambiguities,
        "config": {k: v for k, v in res.cfg.__dict__.items() if k != "designs"} | {"designs": res.cfg.designs},
        **extra,
    }


def _clean(o):
    """JSON has no infinity: a settling time beyond the record becomes null."""
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def _plots(res: StudyResult, d: Path, progress):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ini = res.initial
    rc = res.receptance
    initial_records = {n: ini[n] for n in ini}
    noise_records = {n: rc[n]["record"] for n in rc}

    def time_fig(records, pairs, fname, title, log_time):
        """Tip displacement (top) and voltage (bottom), two panels of loops against the open loop."""
        fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
        for col, (left, right, sub) in enumerate(pairs):
            ax_t, ax_v = axes[0, col], axes[1, col]
            t = records["open"]["t"]
            sel = t >= 1e-3 if log_time else slice(None)  # the paper's log axes start at 1 ms
            plot_t = ax_t.semilogx if log_time else ax_t.plot
            plot_v = ax_v.semilogx if log_time else ax_v.plot
            plot_t(t[sel], records["open"]["tip"][sel] * 1e3, color="0.6", lw=0.8, label="open loop")
            for name, st in ((left, "-"), (right, "--")):
                if name is not None:
                    plot_t(t[sel], records[name]["tip"][sel] * 1e3, st, lw=0.9, label=name)
                    plot_v(t[sel], records[name]["voltage"][sel], st, lw=0.9, label=name)
            for sgn in (1, -1):
                ax_v.axhline(sgn * res.cfg.voltage_limit, color="r", lw=0.6, ls=":",
                             label=f"+/-{res.cfg.voltage_limit:g} V" if sgn < 0 else None)
            ax_t.set_ylim(-1.6, 1.6)
            ax_v.set_ylim(-650, 650)
            ax_t.set_title(sub)
            ax_t.set_ylabel("tip displacement [mm]")
            ax_v.set_ylabel("control voltage [V]")
            ax_v.set_xlabel("time (log) [s]" if log_time else "time [s]")
            for a in (ax_t, ax_v):
                a.grid(alpha=0.3, which="both")
                a.legend(fontsize=8, loc="lower left" if log_time else "upper right")
        fig.suptitle(title)
        fig.tight_layout()
        atomic_savefig(fig, d / fname, dpi=110)
        plt.close(fig)

    vel = [("CGVF", None, "CGVF"), ("CAVF", None, "CAVF")]
    opt = [("LQR-y", "LQG-y", "output weighting y"), ("LQR-x", "LQG-x", "state weighting x")]
    time_fig(initial_records, vel, "fig3_initial_velocity_feedback.png",
             "Initial displacement field: velocity feedback (paper Fig. 3)", True)
    time_fig(initial_records, opt, "fig4_initial_optimal.png", "Initial displacement field: LQR and LQG (paper Fig. 4)",
             True)
    seed = f" (seed {res.cfg.first_seed})"
    time_fig(noise_records, vel, "fig5_white_noise_velocity_feedback.png",
             "White-noise tip force: velocity feedback (paper Fig. 5)" + seed, False)
    time_fig(noise_records, opt, "fig6_white_noise_optimal.png", "White-noise tip force: LQR and LQG (paper Fig. 6)" + seed,
             False)

    def rec_fig(names, fname, title):
        fig, axes = plt.subplots(1, len(names), figsize=(11, 4.5), sharey=True)
        for ax, name in zip(np.atleast_1d(axes), names):
            o, e = rc["open"], rc[name]
            ax.plot(o["f_est"], 20 * np.log10(np.abs(o["H_est"])), color="0.6", lw=0.8, label="open, estimated")
            ax.plot(o["f"], 20 * np.log10(np.abs(o["H"])), color="k", lw=0.6, ls=":", label="open, analytic")
            ax.plot(e["f_est"], 20 * np.log10(np.abs(e["H_est"])), "C0", lw=0.9, label=f"{name}, estimated (H1)")
            if "H" in e:
                ax.plot(e["f"], 20 * np.log10(np.abs(e["H"])), "C3", lw=0.8, ls="--", label=f"{name}, analytic")
            ax.set_xlim(0, 400)
            ax.set_ylim(-120, 0)
            ax.set_xlabel("frequency [Hz]")
            ax.set_title(name)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        np.atleast_1d(axes)[0].set_ylabel("receptance [dB re 1 m/N]")
        fig.suptitle(title)
        fig.tight_layout()
        atomic_savefig(fig, d / fname, dpi=110)
        plt.close(fig)

    rec_fig(["CGVF", "CAVF"], "fig7_receptance_velocity_feedback.png", "Tip point receptance (paper Fig. 7)")
    rec_fig(["LQR-y", "LQG-y"], "fig8_receptance_output_weighting.png", "Tip point receptance (paper Fig. 8)")
    rec_fig(["LQR-x", "LQG-x"], "fig9_receptance_state_weighting.png", "Tip point receptance (paper Fig. 9)")

    comparison_figure(res, d / "comparison_with_paper.png")
    progress("figures written")


def comparison_figure(res: StudyResult, path) -> None:
    """Our figures beside the paper's, one panel per figure of merit: a bar pair per loop, the title wrapped to
    its panel, the unit on the y axis, every reduction the estimate (2 s FFTs, as the paper measured it)."""
    import textwrap

    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5), layout="constrained")
    panels = axes.ravel()
    for ax, (key, (lab, unit)) in zip(panels, LABELS.items()):
        names = [n for n in LOOPS if n in PAPER[key]]
        ours = [res.metrics[n].get(key + "_estimated" if key == "first_mode_reduction_db" else key) for n in names]
        ours = [np.nan if (v is None or math.isinf(v)) else v for v in ours]
        paper = [PAPER[key][n] for n in names]
        x = np.arange(len(names))
        ax.bar(x - 0.2, paper, 0.4, label="paper", color="0.6")
        ax.bar(x + 0.2, ours, 0.4, label="smartbeam", color="C0")
        ax.set_xticks(x, names, rotation=30, ha="right", fontsize=9)
        ax.set_title("\n".join(textwrap.wrap(lab, 34)), fontsize=10)
        ax.set_ylabel(f"[{unit}]")
        ax.grid(alpha=0.3, axis="y")
    legend_ax = panels[len(LABELS)]
    legend_ax.axis("off")
    h, lab = panels[0].get_legend_handles_labels()
    legend_ax.legend(h, lab, loc="center", fontsize=11, title="bars per loop")
    fig.suptitle("smartbeam beside the paper (Vasques & Dias Rodrigues 2006, Section 4)")
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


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


MARKER = "results.json"
# The report's own list of the files it wrote, one name a line: a later report into the same folder replaces
# exactly these and refuses a folder holding anything else (a user's file is never deleted).
MANIFEST = "smartbeam-report-files.txt"
_MANIFEST_HEAD = "# smartbeam report: the files this report wrote (a new report replaces exactly these)"
# The files of a report written before the manifest existed (smartbeam <= 0.2.0): such a folder is recognised
# only when it holds nothing else.
LEGACY_FILES = frozenset({
    "report.md", MARKER, "comparison_with_paper.png", "fig3_initial_velocity_feedback.png",
    "fig4_initial_optimal.png", "fig5_white_noise_velocity_feedback.png", "fig6_white_noise_optimal.png",
    "fig7_receptance_velocity_feedback.png", "fig8_receptance_output_weighting.png",
    "fig9_receptance_state_weighting.png"})


def _manifest_names(folder: Path):
    """The names the manifest in ``folder`` lists, or None when there is no manifest."""
    path = folder / MANIFEST
    if not path.is_file():
        return None
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--out {folder}: its report manifest {MANIFEST} cannot be read ({exc})") from None
    return {ln for ln in text.splitlines() if ln and not ln.startswith("#")} | {MANIFEST}


def check_output_folder(out) -> Path:
    """The report folder ``out``, resolved, if it may be written: absent, empty, or a previous report holding
    only the files that report wrote (its manifest's, or for a report without manifest only the known report
    files).  Anything else is refused before any work is done: the report replaces the folder as a whole and
    must never delete a user's files."""
    out = Path(out).resolve()
    if out.exists():
        if not out.is_dir():
            raise InputError(f"--out {out}: is a file, not a folder")
        entries = {p.name for p in out.iterdir()}
        if entries:
            own = _manifest_names(out)
            if own is None:
                own = LEGACY_FILES if {MARKER, "report.md"} <= entries else set()
            foreign = sorted(entries - own)
            if foreign:
                shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
                raise InputError(f"--out {out}: the folder exists and is not a smartbeam report: it holds files no report wrote "
                                 f"({shown}); choose a new or empty folder")
    try:  # the report is assembled beside its destination: probe that this works at all
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(tempfile.mkdtemp(prefix=f".{out.name}.probe.", dir=out.parent))
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write there ({exc.strerror})") from None
    return out


def replace_folder(tmp: Path, out: Path) -> None:
    """Put the finished report folder ``tmp`` in place of ``out`` (check_output_folder's rules, checked again
    here: files may have appeared while the study ran).  The old report is moved to a fresh, uniquely named
    sibling and deleted only after the new one is in place; nothing else beside ``out`` is touched."""
    out = check_output_folder(out)
    if not out.exists():
        os.replace(tmp, out)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))  # empty: rename may replace it
    os.replace(out, old)
    try:
        os.replace(tmp, out)
    except BaseException:
        os.replace(old, out)
        raise
    shutil.rmtree(old)


def write_report(res: StudyResult, out, extra: dict, progress) -> Path:
    """Write the report into ``out`` (check_output_folder's rules), replaced as a whole at the end."""
    out = check_output_folder(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp's 0700 -> the mode of an ordinary new folder
        _plots(res, tmp, progress)
        if extra.get("real_beam"):
            from .realbeam import FIGURE
            from .realbeam import plot as real_beam_plot

            real_beam_plot(extra["real_beam"], tmp / FIGURE)
        extra = dict(extra)
        if "t0" in extra:
            extra["total_s"] = time.perf_counter() - extra.pop("t0")
        atomic_write_text(tmp / "report.md", _markdown(res, extra))
        atomic_write_text(tmp / MARKER, json.dumps(_clean(results_json(res, extra)), indent=1, allow_nan=False) + "\n")
        names = sorted(p.name for p in tmp.iterdir()) + [MANIFEST]
        atomic_write_text(tmp / MANIFEST, "\n".join([_MANIFEST_HEAD, *sorted(set(names))]) + "\n")
        replace_folder(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
