"""The report's section "The controllers on a higher-fidelity model": tables and the figures, from the plain data
of :func:`smartbeam.studies.realbeam.evaluate` (nothing is computed here but formatting)."""

from __future__ import annotations

import math
from pathlib import Path

from ..analysis.gate import RigGateSpec, where_hz

STUDY_BOUND = 0.25   # issue 15: a rig design's figure within 25 % of the continuous study's

FIGURE = "real_beam_loop_gain.png"
BODE_FIGURE = "rig_bode.png"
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


def _where(f) -> str:
    """Where a margin is lost, as the gate prints it (JSON null: "-")."""
    return "-" if f is None else where_hz(f)


def rig_markdown(rg: dict) -> list:
    """The rig designs' subsections (issue 15): the truth plant, the margins' meaning, the gate by damping and
    frequency, performance against the study, the Bode figure, the limitations."""
    r = rg["rig"]
    L = ["### The rig truth plant and what the margins mean\n",
         f"*Truth plant*: every FE mode up to {r['truth_modes_hz']:g} Hz ({rg['truth_fe_modes']} modes, extensional "
         f"ones included, 5x the Nyquist frequency so that the aliased band is in it), the static residual of the "
         f"modes above (D = {rg['static_residual_v_per_v']:.3g} V/V actuator to sensor), and the rig's electronics: "
         f"a first-order {r['amplifier_hz']:g} Hz amplifier of gain {r['amplifier_gain']:g}, a first-order "
         f"{r['highpass_hz']:g} Hz DC-blocking high-pass on the sensor (charge amplifier / follower), a 2nd-order "
         f"Butterworth {r['antialias_hz']:g} Hz anti-alias filter; one exact zero-order hold of the whole augmented "
         f"system ({rg['truth_blocks']} 2x2 blocks). The plant header carries the same truth with the FE modes to "
         f"5 kHz ({rg['firmware_blocks']} blocks): the same margins within 0.01 (tests/test_rig_gate.py).",
         "*Static correction (residual-flexibility feedthrough)*: the modes above the cut-off respond quasi-"
         "statically in the band; their whole contribution is the constant D = G_FE(0) - the retained modes' static "
         "sum. Here it reaches the sample only through the amplifier and the filters, so the sampled sensor has no "
         "direct feedthrough.",
         "*Balanced disk margin alpha* (loop broken at the actuator input): the loop stays stable for every "
         "simultaneous gain and phase change inside a disk; alpha = 0.5 is a gain range 0.6-1.67 with +-28 deg, "
         "alpha = 0.3 is 0.74-1.35 with +-17 deg.",
         "*Gain interval*: the real actuator gains between which the loop stays stable (x0.5 and x2, 6 dB each way, "
         "are stable when they lie inside it, since the poles can only reach the unit circle at a real-axis "
         "crossing of L; a gain at or beyond an end is judged by the closed loop's eigenvalues). *Delay margin*: "
         "the extra delay, in samples, that makes the loop marginal.\n",
         "### The rig gate, by residual damping and frequency\n",
         "Rig gate: at the case's residual damping alpha >= 0.5, gains x0.5/x2 stable, delay >= 3 samples; at every "
         "residual damping 0.05-2 % stable, alpha >= 0.3, gains x0.5/x2 stable, delay >= 2 samples; every natural "
         "frequency x0.95 and x1.05 at 0.1 %: stable, alpha >= 0.3. Disk alpha at (frequency) / delay margin "
         "[samples] / gain interval:\n"]
    ids = list(rg["controllers"])
    labels = [p["label"] for p in rg["controllers"][ids[0]]["points"]] if ids else []
    L.append("| point | " + " | ".join(ids) + " |\n| --- |" + " --- |" * len(ids))
    for j, lab in enumerate(labels):
        cells = []
        for cid in ids:
            p = rg["controllers"][cid]["points"][j]
            if not p["stable"]:
                cells.append("UNSTABLE")
                continue
            gi = p["gain_interval"]
            cells.append(f"{_f(p['disk_alpha'])} ({_where(p['disk_freq_hz'])}) / {_f(p['delay_margin_samples'], 4)} / "
                         f"{_f(gi[0], 2)}-{_f(gi[1], 3)}")
        L.append(f"| {lab} | " + " | ".join(cells) + " |")
    L.append("\n" + _damping_sentence(rg) + "\n")
    L.append("### The shipped designs: method and performance on the rig truth against the continuous study\n")
    L.append("| controller | method | NZ | gate | figure | study | rig truth | change |\n"
             "| --- | --- | --- | --- | --- | --- | --- | --- |")
    for cid, c in rg["controllers"].items():
        p = c["performance"]
        L.append(f"| {cid} | {c['method']} | {c['nz']} | {'passes' if c['passed'] else 'FAILS'} | {c['study_figure']} | "
                 f"{_f(c['study_value'])} | {_f(p.get(c['study_figure']))} | {_pct(c['vs_study'])} |")
    L.append("\n" + _rule_and_reference(rg) + "\n")
    L.append(f"![Actuator-to-sensor response, design and rig truth]({BODE_FIGURE})\n")
    L.append("The figure: the actuator-to-sensor response of the design model (the design modes, the static residual, "
             "the electronics) and of the rig truth at the case's damping, up to Nyquist. Visible: the feedthrough "
             "plateau between the high-pass and mode 1 and between the modes (the static coupling), the interlacing "
             "of poles and zeros of the collocated pair, the anti-collocated extensional mode at 3297 Hz (a zero pair "
             "on the wrong side), and the modes above 5 kHz folded into the band by the sampling (the aliased band).\n")
    L.append("### Known limitations\n")
    L.append("- The truth plant is the FE model with more modes and the rig's electronics, not a measured beam: its "
             "damping of the residual modes is a sweep, not data, and the bond layers, the cables and the patch "
             "capacitance's loading of the amplifier are not in it.\n"
             "- The sign law (CAVF) is judged by its linear parts only.\n"
             "- The designs' estimators are driven by their own command (the contract's Q = 0): a saturated step is a "
             "model error the estimator corrects like a disturbance, not an input it is told.\n"
             "- The Monte Carlo (piezo constants 5 % per patch, amplifier gain 10 %) is `smartbeam robustness`; its "
             "fractions are in its own report.\n")
    return L


