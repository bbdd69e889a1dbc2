"""Python reference of the firmware's discrete loop, exactly as firmware/GENERATED_HEADERS.md specifies it.

It reads the same arrays the generated headers carry, from the dataclasses of smartbeam.pipeline (not by
parsing C), so that tests can compare the C++ firmware with it sample by sample:

* :class:`ReferenceController` is the contract's step algorithm line by line: latched faults (1 non-finite
  input, 2 input out of range, 3 non-finite state/output, 4 the saturation watchdog's leaky count reaching
  SAT_WATCHDOG_STEPS), correction ``zc = F z + G y``, law input
  ``v = H zc + J y``, the on-window, the linear or sign law (sign(0) = 0, NaN stays NaN), saturation, and the
  update ``z = P zc + Q u_sat + S y`` with the *applied* voltage.  A faulted step returns 0 V and neither
  updates the state nor advances the step counter; ``reset()`` zeroes z and k and clears the fault.
* :class:`ReferencePlant` is the block-diagonal truth plant of ``smartbeam_plant.h`` in the contract's
  interleaved state order, computed as the firmware's block plant does it (per mode, the same operand order),
  with the feedthrough D on the input held over the previous interval: ``y_k = C x_k + D w_{k-1}``.
* :class:`Converter` is the rig's ADC / DAC (b bits, range +-R, mid-tread, saturating, round half away from
  zero), bit-equal to firmware/include/smartbeam/rig.hpp in double.
* :func:`run_loop` is the closed loop of the contract::

      y_k = C x_k + D w_{k-1},          w_{k-1} = [u_applied_{k-1}, F_{k-1}]
      c_k = step(adc(y_k[0]))
      u_applied_k = dac(c_{k-N})        (N = delay_samples; 0 V for k < N)
      x_{k+1} = Ad x_k + Bd [u_applied_k, F_k]

  recording t_k, tip y_k[1], sensor y_k[0] (before the ADC), u_applied_k and the fault code after the step.
  The white-noise force is smartbeam.control.noise.held_force (the contract's portable generator); w_{-1} is
  [0, held_force_n]: the initial field's holding force (released at t = 0, still seen by the sample at t_0),
  0 from rest.
* The same plant as one linear system (the held input and the delay line as extra states) is
  :func:`smartbeam.analysis.loops.plant_matrices`, where the margins of the linear loop use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.noise import held_force
from ..errors import InputError
from ..ids import LAW_LINEAR, LAW_SIGN, controller_id
from .contract import MAX_DELAY_SAMPLES, DiscreteController, DiscretePlant  # noqa: F401  (re-exported)

CONVERTER_BITS = (2, 24)      # rig.hpp kMinConverterBits, kMaxConverterBits

FAULT_NONE = 0
FAULT_NON_FINITE_INPUT = 1
FAULT_INPUT_OUT_OF_RANGE = 2
FAULT_NON_FINITE_STATE = 3
FAULT_SATURATED = 4


def _sign(v: float) -> float:
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return v          # +-0 stays that zero; NaN stays NaN (then fault 3)


class _InputCheck:
    """The contract's input checks, shared by every controller: a latched fault, then a non-finite or
    out-of-range sample latches one (``self.fault``, ``self.y_max``)."""

    fault: int      # the latched fault code (FAULT_NONE until one latches)
    y_max: float    # the sensor range [V]

    def _rejects(self, y: float) -> bool:
        if self.fault != FAULT_NONE:
            return True
        if not math.isfinite(y):
            self.fault = FAULT_NON_FINITE_INPUT
            return True
        if abs(y) > self.y_max:
            self.fault = FAULT_INPUT_OUT_OF_RANGE
            return True
        return False


class ReferenceController(_InputCheck):
    """The generic discrete controller of the contract, in double precision."""

    def __init__(self, ctrl: DiscreteController):
        self.ctrl = ctrl
        self.F = np.array(ctrl.F, dtype=float)
        self.G = np.array(ctrl.G, dtype=float)
        self.H = np.array(ctrl.H, dtype=float)
        self.J = float(ctrl.J[0])
        self.P = np.array(ctrl.P, dtype=float)
        self.Q = np.array(ctrl.Q, dtype=float)
        self.S = np.array(ctrl.S, dtype=float)
        self.Z0 = np.array(ctrl.z0, dtype=float)
        self.law = int(ctrl.law)
        if self.law not in (LAW_LINEAR, LAW_SIGN):
            raise InputError(f"{ctrl.id}: unknown law {ctrl.law!r}")
        self.amplitude = float(ctrl.amplitude_v)
        self.start = int(ctrl.on_start_step)
        self.stop = int(ctrl.on_stop_step)
        self.u_max = float(ctrl.u_max_v)
        self.y_max = float(ctrl.y_max_v)
        self.watchdog = int(ctrl.watchdog_steps)
        self.leak = int(ctrl.watchdog_leak)
        n = self.F.shape[0]
        # The firmware refuses these specs where it constructs them (fault 5); the reference refuses them too.
        shapes = {"F": (n, n), "G": (n,), "H": (n,), "P": (n, n), "Q": (n,), "S": (n,), "Z0": (n,)}
        for nm, shape in shapes.items():
            if getattr(self, nm).shape != shape:
                raise InputError(f"{ctrl.id}: {nm} has shape {getattr(self, nm).shape}, expected {shape}")
        # (u_max_v = inf is the reference's unsaturated loop: allowed here, never in a header.)
        if not self.u_max > 0 or not self.y_max > 0 or self.watchdog < 0 or self.leak < 0:
            raise InputError(f"{ctrl.id}: u_max_v and y_max_v must be > 0 (not NaN), the watchdog and its leak >= 0")
        if self.start < 0 or (self.stop != -1 and self.stop < self.start):
            raise InputError(f"{ctrl.id}: on window: on_start_step >= 0, on_stop_step -1 or >= on_start_step")
        if self.law == LAW_SIGN and not self.amplitude > 0:
            raise InputError(f"{ctrl.id}: the sign law needs amplitude_v > 0")
        self.reset()

    def reset(self) -> None:
        self.z = np.zeros(self.F.shape[0])
        self.k = 0
        self.fault = FAULT_NONE
        self.saturated = 0  # the watchdog's count

    def in_window(self, k: int) -> bool:
        return k >= self.start and (self.stop == -1 or k < self.stop)

    def law_output(self, k: int, z: np.ndarray, y: float):
        """The contract's step before saturation, as a pure function of the step index ``k``, the state ``z``
        and the sample ``y`` [V]: (zc, u) with zc = F z + G y and u the law's voltage [V] (0 outside the
        on-window).  :meth:`step` and :func:`smartbeam.interop.controller_to_control` both use it."""
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is fault 3 in step, as in the firmware
            zc = self.F @ z + self.G * y
            v = float(self.H @ zc) + self.J * y
        if not self.in_window(k):
            return zc, 0.0
        return zc, (v if self.law == LAW_LINEAR else self.amplitude * _sign(v))

    def next_state(self, zc: np.ndarray, u_sat: float, y: float) -> np.ndarray:
        """z+ = P zc + Q u_sat + S y, the contract's update (the applied, saturated voltage fed back)."""
        with np.errstate(over="ignore", invalid="ignore"):
            return self.P @ zc + self.Q * u_sat + self.S * y

    def step(self, y: float) -> float:
        """One sample: sensor voltage y [V] in, applied voltage [V] out."""
        y = float(y)
        if self._rejects(y):
            return 0.0
        if self.k == 0:  # the first accepted sample after a reset starts the state (Z0 = 0: from zero)
            self.z = self.Z0 * y
        zc, u = self.law_output(self.k, self.z, y)
        if not math.isfinite(u):
            self.fault = FAULT_NON_FINITE_STATE
            return 0.0
        u_sat = min(max(u, -self.u_max), self.u_max)
        # The saturation watchdog, a leaky count: +1 per clipped step, -leak per other step (not below 0); at
        # SAT_WATCHDOG_STEPS it is fault 4 (0 V, latched; 0: no watchdog).
        self.saturated = self.saturated + 1 if u_sat != u else max(self.saturated - self.leak, 0)
        if self.watchdog > 0 and self.saturated >= self.watchdog:
            self.fault = FAULT_SATURATED
            return 0.0
        self.z = self.next_state(zc, u_sat, y)
        self.k += 1
        return u_sat


