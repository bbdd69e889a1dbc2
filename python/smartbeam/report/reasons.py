"""The "why" column of the comparison: one sentence per (figure, loop) more than 15 % from the paper, each chosen
by what this run computed and quoting only this run's numbers.

A sentence is written only when its evidence is in the run (the reading tables of smartbeam.studies.study and
.sensitivity) and says what that evidence shows, whichever way it points: a reading that brackets the paper's
figure is said to, one that does not is said not to.  Nothing is fixed text per figure: with another record
length, another case or without the readings, the sentences change or are left out.  The paper's figures
explain our model of the paper's beam only: another beam gets no sentences (the paper is shown for orientation).
"""

from __future__ import annotations

import math

from ..studies.study import PAPER, StudyResult
from .sections import ILL_CONDITIONED


def _fmt(v, nd=3):
    return "-" if v is None else (f"{v:.{nd}g}" if abs(v) < 1000 else f"{v:.0f}")


def _span(vals):
    vals = [v for v in vals if v is not None and math.isfinite(v)]
    return (min(vals), max(vals)) if vals else None


def _brackets(span, p) -> bool:
    return span is not None and span[0] <= p <= span[1]


def record_s(cfg) -> float:
    """The white-noise records' length: cfg.duration rounded up to whole hold intervals, as the study runs them."""
    return cfg.steps(cfg.duration) * cfg.dt


def _reading_sentence(what: str, span, p, unit: str, where: str) -> str:
    verdict = "brackets" if _brackets(span, p) else "does not reach"
    return f"{what} spans {_fmt(span[0])}-{_fmt(span[1])} {unit}, which {verdict} the paper's {p:g} {unit} ({where})"


def reasons(res: StudyResult, extra: dict) -> dict:
    """(figure key, loop) -> sentence; empty for a case that is not the paper's beam."""
    if not extra.get("builtin", True):
        return {}
    cfg, m, a = res.cfg, res.metrics, res.ambiguities or {}
    out = {}
    red = extra.get("reduction_sensitivity") or []
    for key, unit in (("settling_5pct_s", "s"), ("settling_10pct_s", "s"), ("tip_std_mm", "mm"),
                      ("voltage_std_v", "V")):
        p = PAPER.get(key, {}).get("CGVF")
        span = _span([r.get(key) for r in red])
        if p is not None and span is not None:
            out[(key, "CGVF")] = _reading_sentence("CGVF over the two material reductions", span, p, unit,
                                                   "table 'Beam reduction'")
    sweep = a.get("cavf_amplitude")
    if sweep:
        for key, rng in (("settling_5pct_s", "settling_5pct_range_s"), ("settling_10pct_s", "settling_10pct_range_s")):
            if sweep.get(rng) is None or key not in PAPER or "CAVF" not in PAPER[key]:
                continue
            lo, hi = sweep[rng]
            A = [r["amplitude_v"] for r in sweep["rows"]]
            ill = (hi - lo) / hi > ILL_CONDITIONED
            out[(key, "CAVF")] = (
                f"{'ill-conditioned' if ill else 'amplitude'}: CAVF switches off at {sweep['t_off_s']:g} s with the tip anywhere inside its chatter "
                f"band, so over A = {min(A):g}-{max(A):g} V this figure ranges {_fmt(lo)}-{_fmt(hi)} s "
                f"({'bracketing' if lo <= PAPER[key]['CAVF'] <= hi else 'not bracketing'} the paper's "
                f"{PAPER[key]['CAVF']:g} s; table 'CAVF's amplitude')")
    ir = a.get("initial_R") or []
    for name in ("LQR-y", "LQG-y", "LQR-x", "LQG-x"):
        span = _span([r[name]["settling_5pct_s"] for r in ir])
        if span is not None:
            s = _reading_sentence(f"{name} over the R readings", span, PAPER["settling_5pct_s"][name], "s",
                                  "table 'R in the initial-field case'")
            if name == "LQG-y":
                d = m["LQG-y"]["settling_5pct_s"] / m["LQR-y"]["settling_5pct_s"] - 1.0
                s += (f"; our estimator (q = {cfg.plant_noise:g} N^2, V = {cfg.sensor_noise:g} V^2) settles "
                      f"{d * 100:+.0f} % against LQR-y, the paper's {PAPER['settling_5pct_s']['LQG-y'] / PAPER['settling_5pct_s']['LQR-y'] * 100 - 100:+.0f} %")
            out[("settling_5pct_s", name)] = s
    sn = a.get("lqg_sensor_noise") or []
    if len(sn) == 2:
        for name in ("LQG-y", "LQG-x"):
            v0, v1 = sn[0][name]["voltage_std_v"], sn[1][name]["voltage_std_v"]
            p = PAPER["voltage_std_v"][name]
            closer = abs(v1 - p) < abs(v0 - p)
            out[("voltage_std_v", name)] = (
                f"with the sensor noise of the paper's Eq. (23) it is {_fmt(v1)} V instead of {_fmt(v0)} V "
                f"({'nearer' if closer else 'not nearer'} the paper's {p:g} V; table 'Sensor noise')")
    for name in PAPER["tip_std_mm"]:
        if name == "open" or name not in m:
            continue
        r, p = m[name]["tip_std_ratio"], PAPER["tip_std_mm"][name] / PAPER["tip_std_mm"]["open"]
        lo, hi = m[name]["tip_std_ratio_mc_p5"], m[name]["tip_std_ratio_mc_p95"]
        out[("tip_std_mm", name)] = (
            f"the ratio to the open loop, free of the noise's unstated scale, is {r:.2f} against the paper's {p:.2f} "
            f"({(r / p - 1) * 100:+.0f} %); single {record_s(cfg):g} s records spread over {lo:.2f}-{hi:.2f} (5-95 %)"
            f"{', which includes the paper' if lo <= p <= hi else ''}")
    paper_open = PAPER["tip_std_mm"]["open"]
    rows = a.get("noise_hold") or []
    near = min(rows, key=lambda r: abs(r["open_tip_std_mm"] - paper_open)) if rows else None
    hold_note = (f" ({near['hold_s'] * 1e3:g} ms would give {near['open_tip_std_mm']:.3f} mm)"
                 if near is not None and abs(near["hold_s"] - cfg.noise_hold) > 1e-12 else "")
    out[("tip_std_mm", "open")] = (
        f"the paper's {paper_open:g} mm is one 2 s record (which scatters: our {record_s(cfg):g} s records spread over "
        f"{_fmt(m['open']['tip_std_mm_mc_p5'])}-{_fmt(m['open']['tip_std_mm_mc_p95'])} mm, 5-95 %); ours is the exact "
        f"stationary value for {cfg.noise_hold * 1e3:g} ms noise samples, whose interval the paper does not give"
        f"{hold_note}; compare the ratios to the open loop")
    return out


