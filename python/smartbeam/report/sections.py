"""Sections of report.md beside the comparison: the model (materials, reduced constants, mesh convergence,
statics, geometry and modes), the FFT estimator, CAVF's amplitude, the sensor noise, and one sensitivity table
over every reading.  Each returns a list of markdown lines; every number is this run's."""

from __future__ import annotations

import math

from ..studies.study import PAPER, StudyResult
from .modelfigs import CAVF_FIGURE, MODEL_FIGURE


# CAVF's settling time is called ill-conditioned when it moves by more than this fraction of its largest value
# over the amplitude sweep (a 20 % change of A on either side of the paper's 250 V).
ILL_CONDITIONED = 0.25


def _g(v, nd=4):
    return "-" if v is None else f"{v:.{nd}g}"


def model_section(res: StudyResult, extra: dict) -> list:
    m = res.model
    if not m:
        return []
    L = ["## The model\n", f"![Geometry, mesh and mode shapes]({MODEL_FIGURE})\n", "### Materials\n"]
    for row in m["materials"]:
        if row["kind"] == "isotropic":
            L.append(f"- {row['name']}: E = {row['E_pa'] / 1e9:g} GPa, nu = {row['nu']:g}, rho = {row['rho']:g} kg/m^3")
        elif row["kind"] == "piezoelectric":
            L.append(f"- {row['name']}: cE11 {row['c11_pa'] / 1e9:.4g}, cE12 {row['c12_pa'] / 1e9:.4g}, cE13 "
                     f"{row['c13_pa'] / 1e9:.4g}, cE33 {row['c33_pa'] / 1e9:.4g}, cE44 {row['c44_pa'] / 1e9:.4g}, cE66 "
                     f"{row['c66_pa'] / 1e9:.4g} GPa; d31 {row['d31_m_per_v']:.3g}, d33 {row['d33_m_per_v']:.3g}, d15 "
                     f"{row['d15_m_per_v']:.3g} m/V; epsT11 {row['epsT11_f_per_m'] * 1e9:.4g}, epsT33 "
                     f"{row['epsT33_f_per_m'] * 1e9:.4g} nF/m; rho {row['rho']:g} kg/m^3")
    if m["pxe5_readings"]:
        L.append("\nThe paper's Table 1 prints PXE-5's stiffnesses one order of magnitude too small for a PZT; read "
                 "as follows (cE66 = (cE11 - cE12)/2 confirms the reading):\n")
        L.append("| constant | printed [Pa] | read [GPa] |\n| --- | --- | --- |")
        for r in m["pxe5_readings"]:
            L.append(f"| {r['constant']} | {r['printed_pa']} | {r['read_pa'] / 1e9:g} |")
    L.append("\n### Beam-reduced constants of the layers\n")
    L.append("| material | reduction | c11 [GPa] | c55 [GPa] | e31 [C/m^2] | e15 [C/m^2] | eps33 [nF/m] | eps11 [nF/m] |")
    L.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in m["reduced"]:
        L.append(f"| {r['material']} | {r['reduction']} | {r['c11_pa'] / 1e9:.4g} | {r['c55_pa'] / 1e9:.4g} | "
                 f"{_g(r['e31_c_per_m2'])} | {_g(r['e15_c_per_m2'])} | {r['eps33_f_per_m'] * 1e9:.4g} | "
                 f"{r['eps11_f_per_m'] * 1e9:.4g} |")
    red = extra.get("reduction_sensitivity") or []
    f1 = {r["reduction"]: r["f1_hz"] for r in red}
    w_t = m["geometry"]["width_to_thickness"]
    if "narrow" in f1 and "wide" in f1:
        L.append(f"\nThe wide reduction (strain-free across the width) stiffens every layer, the aluminium core too: "
                 f"f1 {f1['wide']:.3f} Hz against {f1['narrow']:.3f} Hz ({(f1['wide'] / f1['narrow'] - 1) * 100:+.1f} %). "
                 f"A width {w_t:.3g} times the core's thickness is a narrow beam, so this case uses the "
                 f"{extra.get('reduction', '?')} reduction; the wide one stays a reading of the paper's unstated choice "
                 f"(table 'Beam reduction').")
        if "wide-faces" in f1 and f1["wide"] != f1["narrow"]:
            share = (f1["wide-faces"] - f1["narrow"]) / (f1["wide"] - f1["narrow"])
            L.append(f"Applied to the piezoelectric faces alone (`reduction = \"wide-faces\"`, the core narrow) it "
                     f"moves f1 to {f1['wide-faces']:.3f} Hz ({(f1['wide-faces'] / f1['narrow'] - 1) * 100:+.2f} %), "
                     f"{share * 100:.0f} % of the wide reduction's shift; the rest is the core's.")
            e31 = {(r["material"], r["reduction"]): r["e31_c_per_m2"] for r in m["reduced"]
                   if r.get("e31_c_per_m2") is not None}
            ts = {r["reduction"]: r["settling_5pct_s"] for r in red}
            piezo = sorted({mat for mat, red_ in e31 if red_ == "wide" and (mat, "narrow") in e31})
            if piezo and all(math.isfinite(ts.get(k, math.nan)) for k in ("narrow", "wide", "wide-faces")):
                ratio = e31[(piezo[0], "wide")] / e31[(piezo[0], "narrow")]
                dt = ts["wide"] - ts["narrow"]
                lead, part = "For the control", ""
                if dt != 0:
                    frac = (ts["wide-faces"] - ts["narrow"]) / dt
                    part = f", {frac * 100:.0f} % of the change the wide reduction of every layer makes"
                    lead += " the faces weigh more" if frac > 0.5 else " the core weighs more too"
                L.append(f"{lead}: the faces' wide e31 is {ratio:.2f} times the narrow one "
                         f"({piezo[0]}), and CGVF's 5 % settling goes from {ts['narrow']:.3g} s to "
                         f"{ts['wide-faces']:.3g} s with the faces alone ({ts['wide']:.3g} s with every layer wide"
                         f"{part}).")
        L.append("")
    L.append("### Mesh convergence (flexural frequencies [Hz])\n")
    n_modes = len(m["mesh"][0]["frequencies_hz"])
    L.append("| elements | " + " | ".join(f"f{i + 1}" for i in range(n_modes)) + " |\n|" + " --- |" * (n_modes + 1))
    finest = m["mesh"][-1]["frequencies_hz"]
    for r in m["mesh"]:
        L.append(f"| {r['elements']} | " + " | ".join(
            f"{f:.2f} ({(f / ff - 1) * 100:+.2f} %)" for f, ff in zip(r["frequencies_hz"], finest)) + " |")
    L.append(f"\n(in brackets: against {m['mesh'][-1]['elements']} elements; this case uses {m['geometry']['elements']}.)\n")
    st = m["statics"]
    L.append("### Static checks: the full FE model against the truncated modal model\n")
    L.append("| figure | full FE | modal model | modal / FE |\n| --- | --- | --- | --- |")
    for key, lab, scale in (("tip_compliance_m_per_n", "tip compliance [mm/N]", 1e3),
                            ("sensor_v_per_mm", "sensor per mm of tip [V/mm]", 1.0),
                            ("tip_m_per_v", "tip per actuator volt [um/V]", 1e6)):
        fe, md = st["fe"][key], st["modal"][key]
        L.append(f"| {lab} | {fe * scale:.5g} | {md * scale:.5g} | {md / fe:.4f} |")
    L.append("\nThe modal model leaves out the static part of the higher modes (the real-beam section corrects the "
             "truth plant for it).\n")
    return L