class OpenReference(_InputCheck):
    """The firmware's open loop: 0 V, with the same input checks (default range: non-finite samples only)."""

    def __init__(self, y_max_v: float = math.inf):
        self.y_max = float(y_max_v)
        if not self.y_max > 0:  # NaN would disable the range check: refused, as the firmware does
            raise InputError(f"y_max_v must be > 0, got {y_max_v!r}")
        self.reset()

    def reset(self) -> None:
        self.k = 0
        self.fault = FAULT_NONE

    def step(self, y: float) -> float:
        if not self._rejects(float(y)):
            self.k += 1
        return 0.0


class ReferencePlant:
    """The block-diagonal plant of the plant header (interleaved state [eta_1, eta_1', ...]) and the input
    held over the previous interval, w = [u, F], that the output sees through D."""

    def __init__(self, plant: DiscretePlant):
        A, B = plant.blocks_A, plant.blocks_B
        self.a11, self.a12, self.a21, self.a22 = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
        self.b1u, self.b1f, self.b2u, self.b2f = B[:, 0, 0], B[:, 0, 1], B[:, 1, 0], B[:, 1, 1]
        self.cs1, self.cs2 = plant.C[0, 0::2], plant.C[0, 1::2]
        self.ct1, self.ct2 = plant.C[1, 0::2], plant.C[1, 1::2]
        D = np.asarray(plant.D, dtype=float)
        if D.shape != (2, 2):
            raise InputError(f"plant {plant.name}: D has shape {D.shape}, expected (2, 2)")
        self.dsu, self.dsf, self.dtu, self.dtf = (float(v) for v in D.ravel())
        self.n_modes = plant.n_modes
        self.reset()

    def reset(self, x0=None, held_u: float = 0.0, held_f: float = 0.0) -> None:
        """x = x0 (default 0) and the held input w_{-1} = [held_u [V], held_f [N]]."""
        self.q1 = np.zeros(self.n_modes)
        self.q2 = np.zeros(self.n_modes)
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            self.q1[:] = x0[0::2]
            self.q2[:] = x0[1::2]
        self.held_u, self.held_f = float(held_u), float(held_f)

    def output(self):
        """(sensor [V], tip [m]) = C x + D w_held: C x first, then the feedthrough (the firmware's order)."""
        s = float(np.sum(self.cs1 * self.q1 + self.cs2 * self.q2))
        t = float(np.sum(self.ct1 * self.q1 + self.ct2 * self.q2))
        return (s + (self.dsu * self.held_u + self.dsf * self.held_f),
                t + (self.dtu * self.held_u + self.dtf * self.held_f))

    def advance(self, u: float, f: float) -> None:
        eta = self.a11 * self.q1 + self.a12 * self.q2 + self.b1u * u + self.b1f * f
        self.q2 = self.a21 * self.q1 + self.a22 * self.q2 + self.b2u * u + self.b2f * f
        self.q1 = eta
        self.held_u, self.held_f = float(u), float(f)

    def state(self) -> np.ndarray:
        x = np.empty(2 * self.n_modes)
        x[0::2], x[1::2] = self.q1, self.q2
        return x


