"""The shipping gate: a controller's margins on the truth plant against the thresholds it must meet."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..discrete.contract import DiscreteController
from ..ids import LAW_LINEAR
from .loops import PlantGrid, closed_loop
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


# --------------------------------------------------------------------------------------------------------------
# The rig-grade gate (issue 15)
# --------------------------------------------------------------------------------------------------------------

_RIG_GATE_DOC = """The rig-grade gate: what a linear controller must meet on the rig truth plant (smartbeam.rig) to ship.

The margins are those of :mod:`smartbeam.margins` (loop broken at the actuator input, balanced disk margin alpha,
gain interval, delay margin in samples); the requirements (issue 15):

* at the case's residual damping: alpha >= 0.5 (a simultaneous gain range 0.6-1.67 and +-28 deg), stable with
  the actuator gain x0.5 and x2 (6 dB each way), delay margin >= 3 samples;
* at every residual damping of the sweep (0.05 % to 2 %): stable, alpha >= 0.3 (0.74-1.35, +-17 deg), stable at
  x0.5 and x2, delay margin >= 2 samples;
* every natural frequency x0.95 and x1.05 (temperature, an added mass), at 0.1 % residual damping: stable,
  alpha >= 0.3.

The actuator gains (a real gain k at the break: the loop 1 + k L): a gain strictly inside the gain interval
(by 1e-6 of an end) is stable, since the closed loop's poles move continuously with k and reach the unit circle
only where 1 + k L(e^{j theta}) = 0, a real-axis crossing of L, and the interval's ends are the crossings
nearest k = 1 on either side of a loop stable at k = 1.  Any other gain is decided by the closed loop's
eigenvalues with k at the break (beyond a crossing a conditionally stable loop can be stable again).  What this
rests on, that the grid finds every crossing, tests/test_rig_gate.py checks: the verdicts equal the
eigenvalues' at every point of the shipped and the ladder designs.  Each failure names the margin, the point
(damping, frequency scale), the frequency where the margin is lost ("0 Hz (static)" at DC) and the shortfall.
The Monte Carlo part of the gate is :mod:`smartbeam.robustness`'s (piezo constants and amplifier gain in its
scatter).
"""

RIG_DAMPING = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02)
STATIC_HZ = 0.01           # a margin lost below this frequency is lost at DC ("0 Hz (static)")


@dataclass(frozen=True)
class RigGateSpec:
    case_alpha: float = 0.5
    case_delay_samples: float = 3.0
    gains: tuple = (0.5, 2.0)
    damping: tuple = RIG_DAMPING
    sweep_alpha: float = 0.3
    sweep_delay_samples: float = 2.0
    freq_scales: tuple = (0.95, 1.05)
    freq_damping: float = 0.001
    freq_alpha: float = 0.3

    # the names smartbeam.margins.GateSpec has (the headers and codegen print them)
    @property
    def min_disk_alpha(self) -> float:
        return self.case_alpha

    @property
    def min_delay_samples(self) -> float:
        return self.case_delay_samples


def where_hz(f: float) -> str:
    """A frequency where a margin is lost, as the gate prints it."""
    if not math.isfinite(f):
        return "(no crossing)"
    return "0 Hz (static)" if f < STATIC_HZ else f"{f:.1f} Hz"


@dataclass(frozen=True)
class GatePoint:
    """The margins of one plant variant: ``label`` e.g. "residual damping 0.1 %", its requirements, the
    result."""

    label: str
    zeta: float
    freq_scale: float
    margins: LoopMargins
    gains_stable: dict                  # gain -> stable
    min_alpha: float
    min_delay: float | None             # None: not required at this point
    failures: tuple = ()

    def line(self) -> str:
        m = self.margins
        if not m.stable:
            return f"{self.label}: UNSTABLE (pole radius {m.max_radius:.6f})"
        g = ", ".join(f"x{k:g} {'stable' if s else 'UNSTABLE'}" for k, s in self.gains_stable.items())
        return (f"{self.label}: alpha {m.disk_alpha:.3f} at {where_hz(m.disk_freq_hz)}, gain interval "
                f"{m.gain_interval[0]:.3f}..{m.gain_interval[1]:.3g}, delay margin {m.delay_margin_samples:.2f} "
                f"samples at {where_hz(m.delay_freq_hz)}" + (f"; {g}" if g else ""))


@dataclass(frozen=True)
class RigGateResult:
    controller: str
    passed: bool
    points: tuple = ()
    failures: tuple = ()
    spec: RigGateSpec = field(default_factory=RigGateSpec)

    @property
    def nominal(self) -> GatePoint | None:
        return self.points[0] if self.points else None

    @property
    def worst(self) -> GatePoint | None:
        """The damping-sweep point with the smallest disk margin (unstable counts as 0)."""
        sweep = [p for p in self.points if p.freq_scale == 1.0]
        return min(sweep, key=lambda p: p.margins.disk_alpha) if sweep else None

    @property
    def margins(self) -> LoopMargins | None:
        """The margins at the case's residual damping (None for a sign law), as smartbeam.margins.GateResult."""
        return self.points[0].margins if self.points else None

    def summary(self) -> str:
        if not self.points:
            return f"{self.controller}: sign law, linear parts checked only"
        m = self.margins
        assert m is not None  # points is non-empty here
        if not m.stable:
            return f"{self.controller}: UNSTABLE with the rig truth plant"
        worst = self.worst
        assert worst is not None  # points[0] (case damping, rig_gate) has freq_scale 1.0
        w = worst.margins
        fs = [p.margins.disk_alpha for p in self.points if p.freq_scale != 1.0]
        return (f"{self.controller}: disk alpha {m.disk_alpha:.3f} ({m.disk_gain_interval[0]:.3f}..."
                f"{m.disk_gain_interval[1]:.3f}, +-{m.disk_phase_deg:.1f} deg) at {where_hz(m.disk_freq_hz)}, gain "
                f"interval {m.gain_interval[0]:.3f}...{m.gain_interval[1]:.3g}, delay margin "
                f"{m.delay_margin_samples:.2f} samples; worst over residual damping "
                f"{100 * min(self.spec.damping):g}-{100 * max(self.spec.damping):g} %: alpha {w.disk_alpha:.3f}, "
                f"delay {min(p.margins.delay_margin_samples for p in self.points if p.freq_scale == 1.0):.2f} "
                f"samples; frequencies x{min(self.spec.freq_scales):g}/x{max(self.spec.freq_scales):g}: alpha "
                f"{min(fs) if fs else float('nan'):.3f}")

    def banner_lines(self) -> list:
        """The verdict as a generated header's banner prints it (smartbeam.codegen.headers)."""
        sp = self.spec
        return ([f"Rig gate on the rig truth plant (broken at the actuator input; at the case's damping alpha >= "
                 f"{sp.case_alpha:g}, actuator gain x{min(sp.gains):g}/x{max(sp.gains):g} stable, delay >= "
                 f"{sp.case_delay_samples:g} samples; at residual damping {min(sp.damping):g} to {max(sp.damping):g} "
                 f"alpha >= {sp.sweep_alpha:g}, gains stable, delay >= {sp.sweep_delay_samples:g}; frequencies "
                 f"x{min(sp.freq_scales):g}/x{max(sp.freq_scales):g} alpha >= {sp.freq_alpha:g}): "
                 f"{'PASSED' if self.passed else 'FAILED'}."] + ["  " + ln for ln in self.lines()[1:]])

    def lines(self) -> list:
        out = [f"{self.controller}: {'PASS' if self.passed else 'FAIL'}"]
        out += ["  " + p.line() for p in self.points]
        out += ["  fails: " + f for f in self.failures]
        return out