def readings_sections(res: StudyResult, extra: dict) -> list:
    a = res.ambiguities or {}
    m = res.metrics
    cfg = res.cfg
    L = []
    rows = [(n, m[n]) for n in m if m[n].get("first_mode_reduction_fft")]
    if rows:
        L.append("## The FFT estimate of the first-mode reduction\n")
        L.append(f"Defined as the paper's measurement is read: one plain (rectangular-window) FFT of each whole "
                 f"{rows[0][1]['first_mode_reduction_fft']['by_record_length'][0]['record_s']:g} s record, the cross "
                 f"spectrum S_Fx and the auto spectrum S_FF summed over the {cfg.seeds} records and then divided "
                 f"(H1 of averaged spectra); the reduction is the open loop's peak minus the loop's below the midpoint "
                 f"of f1 and f2, both in dB.  Cutting the records moves where the bins fall against the resonance; "
                 f"averaging the per-record |H1| instead is the other reading of 'averaged'.\n")
        L.append("| loop | study estimate [dB] | over record lengths [dB] | per-record mean [dB] | exact [dB] | paper [dB] |")
        L.append("| --- | --- | --- | --- | --- | --- |")
        for n, mm in rows:
            fft = mm["first_mode_reduction_fft"]
            rng = fft["range_db"]
            ex = mm.get("first_mode_reduction_db") if mm.get("first_mode_reduction_method") == "exact" else None
            L.append(f"| {n} | {_g(mm.get('first_mode_reduction_db_estimated'), 3)} | "
                     f"{_g(rng[0], 3)}-{_g(rng[1], 3)} | {_g(fft['per_record_mean_db'], 3)} | {_g(ex, 3)} | "
                     f"{PAPER['first_mode_reduction_db'].get(n, '-')} |")
        lens = [f"{r['record_s']:.3g}" for r in rows[0][1]["first_mode_reduction_fft"]["by_record_length"]]
        L.append(f"\nRecord lengths: {', '.join(lens)} s.\n")
    sw = a.get("cavf_amplitude")
    if sw:
        L.append("## CAVF's amplitude and its settling time\n")
        if math.isfinite(sw["t_off_s"]):
            L.append(f"![CAVF settling against amplitude]({CAVF_FIGURE})\n")
        L.append("| A [V] | 5 % [s] | 10 % [s] | tip at switch-off [mm] | chatter band [mm] |\n| --- | --- | --- | --- | --- |")
        for r in sw["rows"]:
            L.append(f"| {r['amplitude_v']:g} | {_g(r['settling_5pct_s'], 3)} | {_g(r['settling_10pct_s'], 3)} | "
                     f"{_g(r['tip_at_off_mm'], 3)} | {r['band_mm']:.3f} |")
        fine = sw["fine_step"]
        rng5, rng10 = sw["settling_5pct_range_s"], sw["settling_10pct_range_s"]
        base = next((r for r in sw["rows"] if r["amplitude_v"] == sw["design_amplitude_v"]), None)
        L.append(f"\nThe chatter band is the static tip deflection under +-A ({sw['static_tip_per_volt_m'] * 1e6:.3g} "
                 f"um/V times A).  ")
        if math.isfinite(sw["t_off_s"]) and rng5:
            inside = sum(1 for r in sw["rows"] if r["tip_at_off_mm"] is not None and r["tip_at_off_mm"] <= r["band_mm"])
            spread = (rng5[1] - rng5[0]) / rng5[1]
            L.append(f"When CAVF switches off at {sw['t_off_s']:g} s the tip lies inside the band in {inside} of the "
                     f"{len(sw['rows'])} runs; the free first mode then decays from there, and the 5 % settling time "
                     f"ranges {_g(rng5[0], 3)}-{_g(rng5[1], 3)} s (10 %: {_g(rng10[0], 3)}-{_g(rng10[1], 3)} s) over "
                     f"A = {sw['rows'][0]['amplitude_v']:g}-{sw['rows'][-1]['amplitude_v']:g} V.  "
                     + (f"It moves by {spread * 100:.0f} % of its largest value: the figure is ill-conditioned, and this "
                        f"range, not one number, is the result." if spread > ILL_CONDITIONED else
                        f"It moves by {spread * 100:.0f} % of its largest value only.")
                     + f"  At A = {fine['amplitude_v']:g} V and dt = {fine['dt_s']:g} s the 5 % settling is "
                     f"{_g(fine['settling_5pct_s'], 3)} s"
                     + (f" against {_g(base['settling_5pct_s'], 3)} s at dt = {cfg.dt:g} s." if base else ".") + "\n")
        else:
            L.append("\n")
    sn = a.get("lqg_sensor_noise")
    if sn:
        L.append("## Sensor noise (the paper's Eq. 23)\n")
        L.append("| reading | LQG-y tip std [mm] / voltage std [V] | LQG-x tip std [mm] / voltage std [V] |\n| --- | --- | --- |")
        for r in sn:
            L.append(f"| {r['reading']} | {r['LQG-y']['tip_std_mm']:.3f} / {r['LQG-y']['voltage_std_v']:.1f} | "
                     f"{r['LQG-x']['tip_std_mm']:.3f} / {r['LQG-x']['voltage_std_v']:.1f} |")
        L.append(f"| paper | {PAPER['tip_std_mm']['LQG-y']:g} / {PAPER['voltage_std_v']['LQG-y']:g} | "
                 f"{PAPER['tip_std_mm']['LQG-x']:g} / {PAPER['voltage_std_v']['LQG-x']:g} |\n")
        gap0 = PAPER["voltage_std_v"]["LQG-y"] - sn[0]["LQG-y"]["voltage_std_v"]
        gap1 = PAPER["voltage_std_v"]["LQG-y"] - sn[1]["LQG-y"]["voltage_std_v"]
        L.append(f"The paper's estimator measures y = C x + v (its Eq. 23) and designs for V = {cfg.sensor_noise:g} V^2; "
                 f"simulating that v (held like the force) changes LQG-y's voltage gap to the paper from {gap0:+.1f} V "
                 f"to {gap1:+.1f} V and barely moves the tip stds.  The main table's figures are "
                 f"{'with' if cfg.lqg_sensor_noise else 'without'} it (the case's lqg_sensor_noise).\n")
    L.extend(sensitivity_table(res, extra))
    return L