def _round_half_away(a: float) -> float:
    """C's round(): to the nearest integer, halves away from zero (exact: a - floor(a) is exact in binary
    floating point for |a| < 2^52, and any larger double is already an integer)."""
    m = abs(a)
    if not m < 2.0 ** 52:          # already an integer (or inf)
        return a
    r = float(math.floor(m))
    if m - r >= 0.5:
        r += 1.0
    return math.copysign(r, a)


@dataclass(frozen=True)
class Converter:
    """An ADC or DAC: ``bits`` in [2, 24], range +-``range_v`` [V], mid-tread, saturating.

    Step q = range / 2^(bits-1); codes c in [-2^(bits-1), 2^(bits-1) - 1] (two's complement: +range itself is
    one step above the top code); ``conv(x) = clamp(round(x / q)) q`` with round half away from zero.  NaN
    passes through unchanged (the controller's fault path stays observable); +-inf saturates.  In double this
    is bit-equal to the firmware's Converter (the same two IEEE operations and an exact rounding)."""

    bits: int
    range_v: float

    def __post_init__(self):
        lo, hi = CONVERTER_BITS
        if isinstance(self.bits, bool) or not isinstance(self.bits, (int, np.integer)) or not lo <= self.bits <= hi:
            raise InputError(f"converter bits {self.bits!r}: must be an integer from {lo} to {hi}")
        if not (math.isfinite(self.range_v) and self.range_v > 0.0):
            raise InputError(f"converter range {self.range_v!r} V: must be a finite number > 0")

    @property
    def lsb(self) -> float:
        return float(self.range_v) / 2.0 ** (int(self.bits) - 1)

    def __call__(self, x: float) -> float:
        x = float(x)
        if math.isnan(x):
            return x
        half = 2.0 ** (int(self.bits) - 1)
        q = self.lsb
        c = min(max(_round_half_away(x / q), -half), half - 1.0)
        return c * q


def check_delay(delay_samples) -> int:
    """The delay in samples, an integer in [0, MAX_DELAY_SAMPLES] (the firmware's capacity), or ValueError."""
    if isinstance(delay_samples, bool) or not isinstance(delay_samples, (int, np.integer)) or \
            not 0 <= delay_samples <= MAX_DELAY_SAMPLES:
        raise InputError(f"delay_samples {delay_samples!r}: must be an integer from 0 to {MAX_DELAY_SAMPLES}")
    return int(delay_samples)


@dataclass(frozen=True)
class LoopRecord:
    t: np.ndarray
    tip: np.ndarray
    sensor: np.ndarray
    u: np.ndarray
    fault: np.ndarray