def reduction_reason(m: dict, paper: float, cfg, f1_hz: float, zeta1: float) -> str:
    """Why a first-resonance reduction differs: how the estimate moves with the estimator and with where the
    bins fall, and the exact value where the loop has one (linear loops only)."""
    est = m.get("first_mode_reduction_db_estimated")
    if est is None:
        return m.get("first_mode_reduction_estimate_note", "no estimate")
    parts = []
    if m.get("first_mode_reduction_method") == "exact":
        parts.append(f"exact (analytic receptance) {m['first_mode_reduction_db']:.1f} dB")
    fft = m.get("first_mode_reduction_fft") or {}
    span = fft.get("range_db")
    if span:
        lens = [r["record_s"] for r in fft["by_record_length"]]
        parts.append(f"the study's estimate moves over {span[0]:.1f}-{span[1]:.1f} dB with where the bins fall "
                     f"(records cut to {min(lens):.3g}-{max(lens):.3g} s)")
    if fft.get("per_record_mean_db") is not None:
        parts.append(f"averaging per-record |H1| instead of the spectra gives {fft['per_record_mean_db']:.1f} dB")
    vals = [v for v in ([m.get("first_mode_reduction_db")] if m.get("first_mode_reduction_method") == "exact" else [])
            + list(span or []) + [fft.get("per_record_mean_db")] if v is not None]
    bin_hz, band = 1.0 / record_s(cfg), 2.0 * zeta1 * f1_hz
    parts.append(f"{bin_hz:.3g} Hz bins are {'wider' if bin_hz > band else 'narrower'} than the first mode's "
                 f"{band:.2g} Hz half-power band")
    inside = vals and min(vals) <= paper <= max(vals)
    return "; ".join(parts) + (f"; the paper's {paper:g} dB lies {'within' if inside else 'outside'} these values"
                               if vals else "")
