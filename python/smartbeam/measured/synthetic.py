"""A measurement the package did not make the easy way: the FRFs of a (perturbed) FE beam through a rig's
imperfections, for tests, the benchmark and the README's example.

Imperfections: a first-order high-pass s/(s + w_h) on the sensor channels (a charge amplifier's corner
``highpass_hz``), complex noise proportional to |H| (``noise`` relative, H1's error at a given coherence), and a
grid of ``lines`` equally spaced frequencies from ``f_lo`` to ``f_hi`` chosen by the caller (off the modes).
"""

from __future__ import annotations

import numpy as np

from ..model.case import Case
from .frf import FRF, clean
from .response import case_frf


def measure(case: Case, f_lo: float = 2.0, f_hi: float = 450.0, lines: int = 2000, noise: float = 0.01,
            highpass_hz: float = 0.5, seed: int = 13, channels=("phi_s/phi_a", "w_tip/F")) -> FRF:
    """The FRF of ``case`` as a rig would measure it (module docstring)."""
    f = np.linspace(f_lo, f_hi, lines)
    H = case_frf(case, f)
    rng = np.random.default_rng(seed)
    s = 2j * np.pi * f
    hp = s / (s + 2 * np.pi * highpass_hz) if highpass_hz > 0 else 1.0
    out = {}
    for c in channels:
        h = H[c] * (hp if c.startswith("phi_s") else 1.0)
        e = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) / np.sqrt(2.0)
        out[c] = h * (1.0 + noise * e)
    return clean(f, out, f"<synthetic {case.name}>")