def bode_plot(rg: dict, path: Path) -> None:
    import numpy as np

    from . import figstyle as fs

    b = rg["bode"]
    f = np.asarray(b["f_hz"])
    fig, axes = fs.figure(2, 1, (11, 7), sharex=True, left=0.08, right=0.98, bottom=0.08, top=0.92, hspace=0.1)
    top, bot = axes[0, 0], axes[1, 0]
    top.loglog(f, b["design_abs"], "--", lw=1.1, label="design model (design modes + residual + electronics)")
    top.loglog(f, b["truth_abs"], "-", lw=1.0, label="rig truth (modes to 50 kHz + electronics)")
    bot.semilogx(f, b["design_deg"], "--", lw=1.1)
    bot.semilogx(f, b["truth_deg"], "-", lw=1.0)
    modes = [(fm, kind) for fm, kind in zip(b["truth_modes_hz"], b["truth_kinds"]) if fm < f[-1]]
    for ax in (top, bot):
        fs.mode_lines(ax, modes, flexural="0.85")
    top.set_ylabel("|P| [V/V]")
    bot.set_ylabel("phase [deg]")
    bot.set_xlabel("frequency [Hz]")
    fs.finish_axes(top, legend_loc="lower left")
    fs.finish_axes(bot)
    fig.suptitle("Actuator to sensor (discrete, at the loop's rate): red lines extensional modes")
    fs.save(fig, path)


def _damping_sentence(rg: dict) -> str:
    """How far the shipped designs' disk margins move over the damping sweep, where the worst is, and which
    check has the least headroom (disk alpha over the gate's case alpha or the upper gain limit over its largest
    actuator gain, at the case's damping), from the gate's points."""
    spread, worst, head = [], None, []
    spec = RigGateSpec()
    g_hi = max(spec.gains)
    for cid, c in rg["controllers"].items():
        pts = [p for p in c["points"] if p["freq_scale"] == 1.0]
        if not pts or not all(p["stable"] for p in pts):
            continue
        a = [p["disk_alpha"] for p in pts]
        spread.append(max(a) - min(a))
        w = min(pts, key=lambda p: p["disk_alpha"])
        if worst is None or w["disk_alpha"] < worst[1]["disk_alpha"]:
            worst = (cid, w)
        nom = pts[0]
        head.append((nom["disk_alpha"] / spec.case_alpha - 1.0, f"the disk margin (alpha >= {spec.case_alpha:g})",
                     cid))
        head.append((nom["gain_interval"][1] / g_hi - 1.0, f"the x{g_hi:g} actuator gain", cid))
    if worst is None:
        return "A shipped design is unstable at a point of the damping sweep (the table above)."
    h = min(head)
    return (f"Over the residual dampings of the sweep the shipped designs' disk margins move by at most "
            f"{max(spread):.2g}; the lowest is {worst[1]['disk_alpha']:.3f} ({worst[0]}, {worst[1]['label']}, at "
            f"{_where(worst[1]['disk_freq_hz'])}). At the case's damping the check with the least headroom is "
            f"{h[1]}: {h[0] * 100:.1f} % to spare ({h[2]}).")


