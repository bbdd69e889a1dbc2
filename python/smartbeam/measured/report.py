"""The identification's outputs: identification.json, identification.md and its two figures (the FRFs measured
against the original and the updated model, magnitude and phase; the stabilisation diagram)."""

from __future__ import annotations

import math

import numpy as np

from .frf import CHANNELS, FRF
from .identify import Identification
from .response import case_frf
from .update import Update

FRF_FIGURE = "frf.png"
STAB_FIGURE = "stabilisation.png"


def results(frf: FRF, idn: Identification, upd: Update, provenance: dict, updated_name: str,
            warned=()) -> dict:
    """The identification.json object (issue 13's schema, with the standard deviations and the fit's figures)."""
    modes = []
    for m, j in zip(idn.modes, upd.pairs):
        row = {"frequency_hz": m.frequency_hz, "damping": m.damping, "sigma_frequency_hz": m.sigma_frequency_hz,
               "sigma_damping": m.sigma_damping, "model_mode": j + 1}
        for c in idn.channels:
            row[f"residue_{c}"] = m.a[c]
            row[f"sigma_residue_{c}"] = m.sigma_a[c]
            row[f"quadrature_{c}"] = m.b[c]
        modes.append(row)
    params = {p.name: {"value": p.value, "sigma": p.sigma, "original": p.original, "unit": p.unit,
                       "status": p.status} for p in upd.parameters}
    return {
        "modes": modes,
        "parameters": params,
        "updated_case": updated_name,
        "fit": {"identification": idn.fit, "residual_terms": idn.residuals, "band_hz": list(idn.band),
                "update": upd.fit, "per_mode": list(upd.per_mode)},
        "residue_convention": "H(s) = sum_i (a_i + b_i s)/(s^2 + 2 zeta_i omega_i s + omega_i^2) + D "
                              "+ R (w_R^2/(s^2 + w_R^2) - 1) + L/s; "
                              "residue = a_i [channel unit (rad/s)^2], quadrature = b_i",
        "notes": list(dict.fromkeys([*warned, *frf.notes, *upd.notes])),  # each once, in the order they arose
        "provenance": provenance,
    }


