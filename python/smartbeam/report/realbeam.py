"""The report's section "The controllers on the real beam": tables and the loop-gain figure, from the plain data
of :func:`smartbeam.studies.realbeam.evaluate` (nothing is computed here but formatting)."""

from __future__ import annotations

import math
from pathlib import Path

FIGURE = "real_beam_loop_gain.png"
NAMES = {"lqg_x": "LQG-x", "lqg_y": "LQG-y", "cgvf": "CGVF", "cavf": "CAVF"}


def _f(v, nd=3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "inf" if v > 0 else "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return f"{v:.{nd}g}"
    return str(v)


def _pct(v) -> str:
    return "-" if v is None else f"{100.0 * v:+.1f} %"


def _verdict(row) -> str:
    t = row["truth"]
    if t.get("linear_parts_only"):
        return "linear parts stable" if t["stable"] else "linear parts UNSTABLE"
    return "stable" if t["stable"] else f"**UNSTABLE** (pole radius {t['max_radius']:.6f})"


def markdown(rb: dict) -> str:
    g = rb["gate"]
    L = ["## The controllers on the real beam\n",
         f"The study above is the paper's designs on the paper's {rb['design_modes']}-mode model, in continuous time. Here every "
         f"controller runs as the firmware runs it, at {rb['rate_hz']:g} Hz, closed around the *truth plant*: every "
         f"FE mode up to {rb['truth_cutoff_hz']:g} Hz ({len(rb['truth_modes_hz'])} modes, the extensional ones "
         f"included), the design modes with their damping and the others at {rb['residual_damping']:g}, plus the "
         "static correction of the modes above the cut-off (the feedthrough of a truncated modal model, acting on the "
         "voltage held over the previous sample). The shipped designs are what `smartbeam codegen` writes by default; "
         "the paper's designs are its continuous designs discretised (`--designs paper`).\n",
         f"The gate a shipped linear controller must pass (broken at the actuator input): disk margin alpha >= "
         f"{g['min_disk_alpha']:g}, delay margin >= {g['min_delay_samples']:g} samples, stable for residual damping "
         f"{min(g['damping']):g} to {max(g['damping']):g}. CAVF's sign law is not linear: only its linear parts are "
         "checked.\n"]

    L.append("### Static actuator-to-sensor coupling by truth cut-off\n")
    L.append("| cut-off [Hz] | modes | modal sum [V/V] | with the static correction [V/V] | FE static solve [V/V] |\n"
             "| --- | --- | --- | --- | --- |")
    for c in rb["cutoffs"]:
        L.append(f"| {c['cutoff_hz']:g} | {c['n_modes']} | {c['static_uncorrected_v_per_v']:.5f} | "
                 f"{c['static_corrected_v_per_v']:.5f} | {c['fe_static_v_per_v']:.5f} |")
    L.append("\nThe modal series converges badly (the extensional mode's contribution has the other sign), so an "
             "uncorrected truth plant's verdicts move with the cut-off; with the correction every cut-off carries the "
             "FE static coupling. The shipped designs' margins at each cut-off (disk alpha / delay margin in samples):\n")
    ids = list(rb["cutoffs"][0]["controllers"]) if rb["cutoffs"] else []
    L.append("| controller | " + " | ".join(f"{c['cutoff_hz']:g} Hz" for c in rb["cutoffs"]) + " |\n| --- |"
             + " --- |" * len(rb["cutoffs"]))
    for cid in ids:
        cells = []
        for c in rb["cutoffs"]:
            m = c["controllers"][cid]
            cells.append(f"{_f(m['disk_alpha'])} / {_f(m['delay_margin_samples'])}" if m["stable"] else "UNSTABLE")
        L.append(f"| {cid} | " + " | ".join(cells) + " |")

    L.append("\n### The paper's designs and the shipped ones on the truth plant\n")
    L.append("Margins on the truth plant at the case's residual damping; performance of the unsaturated loop "
             "(tip std under the white-noise force, exact; 5 % settling and peak voltage of the initial field) on "
             "the truth plant, and for the shipped designs on the design plant against the continuous study.\n")
    L.append("| controller | scenario | design | Kalman detune | truth plant | disk alpha (at Hz) | gain interval | "
             "delay margin [samples] | tip std [mm] | 5 % settling [s] | peak voltage [V] |\n"
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rb["rows"]:
        t = r["truth"]
        tp = r.get("truth_perf", {})
        if "disk_alpha" in t and t["stable"]:
            dm = f"{_f(t['disk_alpha'])} ({_f(t['disk_freq_hz'], 4)})"
            gi = f"{_f(t['gain_interval'][0])}-{_f(t['gain_interval'][1])}"
            dl = _f(t["delay_margin_samples"])
        else:
            dm = gi = dl = "-"
        perf = [_f(tp.get(k)) if tp.get("stable") else "-" for k in ("tip_std_mm", "settling_5pct_s", "peak_voltage_v")]
        L.append(f"| {r['controller']} | {r['scenario']} | {r['design']} | {_f(r.get('detune'))} | {_verdict(r)} | "
                 f"{dm} | {gi} | {dl} | " + " | ".join(perf) + " |")

    L.append("\n### What the shipped designs cost, on the design plant against the continuous study\n")
    L.append("| controller | scenario | figure | study (continuous, paper's model) | shipped (discrete, corrected model) | "
             "change |\n| --- | --- | --- | --- | --- | --- |")
    for r in rb["rows"]:
        if r["design"] != "shipped" or "vs_study" not in r:
            continue
        for k, v in r["vs_study"].items():
            L.append(f"| {r['controller']} | {r['scenario']} | {k} | {_f(r['study'].get(k))} | "
                     f"{_f(r['design_plant'].get(k))} | {_pct(v)} |")
    L.append("\nThe shipped designs keep the paper's regulators (LQR weights, CGVF's gain, CAVF's amplitude and "
             "window) and change what the paper's model cannot see: the estimator carries the static correction of "
             "the truncated modes, and its sensor-noise intensity is raised (the 'Kalman detune' column: the smallest "
             "factor of the ladder that passes the gate). A slower estimator means less controller gain above the "
             "design band, where the truth plant differs from the design model; its price is the slower settling or "
             "larger tip std above. A lower peak voltage is no cost: the paper's LQG-y peaks far above the "
             "actuator's limit, the shipped one within it.\n")

    cg = rb.get("cgvf") or {}
    if cg:
        L.append("### CGVF on the differentiated sensor\n")
        anti = ", ".join(f"{f:.0f} Hz" for f in cg.get("anti_collocated_hz", [])) or "none"
        L.append(f"The patch pair is asymmetric (actuator on one face, sensor on the other): truth modes whose "
                 f"actuator-to-sensor residue has the opposite sign to mode 1's (anti-collocated): {anti}. The paper "
                 "warns of this in its Section 3. The largest gain G for which the paper's CGVF, u = -s G dphi_s/dt, "
                 "is stable on the truth plant:\n")
        L.append("| CGVF variant | largest stable G [V/(V/s)] | G of the case |\n| --- | --- | --- |")
        L.append(f"| continuous, ideal derivative, truth plant with the static correction | "
                 f"{_f(cg['continuous_max_gain'])} | {_f(cg['gain'])} |")
        L.append(f"| continuous, ideal derivative, truth plant without it | {_f(cg['continuous_max_gain_uncorrected'])} | "
                 f"{_f(cg['gain'])} |")
        L.append(f"| discrete at {cg['rate_hz']:g} Hz, Tustin differentiator (corner {cg['corner_hz']:g} Hz) | "
                 f"{_f(cg['discrete_max_gain'])} | {_f(cg['gain'])} |")
        L.append(f"\nG = {_f(cg['gain'])} is {cg['gain'] / max(cg['discrete_max_gain'], 1e-300):.0f} times the "
                 "largest stable discrete gain: at any stable gain the loop is the open loop. The shipped CGVF keeps "
                 "the paper's intent (velocity feedback at the same G) with the sensor velocity estimated by the "
                 "corrected Kalman filter, which rolls off above the design band.\n")

    L.append("### Loop effects a real rig has\n")
    L.append("Computation delay (the voltage computed from y_k applied N samples later) and 12-bit ADC (over the "
             "sensor range +-Y_MAX) and DAC (over +-U_MAX) quantisation, for the shipped linear designs on the truth "
             "plant. A quantiser is a unit gain plus a white rounding noise of LSB^2/12 when its input moves by many "
             "LSBs: it leaves the margins of a linear loop as they are and adds a noise floor.\n")
    L.append("| controller | scenario | disk alpha, delay 0 / 1 / 2 | delay margin left [samples], delay 0 / 1 / 2 | "
             "tip std [mm] / with 12-bit quantisers |\n| --- | --- | --- | --- | --- |")
    for r in rb["rows"]:
        if r["design"] != "shipped" or "delay" not in r:
            continue
        ms = [r["truth"]] + [r["delay"][k] for k in sorted(r["delay"])]
        a = " / ".join(_f(m["disk_alpha"]) if m["stable"] else "UNSTABLE" for m in ms)
        d = " / ".join(_f(m["delay_margin_samples"]) if m["stable"] else "-" for m in ms)
        q = r.get("quantisation", {})
        L.append(f"| {r['controller']} | {r['scenario']} | {a} | {d} | {_f(r.get('truth_perf', {}).get('tip_std_mm'))} "
                 f"/ {_f(q.get('tip_std_mm'))} |")
    L.append(f"\n![Loop gain at the actuator, paper's and shipped designs]({FIGURE})\n")
    L.append("The figure: the loop gain |L| at the actuator input (top) and the disk margin by frequency, "
             "2/|S - T| (bottom), of the paper's designs (dashed) and the shipped ones (solid), with the truth plant's "
             "modes marked (grey flexural, red extensional/other). The paper's designs are unstable on the truth "
             "plant (their disk margin is not defined): their curves show where their loop gain is: LQG's low-"
             "frequency gain against the full static coupling, CGVF's differentiator gain at the extensional mode.\n")
    return "\n".join(L)


def plot(rb: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from . import figstyle as fs

    lg = rb["loop_gain"]
    f = np.asarray(lg["f_hz"])
    curves = lg["curves"]
    fig, axes = plt.subplots(2, max(len(curves), 1), figsize=(13, 7), sharex=True, squeeze=False)
    for j, (cid, c) in enumerate(curves.items()):
        top, bot = axes[0, j], axes[1, j]
        for kind, style in (("paper", "--"), ("shipped", "-")):
            top.loglog(f, c[kind]["abs_L"], style, lw=1.2, label=f"{kind} design")
            bot.semilogx(f, c[kind]["disk"], style, lw=1.2, label=f"{kind} design")
        for fm, kind in zip(rb["truth_modes_hz"], rb["truth_kinds"]):
            for ax in (top, bot):
                ax.axvline(fm, color="0.8" if kind == "flexural" else "tab:red", lw=0.7, zorder=0)
        top.axhline(1.0, color="k", lw=0.6)
        bot.axhline(rb["gate"]["min_disk_alpha"], color="k", lw=0.8, ls=":", label="gate alpha")
        bot.set_ylim(0.0, 2.0)
        top.set_title(f"{cid}: |L| at the actuator", fontsize=10)
        bot.set_title(f"{cid}: disk margin 2/|S-T| by frequency", fontsize=10)
        bot.set_xlabel("frequency [Hz]")
        top.set_ylabel("|L| [1]")
        bot.set_ylabel("alpha(f) [1]")
        for ax in (top, bot):  # no minor ticks: on log axes they cost most of the figure's time (report.figstyle)
            fs.finish_axes(ax)
        top.legend(fontsize=8, loc="lower left")
        bot.legend(fontsize=8, loc="upper left")
    fig.suptitle(f"The controllers on the real beam: truth plant up to {rb['truth_cutoff_hz']:g} Hz, "
                 f"{rb['rate_hz']:g} Hz loop (red lines: extensional/other modes)")
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.08, top=0.9, hspace=0.3, wspace=0.25)
    fs.save(fig, path)