def sensitivity_table(res: StudyResult, extra: dict) -> list:
    """One table: per reading of what the paper leaves open, each figure it moves and its spread over the
    reading's values (min-max), beside the paper's."""
    a = res.ambiguities or {}
    rows = []

    def add(reading, figure, vals, paper, unit):
        vals = [v for v in vals if v is not None and math.isfinite(v)]
        if vals:
            rows.append((reading, figure, min(vals), max(vals), paper, unit))

    red = extra.get("reduction_sensitivity") or []
    for key, lab, unit in (("settling_5pct_s", "CGVF 5 % settling", "s"), ("tip_std_mm", "CGVF tip std", "mm"),
                           ("voltage_std_v", "CGVF voltage std", "V")):
        add("material reduction (" + ", ".join(r["reduction"] for r in red) + ")", lab, [r[key] for r in red], PAPER[key]["CGVF"], unit)
    for n in ("LQR-y", "LQG-y", "LQR-x", "LQG-x"):
        add("R, initial field (15/30, 1.5/3.0)", f"{n} 5 % settling", [r[n]["settling_5pct_s"] for r in a.get("initial_R", [])],
            PAPER["settling_5pct_s"][n], "s")
        add("R, white noise (which R = 1)", f"{n} voltage std", [r[n]["voltage_std_v"] for r in a.get("white_noise_R", [])],
            PAPER["voltage_std_v"][n], "V")
    nh = a.get("noise_hold", [])
    add("noise sample interval (0.5-2 ms)", "open-loop tip std", [r["open_tip_std_mm"] for r in nh], PAPER["tip_std_mm"]["open"], "mm")
    add("noise sample interval (0.5-2 ms)", "CGVF / open tip std", [r["cgvf_ratio"] for r in nh],
        PAPER["tip_std_mm"]["CGVF"] / PAPER["tip_std_mm"]["open"], "1")
    for n in ("LQG-y", "LQG-x"):
        add("sensor noise (without, Eq. 23)", f"{n} voltage std", [r[n]["voltage_std_v"] for r in a.get("lqg_sensor_noise", [])],
            PAPER["voltage_std_v"][n], "V")
    sw = a.get("cavf_amplitude")
    if sw and sw.get("settling_5pct_range_s"):
        add(f"CAVF amplitude ({sw['rows'][0]['amplitude_v']:g}-{sw['rows'][-1]['amplitude_v']:g} V)", "CAVF 5 % settling",
            sw["settling_5pct_range_s"], PAPER["settling_5pct_s"]["CAVF"], "s")
    for n, mm in res.metrics.items():
        fft = mm.get("first_mode_reduction_fft")
        if fft and fft.get("range_db"):
            add("FFT bins (record length)", f"{n} reduction", fft["range_db"], PAPER["first_mode_reduction_db"].get(n), "dB")
    if not rows:
        return []
    L = ["## Sensitivity to the readings\n",
         "| reading | figure | spread over the reading | paper | paper inside |\n| --- | --- | --- | --- | --- |"]
    for reading, fig, lo, hi, p, unit in rows:
        inside = "-" if p is None else ("yes" if lo <= p <= hi else "no")
        L.append(f"| {reading} | {fig} | {lo:.3g}-{hi:.3g} {unit} | {'-' if p is None else f'{p:.3g} {unit}'} | {inside} |")
    L.append("\nThe electrode model of the sensor (element-average or equipotential) is not rerun here: "
             "`smartbeam modes --electrode equipotential` shows its frequencies and statics.\n")
    return L
