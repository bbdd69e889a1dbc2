"""The report's figures in the manner of the paper's Figs. 3-9, and the comparison chart.

Axes as the paper's: tip displacement +-1.5 mm and voltage +-500 V (a curve beyond them is clipped, and the
peak voltage is in the tables); the 5 % and 10 % settling bands of the initial field drawn on its tip panels;
CAVF's switch-off time marked.  Style and speed: smartbeam.report.figstyle.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from ..control.studyconfig import LOOPS
from ..studies.study import PAPER, StudyResult
from . import figstyle as fs

LABELS = {
    "settling_5pct_s": ("5 % settling time, initial field", "s"),
    "settling_10pct_s": ("10 % settling time, initial field", "s"),
    "tip_std_mm": ("tip displacement std, white noise", "mm"),
    "voltage_std_v": ("control voltage std, white noise", "V"),
    "first_mode_reduction_db": ("first-resonance reduction (estimated from FFTs of the records, as the paper)", "dB"),
}

TIP_LIMIT_MM = 1.5       # the paper's Figs. 3-6 axes
VOLTAGE_LIMIT_V = 500.0

# (loop, its line style): the second loop of a panel dashed and in another colour, drawn thinner on top, so
# that two nearly equal voltages (LQR and LQG of Fig. 6) stay distinguishable.
_STYLE = ({"color": "C0", "lw": 1.1, "ls": "-"}, {"color": "C3", "lw": 0.7, "ls": "--"})


def time_figure(res: StudyResult, records: dict, pairs, path: Path, title: str, initial: bool) -> None:
    """Tip displacement (top) and voltage (bottom) of two panels of loops against the open loop; log time from
    1 ms for the initial field (the paper's axes), linear for the white noise."""
    fig, axes = fs.figure(2, 2, (11, 7), sharex=True, top=0.9, hspace=0.12)
    cfg = res.cfg
    for col, (left, right, sub) in enumerate(pairs):
        ax_t, ax_v = axes[0, col], axes[1, col]
        t = records["open"]["t"]
        sel = t >= 1e-3 if initial else slice(None)
        for ax in (ax_t, ax_v):
            if initial:
                ax.set_xscale("log")
        x = t[sel]
        ax_t.plot(*fs.envelope(x, records["open"]["tip"][sel] * 1e3, initial), color="0.6", lw=0.8,
                  label="open loop")
        for name, st in zip((left, right), _STYLE):
            if name is None:
                continue
            ax_t.plot(*fs.envelope(x, records[name]["tip"][sel] * 1e3, initial), label=name, **st)
            ax_v.plot(*fs.envelope(x, records[name]["voltage"][sel], initial), label=name, **st)
        if initial:
            x0 = res.x0_tip * 1e3
            for frac, ls in ((0.05, ":"), (0.10, "-.")):
                for sgn in (1, -1):
                    ax_t.axhline(sgn * frac * x0, color="k", lw=0.6, ls=ls,
                                 label=f"{frac * 100:g} % band" if sgn > 0 else None)
            for name in (left, right):
                if name == "CAVF" and math.isfinite(cfg.designs["initial"]["CAVF"]["off"]):
                    off = cfg.designs["initial"]["CAVF"]["off"]
                    for ax in (ax_t, ax_v):
                        ax.axvline(off, color="C2", lw=0.9, label=f"CAVF off at {off:g} s" if ax is ax_t else None)
        if cfg.voltage_limit <= VOLTAGE_LIMIT_V:
            for sgn in (1, -1):
                ax_v.axhline(sgn * cfg.voltage_limit, color="r", lw=0.6, ls=":")
            # named on the line: the loops' legend above serves this panel too (one legend fewer per column);
            # under it when the line is near the panel's top edge (above it, the name would leave the panel)
            above = cfg.voltage_limit < 0.9 * VOLTAGE_LIMIT_V
            ax_v.annotate(f"+/-{cfg.voltage_limit:g} V limit", (0.01, cfg.voltage_limit), color="r", fontsize=8,
                          xycoords=("axes fraction", "data"), xytext=(0, 2 if above else -2),
                          textcoords="offset points", va="baseline" if above else "top")
        ax_t.set_ylim(-TIP_LIMIT_MM, TIP_LIMIT_MM)
        ax_v.set_ylim(-VOLTAGE_LIMIT_V, VOLTAGE_LIMIT_V)
        ax_t.set_ylabel("tip displacement [mm]")
        ax_v.set_ylabel("control voltage [V]")
        ax_v.set_xlabel("time (log) [s]" if initial else "time [s]")
        loc = "lower left" if initial else "upper right"
        fs.finish_axes(ax_t, sub, legend_loc=loc)
        fs.finish_axes(ax_v)
    fig.suptitle(title)
    fs.save(fig, path)


def receptance_figure(res: StudyResult, names, path: Path, title: str) -> None:
    rc = res.receptance
    fig, axes = fs.figure(1, len(names), (11, 4.5), sharey=True, bottom=0.11, top=0.86, wspace=0.08)
    for ax, name in zip(axes[0], names):
        o, e = rc["open"], rc[name]
        ax.plot(o["f_est"], 20 * np.log10(np.abs(o["H_est"])), color="0.6", lw=0.8, label="open, estimated")
        ax.plot(o["f"], 20 * np.log10(np.abs(o["H"])), color="k", lw=0.6, ls=":", label="open, analytic")
        ax.plot(e["f_est"], 20 * np.log10(np.abs(e["H_est"])), "C0", lw=0.9, label=f"{name}, estimated (H1)")
        if "H" in e:
            ax.plot(e["f"], 20 * np.log10(np.abs(e["H"])), "C3", lw=0.8, ls="--", label=f"{name}, analytic")
        ax.set_xlim(0, 400)
        ax.set_ylim(-120, 0)
        ax.set_xlabel("frequency [Hz]")
        fs.finish_axes(ax, name, legend_loc="lower left")
    axes[0, 0].set_ylabel("receptance [dB re 1 m/N]")
    fig.suptitle(title)
    fs.save(fig, path)


PAPER_FIGURES = (
    ("fig3_initial_velocity_feedback.png", "Fig. 3: initial field, CGVF and CAVF"),
    ("fig4_initial_optimal.png", "Fig. 4: initial field, LQR and LQG"),
    ("fig5_white_noise_velocity_feedback.png", "Fig. 5: white noise, CGVF and CAVF"),
    ("fig6_white_noise_optimal.png", "Fig. 6: white noise, LQR and LQG"),
    ("fig7_receptance_velocity_feedback.png", "Fig. 7: receptance, CGVF and CAVF"),
    ("fig8_receptance_output_weighting.png", "Fig. 8: receptance, output weighting"),
    ("fig9_receptance_state_weighting.png", "Fig. 9: receptance, state weighting"),
)


def paper_figures(res: StudyResult, d: Path) -> None:
    """Figs. 3-9 and the comparison chart into the folder ``d``."""
    noise_records = {n: res.receptance[n]["record"] for n in res.receptance}
    vel = [("CGVF", None, "CGVF"), ("CAVF", None, "CAVF")]
    opt = [("LQR-y", "LQG-y", "output weighting y"), ("LQR-x", "LQG-x", "state weighting x")]
    names = [f for f, _ in PAPER_FIGURES]
    time_figure(res, res.initial, vel, d / names[0], "Initial displacement field: velocity feedback (paper Fig. 3)",
                True)
    time_figure(res, res.initial, opt, d / names[1], "Initial displacement field: LQR and LQG (paper Fig. 4)", True)
    seed = f" (seed {res.cfg.first_seed})"
    time_figure(res, noise_records, vel, d / names[2], "White-noise tip force: velocity feedback (paper Fig. 5)" + seed,
                False)
    time_figure(res, noise_records, opt, d / names[3], "White-noise tip force: LQR and LQG (paper Fig. 6)" + seed,
                False)
    receptance_figure(res, ["CGVF", "CAVF"], d / names[4], "Tip point receptance (paper Fig. 7)")
    receptance_figure(res, ["LQR-y", "LQG-y"], d / names[5], "Tip point receptance (paper Fig. 8)")
    receptance_figure(res, ["LQR-x", "LQG-x"], d / names[6], "Tip point receptance (paper Fig. 9)")
    comparison_figure(res, d / "comparison_with_paper.png")


def comparison_figure(res: StudyResult, path) -> None:
    """Our figures beside the paper's, one panel per figure of merit: a bar pair per loop, the title wrapped to
    its panel, the unit on the y axis, every reduction the estimate (2 s FFTs, as the paper measured it)."""
    fig, axes = fs.figure(2, 3, (13, 7.5), left=0.06, right=0.99, bottom=0.1, top=0.87, wspace=0.28, hspace=0.62)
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
    fs.save(fig, path)