_GAIN_SPARE = 1e-6         # a gain this close (relative) to an end of the gain interval goes to the eigenvalues


def _gain_stable(plant, ctrl, m: LoopMargins, k: float) -> bool:
    """Whether the loop is stable with the real gain ``k`` at the actuator (``_RIG_GATE_DOC`` says why):
    inside the gain interval by its crossings, elsewhere by the closed loop's eigenvalues."""
    if not m.stable:
        return False
    lo, hi = m.gain_interval
    if lo * (1.0 + _GAIN_SPARE) < k < hi * (1.0 - _GAIN_SPARE):
        return True
    return bool(np.max(np.abs(np.linalg.eigvals(closed_loop(plant, ctrl, gain=k)[0]))) < 1.0)


def _point(plant, ctrl, label, zeta, scale, min_alpha, min_delay, gains, same=None, plant_grid=None) -> GatePoint:
    """One point of the gate; ``same``: a point already judged on the same plant (its margins and gain checks
    reused, the requirements this point's); ``plant_grid``: the plant's shared grid response."""
    if same is not None:
        m, gs = same.margins, {k: same.gains_stable[k] for k in map(float, gains)}
    else:
        m = loop_margins(plant, ctrl, plant_grid=plant_grid)
        gs = {float(k): _gain_stable(plant, ctrl, m, float(k)) for k in gains}
    fails = []
    if not m.stable:
        fails.append(f"{label}: unstable (pole radius {m.max_radius:.6f})")
    else:
        if m.disk_alpha < min_alpha:
            fails.append(f"{label}: disk margin alpha {m.disk_alpha:.3f} < {min_alpha:g} (short by "
                         f"{min_alpha - m.disk_alpha:.3f}) at {where_hz(m.disk_freq_hz)}")
        if min_delay is not None and m.delay_margin_samples < min_delay:
            fails.append(f"{label}: delay margin {m.delay_margin_samples:.2f} samples < {min_delay:g} (short by "
                         f"{min_delay - m.delay_margin_samples:.2f}) at the crossover {where_hz(m.delay_freq_hz)}")
        for k, s in gs.items():
            if not s:
                lim = m.gain_interval[0] if k < 1 else m.gain_interval[1]
                fails.append(f"{label}: unstable at actuator gain x{k:g} (stable gain limit x{lim:.3g})")
    return GatePoint(label, float(zeta), float(scale), m, gs, float(min_alpha), min_delay, tuple(fails))