def run_loop(plant: DiscretePlant, ctrl, n_steps: int, x0=None, force=None, held_force_n: float = 0.0,
             delay_samples: int = 0, adc: Converter | None = None, dac: Converter | None = None) -> LoopRecord:
    """The contract's closed loop over ``n_steps`` from ``x0`` (interleaved; default rest) with the tip force
    ``force`` (array, F_k = force[k] for k < len, 0 after; default none).  ``ctrl``: a DiscreteController, a
    ReferenceController (used as it is, not reset) or None (the open loop); any object with ``step(y) -> u``
    and ``fault`` also works (e.g. a prescribed input sequence).

    ``held_force_n`` [N]: the tip force of the held input w_{-1} = [0, held_force_n] that the first sample
    sees through D (the initial field's holding force; 0 from rest).  ``delay_samples``: N samples of
    computation delay, u_applied_k = c_{k-N}, 0 V for k < N.  ``adc`` / ``dac``: Converters, None for ideal."""
    c: Any  # duck-typed: anything with step(y) -> u and fault (see above)
    if ctrl is None:
        c = OpenReference()
    elif isinstance(ctrl, DiscreteController):
        c = ReferenceController(ctrl)
    else:
        c = ctrl
    n_delay = check_delay(delay_samples)
    pl = ReferencePlant(plant)
    pl.reset(x0, 0.0, held_force_n)
    f = np.zeros(0) if force is None else np.asarray(force, dtype=float)
    nf = f.size
    line = [0.0] * n_delay          # c_{k-N} .. c_{k-1}, oldest first
    tip = np.empty(n_steps)
    sens = np.empty(n_steps)
    u_rec = np.empty(n_steps)
    fault = np.empty(n_steps, dtype=np.uint8)
    for k in range(n_steps):
        y_s, y_t = pl.output()
        cmd = c.step(y_s if adc is None else adc(y_s))
        if n_delay:
            line.append(cmd)
            cmd = line.pop(0)
        u = cmd if dac is None else dac(cmd)
        fk = f[k] if k < nf else 0.0
        pl.advance(u, fk)
        tip[k], sens[k], u_rec[k], fault[k] = y_t, y_s, u, c.fault
    return LoopRecord(t=np.arange(n_steps) * plant.ts_s, tip=tip, sensor=sens, u=u_rec, fault=fault)


def converters(ctrl: DiscreteController | None, adc_bits=None, adc_range_v=None, dac_bits=None, dac_range_v=None):
    """(adc, dac) Converters as the firmware's loop makes them: bits None or 0 is no converter; a range None
    (or 0) is the controller's Y_MAX (ADC) or U_MAX (DAC); the open loop (``ctrl`` None) has neither."""
    def make(bits, rng, default, what):
        if not bits:
            return None
        if rng is None or rng == 0:
            if ctrl is None:
                raise InputError(f"{what}_range_v: the open loop has no default; give a range")
            rng = default
        return Converter(bits, float(rng))

    return (make(adc_bits, adc_range_v, None if ctrl is None else ctrl.y_max_v, "adc"),
            make(dac_bits, dac_range_v, None if ctrl is None else ctrl.u_max_v, "dac"))


def run_scenario(dset, cid: str | None, scenario: str, n_steps: int, seed: int = 1, plant: str = "truth",
                 delay_samples: int = 0, adc_bits=None, adc_range_v=None, dac_bits=None,
                 dac_range_v=None) -> LoopRecord:
    """A scenario of the native executable on a DiscreteSet: "initial" (from the initial field, no force,
    w_{-1} = [0, dset.initial_force_n]) or "white-noise" (from rest, the held noise of ``seed``); ``cid`` None
    is the open loop; a controller by id (``"lqg_x_initial"``) or by name (``"LQG-x"``, the scenario's design).
    The rig's effects as :func:`run_loop` and :func:`converters`."""
    pl = dset.truth if plant == "truth" else dset.design
    x0 = dset.x0_truth if plant == "truth" else dset.x0_design
    ctrl = None if cid is None else dset.controllers[controller_id(cid, scenario)]
    adc, dac = converters(ctrl, adc_bits, adc_range_v, dac_bits, dac_range_v)
    fx = dict(delay_samples=delay_samples, adc=adc, dac=dac)
    if scenario == "initial":
        return run_loop(pl, ctrl, n_steps, x0=x0, held_force_n=dset.initial_force_n, **fx)
    if scenario in ("white-noise", "white_noise"):
        return run_loop(pl, ctrl, n_steps, force=held_force(seed, n_steps, dset.noise_hold_steps, dset.noise_std_n),
                        **fx)
    raise InputError(f"scenario {scenario!r}: allowed 'initial', 'white-noise'")