def clean_json(x):
    """Plain floats (JSON has no numpy types); a non-finite number is None."""
    if isinstance(x, dict):
        return {str(k): clean_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean_json(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def plot_frf(frf: FRF, original, updated, path) -> None:
    """Magnitude and phase of each channel: measured, original model, updated model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..fileio import atomic_savefig

    f = frf.f_hz
    H0, H1 = case_frf(original, f), case_frf(updated, f)
    chans = list(frf.channels)
    fig, axes = plt.subplots(2, len(chans), figsize=(6.5 * len(chans), 6.5), sharex=True, squeeze=False)
    for k, c in enumerate(chans):
        am, ap = axes[0, k], axes[1, k]
        for h, lab, st in ((frf.channels[c], "measured", dict(color="k", lw=1.6)),
                           (H0[c], "original model", dict(color="C0", lw=1, ls="--")),
                           (H1[c], "updated model", dict(color="C3", lw=1))):
            am.semilogx(f, 20 * np.log10(np.abs(h)), label=lab, **st)
            ap.semilogx(f, np.degrees(np.unwrap(np.angle(h))), **st)
        am.set_title(f"{c} [{CHANNELS[c]}]")
        am.set_ylabel(f"|H| [dB re 1 {CHANNELS[c]}]")
        ap.set_ylabel("phase [deg, unwrapped]")
        ap.set_xlabel("frequency [Hz]")
        for a in (am, ap):
            a.grid(alpha=0.3, which="both")
        am.legend()
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def plot_stabilisation(frf: FRF, idn: Identification, path) -> None:
    """LSCF's poles per order (stable ones filled), the picked modes, the FRFs' summed magnitude behind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..fileio import atomic_savefig

    st = idn.stabilisation
    fig, ax = plt.subplots(figsize=(9, 5))
    bg = ax.twinx()
    total = sum(np.abs(h) / np.median(np.abs(h)) for h in frf.channels.values())
    bg.semilogy(frf.f_hz, total, color="0.75", lw=1)
    bg.set_ylabel("sum of the channels' |H| / median (grey)")
    un, sb = st[st[:, 3] == 0], st[st[:, 3] > 0]
    ax.plot(un[:, 1], un[:, 0], "o", mfc="none", mec="C0", ms=4, label="pole")
    ax.plot(sb[:, 1], sb[:, 0], "o", color="C3", ms=4, label="stable (f 1 %, zeta 10 %)")
    for m in idn.modes:
        ax.axvline(m.frequency_hz, color="k", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("LSCF model order")
    ax.set_title("Stabilisation diagram (dotted: identified modes)")
    ax.set_zorder(bg.get_zorder() + 1)
    ax.patch.set_visible(False)
    ax.legend(loc="upper left")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def markdown(frf: FRF, idn: Identification, upd: Update, res: dict, command: str) -> str:
    L = ["# Identification of a measured beam", "", f"Command: `{command}`", "",
         f"Measurement: `{res['provenance']['measurement']}` ({frf.n_lines} lines, {idn.band[0]:g}-{idn.band[1]:g} Hz, "
         f"channels {', '.join(idn.channels)}). Original case: {res['provenance']['original_case']}.", "",
         f"Identification: {idn.fit['method']}; relative misfit (rms over lines): LSFD at LSCF's poles "
         f"{idn.fit['rms_relative_misfit_lsfd']:.4g}, refined {idn.fit['rms_relative_misfit']:.4g} "
         f"(noise estimate {idn.fit['noise_estimate_relative']:.3g}).", "",
         "## Modes", "",
         "| mode | f [Hz] | sigma f [Hz] | zeta | sigma zeta | " + " | ".join(f"a {c}" for c in idn.channels) + " |",
         "|---:|---:|---:|---:|---:|" + "---:|" * len(idn.channels)]
    for m, j in zip(idn.modes, upd.pairs):
        L.append(f"| {j + 1} | {m.frequency_hz:.4f} | {m.sigma_frequency_hz:.2g} | {m.damping:.5f} | "
                 f"{m.sigma_damping:.2g} | " + " | ".join(f"{m.a[c]:.5g} +- {m.sigma_a[c]:.2g}" for c in idn.channels)
                 + " |")
    L += ["", "a: modal constant, H(s) = sum a / (s^2 + 2 zeta omega s + omega^2) + ... [channel unit (rad/s)^2]. The "
          "standard deviations are the noise's (the fit's Jacobian); what the rational form leaves out (a high-pass's "
          "second-order term, a mode just outside the band) is not in them.", "",
          "Residual terms per channel (D feedthrough, R a pseudo-mode at f_R above the band, L/s a high-pass):", ""]
    for c, r in idn.residuals.items():
        L.append(f"* {c}: D = {r['D']:.5g} +- {r['sigma_D']:.2g}, R = {r['R']:.4g} at f_R = {r['f_R_hz']:.4g} Hz, "
                 f"L = {r['L']:.4g}")
    L += ["", f"![stabilisation diagram]({STAB_FIGURE})", "", "## Model updating", "",
          "| parameter | original | updated | sigma | status |", "|---|---:|---:|---:|---|"]
    for p in upd.parameters:
        L.append(f"| {p.name} [{p.unit}] | {p.original:.6g} | {p.value:.6g} | {p.sigma:.2g} | {p.status} |")
    L += ["", f"chi^2 = {upd.fit['chi2']:.4g} for {upd.fit['data']} data and {upd.fit['parameters_fitted']} "
          f"fitted parameters ({upd.fit['evaluations']} FE evaluations; floors {upd.fit['floors']}).", "",
          "| mode | measured [Hz] | original [Hz] | updated [Hz] | error [%] | "
          + " | ".join(f"a {c} error [%]" for c in idn.channels) + " |",
          "|---:|---:|---:|---:|---:|" + "---:|" * len(idn.channels)]
    for r in upd.per_mode:
        L.append(f"| {r['mode']} | {r['measured_hz']:.4f} | {r['original_hz']:.4f} | {r['updated_hz']:.4f} | "
                 f"{r['frequency_error_pct']:+.3f} | "
                 + " | ".join(f"{r[f'constant_error_pct_{c}']:+.2f}" for c in idn.channels) + " |")
    L += ["", "Static gains (measured: the identified modes' a/omega^2 plus D; models: the FE static solve):", "",
          "| channel | measured | original | updated | updated error [%] |", "|---|---:|---:|---:|---:|"]
    for c, s in upd.fit["static"].items():
        L.append(f"| {c} | {s['measured']:.5g} | {s['original']:.5g} | {s['updated']:.5g} | "
                 f"{s['updated_error_pct']:+.2f} |")
    L += ["", f"![FRFs: measured, original and updated model]({FRF_FIGURE})", ""]
    if res["notes"]:
        L += ["## Notes", ""] + [f"* {n}" for n in res["notes"]] + [""]
    L += [f"Updated case: `{res['updated_case']}` (its `[provenance]` table says where it came from); "
          f"`smartbeam codegen --case {res['updated_case']}` designs and gates on it.", ""]
    return "\n".join(L)