def rig_gate(plant_at, ctrl: DiscreteController, case_damping: float, spec: RigGateSpec = RigGateSpec()) -> RigGateResult:
    """Judge ``ctrl`` against ``spec``; ``plant_at(zeta, freq_scale)`` returns the rig truth plant with residual
    damping zeta and every natural frequency times freq_scale (a :class:`PlantVariants`, :func:`plant_cache`'s,
    also shares each plant's grid response between the controllers judged on it).  A sign law is judged by the
    stability of its linear parts only (smartbeam.analysis.stability.check)."""
    if ctrl.law != LAW_LINEAR:
        chk = check(plant_at(case_damping, 1.0), ctrl)
        fails = () if chk.stable else (f"its linear parts are unstable: {chk.unstable[0].describe()}",)
        return RigGateResult(ctrl.id, chk.stable, (), fails, spec)

    def grid(z, s):     # the plants' grid responses, shared by every controller judged on them (plant_cache's)
        return plant_at.grid(z, s) if isinstance(plant_at, PlantVariants) else None

    pts = [_point(plant_at(case_damping, 1.0), ctrl, f"case damping {100 * case_damping:g} %", case_damping, 1.0,
                  spec.case_alpha, spec.case_delay_samples, spec.gains, plant_grid=grid(case_damping, 1.0))]
    for z in spec.damping:
        same = pts[0] if float(z) == float(case_damping) and set(spec.gains) <= set(pts[0].gains_stable) else None
        pts.append(_point(plant_at(z, 1.0), ctrl, f"residual damping {100 * z:g} %", z, 1.0, spec.sweep_alpha,
                          spec.sweep_delay_samples, spec.gains, same, None if same else grid(z, 1.0)))
    for s in spec.freq_scales:
        pts.append(_point(plant_at(spec.freq_damping, s), ctrl,
                          f"frequencies x{s:g} at {100 * spec.freq_damping:g} %", spec.freq_damping, s,
                          spec.freq_alpha, None, (), plant_grid=grid(spec.freq_damping, s)))
    fails = tuple(f for p in pts for f in p.failures)
    return RigGateResult(ctrl.id, not fails, tuple(pts), fails, spec)


class PlantVariants:
    """``plant_at(zeta, scale)`` over a :class:`smartbeam.discrete.rig.RigTruth`: each variant built once, and its
    response on its grid (:class:`smartbeam.analysis.loops.PlantGrid`) once, for every controller the gate
    judges on it.

    Parameters
    ----------
    rt : RigTruth
        The rig truth whose ``plant(zeta, scale)`` makes the variants.
    plants : dict, optional
        Variants already built, (zeta, scale) -> DiscretePlant (another's :attr:`plants`; their grid responses
        are made afresh).
    """

    def __init__(self, rt, plants: dict | None = None):
        self._rt = rt
        self._plants: dict = dict(plants or {})
        self._grids: dict = {}

    def __getstate__(self):
        # the grid responses hold closures (plant_fr), which do not pickle: a copy (a test run's shared
        # fixture, a worker's payload) keeps the plants and makes its grids afresh
        return {"_rt": self._rt, "_plants": self._plants, "_grids": {}}

    @property
    def plants(self) -> dict:
        """The variants built so far, (zeta, scale) -> DiscretePlant (a copy)."""
        return dict(self._plants)

    def __call__(self, z, s=1.0):
        key = (float(z), float(s))
        if key not in self._plants:
            self._plants[key] = self._rt.plant(z, s)
        return self._plants[key]

    def grid(self, z, s=1.0) -> PlantGrid:
        """The response of ``self(z, s)`` on its grid.

        Parameters
        ----------
        z : float
            The residual damping ratio [-].
        s : float, optional
            The natural frequencies' scale [-].

        Returns
        -------
        PlantGrid
            Made on first use.
        """
        key = (float(z), float(s))
        if key not in self._grids:
            self._grids[key] = PlantGrid(self(z, s))
        return self._grids[key]


def plant_cache(rt) -> PlantVariants:
    """``plant_at(zeta, scale)`` over a :class:`smartbeam.discrete.rig.RigTruth`, each variant built once.

    Parameters
    ----------
    rt : RigTruth
        The rig truth.

    Returns
    -------
    PlantVariants
        Callable as ``plant_at(zeta, scale)``.
    """
    return PlantVariants(rt)
