"""The report's figures of the model and of the sensitivities: geometry and mesh with the mode shapes, the
open-loop and loop frequency responses, and CAVF's settling time against its amplitude."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..studies.study import StudyResult
from . import figstyle as fs

MODEL_FIGURE = "model_geometry_modes.png"
BODE_FIGURE = "bode_open_loop_and_loop_gains.png"
CAVF_FIGURE = "cavf_settling_vs_amplitude.png"


def model_figure(res: StudyResult, path: Path) -> None:
    """Top: side view of the beam (thickness exaggerated), patches and the element boundaries; bottom: the
    flexural mode shapes (transverse displacement, normalised) along the beam."""
    m = res.model
    g = m["geometry"]
    fig, axes = fs.figure(2, 1, (10, 6.5), top=0.92, bottom=0.09, left=0.08, hspace=0.35,
                          gridspec_kw={"height_ratios": [1, 2.4]})
    ax, ax2 = axes[0, 0], axes[1, 0]
    L = g["length_m"] * 1e3
    h = g["core_thickness_m"] * 1e3
    ax.add_patch(_rect(0, -h / 2, L, h, "0.75", "aluminium core"))
    for p in g["patches"]:
        t = p["thickness_m"] * 1e3
        y = h / 2 if p["face"] == "top" else -h / 2 - t
        ax.add_patch(_rect(p["start_m"] * 1e3, y, (p["end_m"] - p["start_m"]) * 1e3, t,
                           "C3" if p["role"] == "actuator" else "C2", f"{p['name']} ({p['face']})"))
    x = np.asarray(m["x_nodes_m"]) * 1e3
    ax.vlines(x, -h / 2 - 1.2, -h / 2 - 0.6, color="k", lw=0.3)
    ax.fill_between([-4, 0], -4, 4, color="0.3", hatch="///", label="clamp")
    ax.set_xlim(-6, L + 4)
    ax.set_ylim(-4, 4)
    ax.set_xlabel("x from the clamp [mm]")
    ax.set_ylabel("z [mm]")
    fs.finish_axes(ax, f"Beam, {g['elements']} elements (ticks: nodes); thickness not to scale", legend_loc="upper right",
                   legend_fontsize=7)
    for i, w in enumerate(m["mode_shapes"]):
        ax2.plot(x, w, lw=1.0, label=f"mode {i + 1}: {res.frequencies_hz[i]:.2f} Hz")
    for p in g["patches"]:
        ax2.axvspan(p["start_m"] * 1e3, p["end_m"] * 1e3, alpha=0.12, color="C3")
    ax2.set_xlabel("x from the clamp [mm]")
    ax2.set_ylabel("transverse displacement (normalised)")
    fs.finish_axes(ax2, "Flexural modes of the modal model (shaded: the patch pair)", legend_loc="lower left")
    fs.save(fig, path)


def _rect(x, y, w, h, color, label):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, color=color, label=label)


def bode_figure(res: StudyResult, path: Path) -> None:
    """Open-loop magnitudes (force -> tip, actuator -> sensor) and each linear design's loop gain |L|."""
    r = res.responses
    f = np.asarray(r["f_hz"])
    fig, axes = fs.figure(1, 2, (11, 4.5), bottom=0.12, top=0.86, wspace=0.22)
    a, b = axes[0]
    a.plot(f, 20 * np.log10(r["tip_per_force"]), "k", lw=1.0, label="force -> tip [dB re 1 m/N]")
    a.plot(f, 20 * np.log10(r["sensor_per_actuator"]), "C0", lw=1.0, label="actuator -> sensor [dB re 1 V/V]")
    a.set_xscale("log")
    a.set_xlabel("frequency [Hz]")
    a.set_ylabel("magnitude [dB]")
    fs.finish_axes(a, "Open loop (4-mode model)", legend_loc="lower left")
    for i, (name, L) in enumerate(r["loops"].items()):
        b.plot(f, 20 * np.log10(L), lw=0.9, ls="-" if i % 2 == 0 else "--", label=name)
    b.axhline(0.0, color="k", lw=0.6)
    b.set_xscale("log")
    b.set_xlabel("frequency [Hz]")
    b.set_ylabel("|L| [dB]")
    fs.finish_axes(b, "Loop gain at the actuator, white-noise designs", legend_loc="lower left")
    fig.suptitle("Frequency responses of the modal model")
    fs.save(fig, path)


def cavf_figure(res: StudyResult, path: Path) -> None:
    """CAVF's 5 % and 10 % settling against the amplitude A, and the tip left at switch-off against the chatter
    band A * static tip per volt."""
    sw = res.ambiguities["cavf_amplitude"]
    rows = sw["rows"]
    A = [r["amplitude_v"] for r in rows]
    fig, axes = fs.figure(1, 2, (11, 4.2), bottom=0.13, top=0.85, wspace=0.25)
    a, b = axes[0]
    for key, lab, st in (("settling_5pct_s", "5 % settling", "o-"), ("settling_10pct_s", "10 % settling", "s--")):
        a.plot(A, [r[key] if math.isfinite(r[key]) else np.nan for r in rows], st, ms=4, lw=1.0, label=lab)
    fine = sw["fine_step"]
    a.plot([fine["amplitude_v"]], [fine["settling_5pct_s"]], "k^", ms=6, label=f"5 %, dt = {fine['dt_s']:g} s")
    a.axvline(sw["design_amplitude_v"], color="0.6", lw=0.8, ls=":", label="the case's A")
    a.set_xlabel("amplitude A [V]")
    a.set_ylabel("settling time [s]")
    fs.finish_axes(a, f"Settling after CAVF switches off at {sw['t_off_s']:g} s", legend_loc="upper left")
    b.plot(A, [r["band_mm"] for r in rows], "k-", lw=1.0, label="chatter band A x static tip/V")
    b.plot(A, [r["tip_at_off_mm"] if r["tip_at_off_mm"] is not None else np.nan for r in rows], "o", ms=4,
           color="C3", label="|tip| at switch-off")
    b.set_xlabel("amplitude A [V]")
    b.set_ylabel("tip [mm]")
    fs.finish_axes(b, "What is left when the law switches off", legend_loc="upper left")
    lo, hi = sw["settling_5pct_range_s"] or (math.nan, math.nan)
    fig.suptitle(f"CAVF's 5 % settling over A: {lo:.3g}-{hi:.3g} s; it follows the tip left at switch-off")
    fs.save(fig, path)


def extra_figures(res: StudyResult, d: Path) -> list:
    """The figures above that this run has data for, into ``d``; their file names."""
    out = []
    if res.model:
        model_figure(res, d / MODEL_FIGURE)
        out.append(MODEL_FIGURE)
    if res.responses:
        bode_figure(res, d / BODE_FIGURE)
        out.append(BODE_FIGURE)
    if (res.ambiguities or {}).get("cavf_amplitude") and math.isfinite(res.ambiguities["cavf_amplitude"]["t_off_s"]):
        cavf_figure(res, d / CAVF_FIGURE)
        out.append(CAVF_FIGURE)
    return out
