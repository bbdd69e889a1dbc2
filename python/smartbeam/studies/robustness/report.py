"""The robustness report: the console table, robustness.md, robustness.json (streamed) and robustness.png."""

from __future__ import annotations

import json

import numpy as np

from .settings import GATE_ALPHA, GATE_DELAY_SAMPLES

def _row(res, cid: str) -> list:
    """The cells of one controller's summary: stable, nominal, alpha min / p5 / median, fraction alpha >= gate,
    delay margin p5, fraction meeting the gate."""
    s = res.summary[cid]
    cells = [f"{s['stable']}/{s['samples']} ({100 * s['fraction_stable']:.1f} %)",
             " / ".join(_nom(res.nominal[k][cid]) for k in ("design_mesh", "run_mesh"))]
    if s["law"] == "sign":
        return cells + ["-"] * 6       # the sign law: linear parts only, no margins (said under the table)
    d, dm = s["disk_alpha"], s["delay_margin_samples"]
    return cells + [f"{d['min']:.3f}", f"{d['p05']:.3f}", f"{d['median']:.3f}",
                    f"{100 * s['fraction_alpha_ge_gate']:.1f} %",
                    "inf" if dm["p05"] is None else f"{dm['p05']:.2f}", f"{100 * s['fraction_meets_gate']:.1f} %"]


_HEADS = ("stable", "nominal (case / run mesh)", "alpha min", "p5", "median", f"alpha>={GATE_ALPHA:g}",
          "delay p5", "gate")


def table_lines(res) -> list:
    """The summary table (plain text, one controller per line)."""
    rows = [[cid, *_row(res, cid)] for cid in res.summary]
    heads = ["controller", *_HEADS]
    w = [max(len(str(r[i])) for r in [heads, *rows]) for i in range(len(heads))]
    fmt = lambda r: "  ".join(str(c).ljust(w[i]) if i < 3 else str(c).rjust(w[i])  # noqa: E731
                              for i, c in enumerate(r)).rstrip()
    return [fmt(heads), *[fmt(r) for r in rows],
            f"(disk margin alpha balanced, at the actuator input, an unstable loop counted as 0; delay margin in "
            f"samples; gate: stable, alpha >= {GATE_ALPHA:g} and delay >= {GATE_DELAY_SAMPLES:g} samples; CAVF: its sign "
            f"law is not linear, only its linear parts are checked, no margins)"]


