"""The shipping gate: a controller's margins on the truth plant against the thresholds it must meet."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..discrete.contract import DiscreteController
from ..ids import LAW_LINEAR
from .loops import closed_loop
from .margins import LoopMargins, loop_margins
from .stability import check

# Residual damping ratios the gate sweeps (the case's value is checked on top): 0.1 % to 2 %.
GATE_DAMPING = (0.001, 0.0015, 0.002, 0.003, 0.005, 0.0075, 0.01, 0.015, 0.02)



GATE_MIN_DISK_ALPHA = 0.3



GATE_MIN_DELAY_SAMPLES = 2.0



@dataclass(frozen=True)
class GateSpec:
    """What a linear controller must meet on the truth plant to ship (issue 7's defaults)."""

    min_disk_alpha: float = GATE_MIN_DISK_ALPHA
    min_delay_samples: float = GATE_MIN_DELAY_SAMPLES
    damping: tuple = GATE_DAMPING



@dataclass(frozen=True)
class GateResult:
    controller: str
    passed: bool
    margins: LoopMargins | None          # at the case's residual damping (None for the sign law)
    damping_sweep: tuple = ()            # ((zeta, stable, max_radius), ...)
    failures: tuple = ()                 # one sentence per failed requirement
    spec: GateSpec = field(default_factory=GateSpec)

    def summary(self) -> str:
        if self.margins is None:
            return f"{self.controller}: sign law, linear parts checked only"
        m = self.margins
        if not m.stable:
            return f"{self.controller}: UNSTABLE with the truth plant"
        return (f"{self.controller}: disk alpha {m.disk_alpha:.3f} ({m.disk_gain_interval[0]:.3f}..."
                f"{m.disk_gain_interval[1]:.3f}, +-{m.disk_phase_deg:.1f} deg) at {m.disk_freq_hz:.1f} Hz, gain "
                f"interval {m.gain_interval[0]:.3f}...{m.gain_interval[1]:.3g}, delay margin "
                f"{m.delay_margin_samples:.2f} samples at {m.delay_freq_hz:.1f} Hz, stable for residual damping "
                f"{min(z for z, _, _ in self.damping_sweep):g}...{max(z for z, _, _ in self.damping_sweep):g}: "
                f"{'yes' if all(s for _, s, _ in self.damping_sweep) else 'NO'}")



def gate(truth_at, ctrl: DiscreteController, case_damping: float, spec: GateSpec = GateSpec(),
         delay_samples: int = 0) -> GateResult:
    """Judge ``ctrl`` against ``spec``.  ``truth_at(zeta)`` returns the truth plant with residual damping zeta
    (the design modes keep theirs).  The sign law (CAVF) passes on its linear parts' stability alone."""
    if ctrl.law != LAW_LINEAR:
        chk = check(truth_at(case_damping), ctrl)
        why = () if chk.stable else (f"its linear parts are unstable: {chk.unstable[0].describe()}",)
        return GateResult(ctrl.id, chk.stable, None, ((case_damping, chk.stable, chk.max_radius),), why, spec)
    m = loop_margins(truth_at(case_damping), ctrl, delay_samples)
    fails: list[str] = []
    if not m.stable:
        chk = check(truth_at(case_damping), ctrl, delay_samples)
        fails.append(f"unstable with the truth plant at residual damping {case_damping:g}: {chk.unstable[0].describe()}")
    else:
        if m.disk_alpha < spec.min_disk_alpha:
            fails.append(f"disk margin alpha = {m.disk_alpha:.3f} < {spec.min_disk_alpha:g} (short by "
                         f"{spec.min_disk_alpha - m.disk_alpha:.3f}) at {m.disk_freq_hz:.1f} Hz")
        if m.delay_margin_samples < spec.min_delay_samples:
            fails.append(f"delay margin {m.delay_margin_samples:.2f} samples < {spec.min_delay_samples:g} (short by "
                         f"{spec.min_delay_samples - m.delay_margin_samples:.2f}) at the gain crossover "
                         f"{m.delay_freq_hz:.1f} Hz")
    sweep = []
    for z in spec.damping:
        A = closed_loop(truth_at(z), ctrl, delay_samples)[0]
        r = float(np.max(np.abs(np.linalg.eigvals(A))))
        sweep.append((float(z), r < 1.0, r))
    bad = [(z, r) for z, s, r in sweep if not s]
    if bad:
        fails.append("unstable at residual damping " + ", ".join(f"{z:g} (pole radius {r:.6f})" for z, r in bad))
    return GateResult(ctrl.id, not fails, m, tuple(sweep), tuple(fails), spec)