def _rule_and_reference(rg: dict) -> str:
    """The pick rule, what the shipped designs reach against the study's 25 % bound and the PPF reference, each
    sentence from the run's numbers."""
    out = ["Rule: per controller the candidates are ordered by their performance on the built-in case (settling "
           "time for the initial-field designs, tip std ratio for the white-noise ones); the first that passes the "
           "rig gate ships."]
    rows = [(cid, c) for cid, c in rg["controllers"].items() if c.get("vs_study") is not None]
    over = [(cid, c) for cid, c in rows if c["vs_study"] > STUDY_BOUND]
    for cid, c in over:
        out.append(f"{cid} is {c['vs_study'] * 100:+.0f} % from the continuous study ({_f(c['performance'].get(c['study_figure']))} "
                   f"against {_f(c['study_value'])}, {c['study_figure']}): no candidate that passes the gate reaches "
                   f"the {STUDY_BOUND * 100:g} % bound.")
    if rows and not over:
        cid, c = max(rows, key=lambda r: r[1]["vs_study"])
        out.append(f"Every shipped design is within {STUDY_BOUND * 100:g} % of the continuous study's figure (the "
                   f"largest change {c['vs_study'] * 100:+.0f} %, {cid}).")
    pp = rg.get("ppf")
    if pp:
        p = pp["performance"]
        if pp["passed"] and p.get("stable"):
            out.append(f"PPF ({pp['method']}, {pp['nz']} states) passes the same gate (alpha {pp['disk_alpha']:.2f} at "
                       f"the case's damping) with a 5 % settling of {p['settling_5pct_s']:.2f} s and a tip std ratio "
                       f"of {p['tip_std_ratio']:.2f}: the classical reference.")
        else:
            out.append(f"PPF ({pp['method']}) fails the same gate: {pp['failures'][0] if pp['failures'] else 'unstable'}.")
    return " ".join(out)


def markdown(rb: dict) -> str:
    g = rb["gate"]
    if rb.get("rig"):       # the rig designs (issue 15): the plant and the gate are described in their subsections
        r = rb["rig"]
        L = ["## The controllers on a higher-fidelity model\n",
             f"The study above is the paper's designs on the paper's model, in continuous time. Here every controller "
             f"runs as the firmware runs it, at {rb['rate_hz']:g} Hz, closed around the *rig truth plant*: the FE "
             f"model with every mode up to {r['rig']['truth_modes_hz']:g} Hz and the rig's electronics (below), not a "
             "measured beam. The shipped designs are what `smartbeam codegen` writes by default (`--designs rig`); "
             "the paper's designs are its continuous designs discretised (`--designs paper`). The first tables below "
             "(static coupling by cut-off, the paper's designs) are on plants without the electronics or, where "
             "named, on the compiled 16-block rig truth.\n"]
        L += _body(rb)
        return "\n".join(L)
    L = ["## The controllers on a higher-fidelity model\n",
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
    L += _body(rb)
    return "\n".join(L)


def _body(rb: dict) -> list:
    L = []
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
    if rb.get("rig"):
        L += rig_markdown(rb["rig"])
    L.append(f"\n![Loop gain at the actuator, paper's and shipped designs]({FIGURE})\n")
    L.append("The figure: the loop gain |L| at the actuator input (top) and the disk margin by frequency, "
             "2/|S - T| (bottom), of the paper's designs (dashed) and the shipped ones (solid), with the truth plant's "
             "modes marked (grey flexural, red extensional/other). The paper's designs are unstable on the truth "
             "plant (their disk margin is not defined): their curves show where their loop gain is: LQG's low-"
             "frequency gain against the full static coupling, CGVF's differentiator gain at the extensional mode.\n")
    return L


def plot(rb: dict, path: Path) -> None:
    import numpy as np

    from . import figstyle as fs

    lg = rb["loop_gain"]
    f = np.asarray(lg["f_hz"])
    curves = lg["curves"]
    fig, axes = fs.figure(2, max(len(curves), 1), (13, 7), sharex=True, left=0.06, right=0.99, bottom=0.08,
                          top=0.9, hspace=0.3, wspace=0.25)
    for j, (cid, c) in enumerate(curves.items()):
        top, bot = axes[0, j], axes[1, j]
        for kind, style in (("paper", "--"), ("shipped", "-")):
            top.loglog(f, c[kind]["abs_L"], style, lw=1.2, label=f"{kind} design")
            if c[kind].get("stable", True):      # an unstable loop has no disk margin
                bot.semilogx(f, c[kind]["disk"], style, lw=1.2, label=f"{kind} design")
            else:
                bot.plot([], [], style, label=f"{kind} design: unstable, no disk margin")
        for ax in (top, bot):
            fs.mode_lines(ax, zip(rb["truth_modes_hz"], rb["truth_kinds"]), flexural="0.8")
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
    # a legend where a panel's entries differ from those of the panel to its left (a legend costs a tenth of a
    # panel's drawing, and the columns usually read alike)
    for row, loc in ((0, "lower left"), (1, "upper left")):
        prev = None
        for ax in axes[row, :len(curves)]:
            labels = ax.get_legend_handles_labels()[1]
            if labels != prev:
                ax.legend(fontsize=8, loc=loc)
            prev = labels
    fig.suptitle(f"The controllers on a higher-fidelity model: truth plant up to {rb['truth_cutoff_hz']:g} Hz, "
                 f"{rb['rate_hz']:g} Hz loop (red lines: extensional/other modes)")
    fs.save(fig, path)
