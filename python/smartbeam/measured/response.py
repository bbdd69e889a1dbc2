"""The frequency responses of a case's FE model, in the channels of :mod:`smartbeam.measured.frf`.

Every FE mode below ``f_max`` (default 10 kHz, well above any measured band) with its damping (the case's ratios
for its first flexural modes, ``residual_damping`` for the others), plus the static correction of the modes above
(:func:`smartbeam.model.statics.static_correction`): the model's "truth" seen through a measurement's channels.
"""

from __future__ import annotations

import numpy as np

from ..model.assembly import assemble
from ..model.case import Case
from ..model.modal import modal_model, solve_modes
from ..model.statics import static_correction

F_MAX = 10_000.0


def case_frf(case: Case, f_hz, f_max: float = F_MAX) -> dict:
    """{channel: complex response at f_hz} of ``case`` (module docstring)."""
    fe = assemble(case)
    modes = solve_modes(fe, count=case.modes + 4, f_max=f_max)
    zeta, j = [], 0
    for flex in modes.flexural:
        if flex and j < len(case.damping):
            zeta.append(case.damping[j])
            j += 1
        else:
            zeta.append(case.residual_damping)
    mm = modal_model(case, fe, modes, damping=zeta)
    D = static_correction(fe, mm)
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)[:, None]
    den = s * s + 2 * mm.zeta * mm.omega * s + mm.omega ** 2
    out = {"phi_s/phi_a": ((mm.c_sens * -mm.b_act) / den).sum(axis=1) + D[0, 0],
           "w_tip/F": ((mm.t_tip * mm.f_tip) / den).sum(axis=1) + D[1, 1],
           "phi_s/F": ((mm.c_sens * mm.f_tip) / den).sum(axis=1) + D[0, 1]}
    return out


def check_scale(frf, case: Case, factor: float = 10.0) -> None:
    """Refuse a channel whose level is ``factor`` or more away from the case model's (median over the band of
    |H_measured| / |H_model|): a channel in the wrong unit (mm/N for m/N, mV for V) would otherwise be "fitted"
    by absurd parameters.  The message names the channel, the ratio and the unit expected."""
    from .frf import CHANNELS, MeasurementError

    H = case_frf(case, frf.f_hz)
    for c, h in frf.channels.items():
        ratio = float(np.median(np.abs(h) / np.abs(H[c])))
        if not 1.0 / factor < ratio < factor:
            guess = {1e3: "milli-units (mm, mV)", 1e6: "micro-units (um, uV)", 1e-3: "kilo-units (kN, kV)"}
            near = min(guess, key=lambda g: abs(np.log10(ratio / g)))
            hint = f"; is it in {guess[near]}?" if abs(np.log10(ratio / near)) < 0.5 else ""
            raise MeasurementError(f"{frf.source}: channel {c}: its level is {ratio:.3g} times the case model's "
                                   f"(median over {frf.f_hz[0]:g}-{frf.f_hz[-1]:g} Hz); the channel's unit is "
                                   f"{CHANNELS[c]}{hint}")