def markdown(res) -> str:
    st = res.settings
    sc = st["scatter"]
    b = st["bounds"]
    out = [f"# As-built scatter: {st['samples']} perturbed beams", "",
           f"Case: {st['case']} ({st['case_source']}). Seed {st['seed']}; controllers designed once on the nominal "
           f"beam ({st['options']['rate_hz']:g} Hz, {st['options']['designs']} designs), each closed around every "
           f"perturbed beam's own truth plant, "
           f"{st.get('truth', 'the truth plant up to %g Hz' % st['options']['truth_cutoff_hz'])} (the loop broken "
           f"at the actuator input). Mesh of the run: {st['run_elements']} "
           f"elements (the case's {st['case_elements']}, refined so that the patches can move in steps of "
           f"{1e3 * st['length_m'] / st['run_elements']:.3g} mm).", "",
           "| controller | stable (95 % interval) | nominal (case mesh / run mesh) | disk alpha min | p5 | median | "
           f"alpha >= {GATE_ALPHA:g} | delay margin p5 [samples] | gate (stable, alpha >= {GATE_ALPHA:g}, delay >= "
           f"{GATE_DELAY_SAMPLES:g}) |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for cid, s in res.summary.items():
        cells = _row(res, cid)
        lo, hi = s["fraction_stable_95ci"]
        cells[0] += f" ({100 * lo:.1f}-{100 * hi:.1f} %)"
        out.append("| " + " | ".join([cid, *cells]) + " |")
    out += ["", "An unstable loop counts as disk margin alpha = 0. CAVF's sign law is not linear: its row checks "
            "only the linear parts (the controller's own recursion and the open-loop plant), as codegen does.", "",
            *_unstable_lines(res),
            "## Scatter", "",
            "| quantity | distribution | bounds |", "| --- | --- | --- |",
            *[f"| {label} | normal, {100 * sc[key]:g} % sd, truncated at {sc['truncation']:g} sd | "
              f"x [{b[key][0]:.3f}, {b[key][1]:.3f}] |"
              for label, key in (("core Young's modulus E", "core_modulus"), ("core density", "core_density"),
                                 ("core thickness", "core_thickness"),
                                 ("each patch's stiffness cE (one factor on the matrix)", "piezo_modulus"),
                                 ("each patch's density", "piezo_density"),
                                 ("each patch's thickness", "piezo_thickness"),
                                 ("each patch's piezoelectric constant d31 = d32", "piezo_d"),
                                 ("the rig's amplifier gain", "amplifier_gain"))],
            f"| each truth mode's damping ratio | lognormal, median nominal, sd of ln {sc['damping_log']:g}, truncated "
            f"at {sc['truncation']:g} sd | "
            f"x [{b['damping_factor'][0]:.3f}, {b['damping_factor'][1]:.3f}] |",
            f"| each patch's position | uniform +-{1e3 * sc['position_m']:g} mm, snapped to the run's mesh | "
            f"[{1e3 * b['position_offset_m'][0]:g}, {1e3 * b['position_offset_m'][1]:g}] mm |", "",
            f"Every draw and every verdict is in robustness.json; the distributions in robustness.png. "
            f"Run: {res.elapsed_s:.1f} s on {res.jobs} process{'es' if res.jobs > 1 else ''}.", ""]
    return "\n".join(out)


def _unstable_lines(res, limit: int = 30) -> list:
    """A section listing the unstable loops (sample, controller, the worst pole's frequency and nearest mode)."""
    bad = [(r["index"], cid, v) for r in res.samples for cid, v in r["loops"].items()
           if not v["stable"] and "unstable_pole_hz" in v]
    if not bad:
        return []
    out = ["## Unstable loops", "", "| sample | controller | largest pole radius | its angle [Hz] | nearest open-loop "
           "pole |", "| --- | --- | --- | --- | --- |"]
    out += [f"| {i} | {cid} | {v['max_radius']:.6f} | {v['unstable_pole_hz']:.1f} | {v['nearest_open_loop_pole']} |"
            for i, cid, v in bad[:limit]]
    if len(bad) > limit:
        out.append(f"| ... | {len(bad) - limit} more in robustness.json | | | |")
    return out + [""]


def _nom(rec: dict) -> str:
    txt = "stable" if rec["stable"] else "UNSTABLE"
    if rec.get("disk_alpha") is not None:
        txt += f", alpha {rec['disk_alpha']:.3f}"
    return txt


def result_json_parts(res):
    """robustness.json as a stream of text pieces, the same text as ``json.dumps(data, indent=1)`` of the whole
    (tests/test_robustness.py checks it), without holding every record's text at once: the document with an
    empty sample list, and the records dumped one by one at their depth (2) in its place."""
    data = {"settings": res.settings, "nominal": res.nominal, "summary": res.summary, "samples": [],
            "run": {"elapsed_s": res.elapsed_s, "jobs": res.jobs}}
    text = json.dumps(data, indent=1, allow_nan=False) + "\n"
    head, mark, tail = text.partition('\n "samples": [],\n')
    assert mark, "the samples key is at depth 1"
    yield head + '\n "samples": [\n'
    first = True
    for rec in res.samples:
        body = "\n".join("  " + line for line in json.dumps(rec, indent=1, allow_nan=False).split("\n"))
        yield ("" if first else ",\n") + body
        first = False
    yield "\n ],\n" + tail


def result_json(res) -> str:
    """robustness.json as one string (small runs, tests)."""
    return "".join(result_json_parts(res))


def plot_png(res) -> bytes:
    """Left: the fraction stable per controller (95 % intervals); right: the empirical CDF of the disk margin of
    every linear controller, the gate alpha = 0.3 marked."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = list(res.summary)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.8))
    frac = np.array([res.summary[c]["fraction_stable"] for c in ids])
    ci = np.array([res.summary[c]["fraction_stable_95ci"] for c in ids])
    y = np.arange(len(ids))
    ax1.barh(y, 100 * frac, xerr=100 * np.abs(ci.T - frac), color=["C0" if res.summary[c]["law"] == "linear"
                                                                     else "C7" for c in ids], capsize=3)
    ax1.set_yticks(y, [c + (" (linear parts)" if res.summary[c]["law"] == "sign" else "") for c in ids])
    ax1.invert_yaxis()
    ax1.set_xlim(0, 100)
    ax1.set_xlabel("beams with a stable loop [%]")
    ax1.set_title(f"{res.settings['samples']} as-built beams")
    ax1.grid(alpha=0.3, axis="x")
    # colour per design, line style per scenario (CGVF's two scenarios are the same controller: the dashed line
    # lies on the solid one)
    names = list(dict.fromkeys(res.summary[c]["name"] for c in ids))
    for cid in ids:
        if res.summary[cid]["law"] != "linear":
            continue
        a = np.sort(np.array([r["loops"][cid]["disk_alpha"] for r in res.samples], dtype=float))
        ax2.step(a, np.arange(1, a.size + 1) / a.size * 100, where="post", label=cid,
                 color=f"C{names.index(res.summary[cid]['name'])}",
                 ls="-" if res.summary[cid]["scenario"] == "initial" else "--")
    ax2.axvline(GATE_ALPHA, color="k", ls=":", lw=1.5, label=f"gate alpha = {GATE_ALPHA:g}")
    ax2.set_xlabel("disk margin alpha (balanced; unstable = 0)")
    ax2.set_ylabel("beams with a margin <= alpha [%]")
    ax2.set_title("disk margin at the actuator input")
    ax2.set_ylim(0, 100)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()

