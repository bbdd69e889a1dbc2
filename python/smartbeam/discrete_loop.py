"""Python reference of the firmware's discrete loop, exactly as firmware/GENERATED_HEADERS.md specifies it.

It reads the same arrays the generated headers carry, from the dataclasses of smartbeam.discretise (not by
parsing C), so that tests can compare the C++ firmware with it sample by sample:

* :class:`ReferenceController` is the contract's step algorithm line by line: latched faults (1 non-finite
  input, 2 input out of range, 3 non-finite state/output, 4 SAT_WATCHDOG_STEPS clipped steps in a row), correction ``zc = F z + G y``, law input
  ``v = H zc + J y``, the on-window, the linear or sign law (sign(0) = 0, NaN stays NaN), saturation, and the
  update ``z = P zc + Q u_sat + S y`` with the *applied* voltage.  A faulted step returns 0 V and neither
  updates the state nor advances the step counter; ``reset()`` zeroes z and k and clears the fault.
* :class:`ReferencePlant` is the block-diagonal truth plant of ``smartbeam_plant.h`` in the contract's
  interleaved state order, computed as the firmware's block plant does it (per mode, the same operand order).
* :func:`run_loop` is the closed loop of the contract: ``y_k = C x_k; u_k = step(y_k[0]); F_k;
  x_{k+1} = Ad x_k + Bd [u_k, F_k]``, recording t_k, tip y_k[1], sensor y_k[0], u_k and the fault code after
  the step.  The white-noise force is smartbeam.noise.held_force (the contract's portable generator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .discretise import LAW_LINEAR, LAW_SIGN, DiscreteController, DiscretePlant
from .noise import held_force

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
            raise ValueError(f"{ctrl.id}: unknown law {ctrl.law!r}")
        self.amplitude = float(ctrl.amplitude_v)
        self.start = int(ctrl.on_start_step)
        self.stop = int(ctrl.on_stop_step)
        self.u_max = float(ctrl.u_max_v)
        self.y_max = float(ctrl.y_max_v)
        self.watchdog = int(ctrl.watchdog_steps)
        n = self.F.shape[0]
        # The firmware refuses these specs where it constructs them (fault 5); the reference refuses them too.
        shapes = {"F": (n, n), "G": (n,), "H": (n,), "P": (n, n), "Q": (n,), "S": (n,), "Z0": (n,)}
        for nm, shape in shapes.items():
            if getattr(self, nm).shape != shape:
                raise ValueError(f"{ctrl.id}: {nm} has shape {getattr(self, nm).shape}, expected {shape}")
        if not (self.u_max > 0 and math.isfinite(self.u_max)) or not self.y_max > 0 or self.watchdog < 0:
            raise ValueError(f"{ctrl.id}: u_max_v must be finite > 0, y_max_v > 0, the watchdog >= 0")
        self.reset()

    def reset(self) -> None:
        self.z = np.zeros(self.F.shape[0])
        self.k = 0
        self.fault = FAULT_NONE
        self.saturated = 0  # consecutive clipped steps (the watchdog's count)

    def in_window(self, k: int) -> bool:
        return k >= self.start and (self.stop == -1 or k < self.stop)

    def step(self, y: float) -> float:
        """One sample: sensor voltage y [V] in, applied voltage [V] out."""
        y = float(y)
        if self._rejects(y):
            return 0.0
        if self.k == 0:  # the first accepted sample after a reset starts the state (Z0 = 0: from zero)
            self.z = self.Z0 * y
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is fault 3 below, as in the firmware
            zc = self.F @ self.z + self.G * y
            v = float(self.H @ zc) + self.J * y
        if self.in_window(self.k):
            u = v if self.law == LAW_LINEAR else self.amplitude * _sign(v)
        else:
            u = 0.0
        if not math.isfinite(u):
            self.fault = FAULT_NON_FINITE_STATE
            return 0.0
        u_sat = min(max(u, -self.u_max), self.u_max)
        # The saturation watchdog: this many clipped steps in a row are fault 4 (0 V, latched; 0: no watchdog).
        self.saturated = self.saturated + 1 if u_sat != u else 0
        if self.watchdog > 0 and self.saturated >= self.watchdog:
            self.fault = FAULT_SATURATED
            return 0.0
        with np.errstate(over="ignore", invalid="ignore"):
            self.z = self.P @ zc + self.Q * u_sat + self.S * y
        self.k += 1
        return u_sat


class OpenReference(_InputCheck):
    """The firmware's open loop: 0 V, with the same input checks (default range: non-finite samples only)."""

    def __init__(self, y_max_v: float = math.inf):
        self.y_max = float(y_max_v)
        if not self.y_max > 0:  # NaN would disable the range check: refused, as the firmware does
            raise ValueError(f"y_max_v must be > 0, got {y_max_v!r}")
        self.reset()

    def reset(self) -> None:
        self.k = 0
        self.fault = FAULT_NONE

    def step(self, y: float) -> float:
        if not self._rejects(float(y)):
            self.k += 1
        return 0.0


class ReferencePlant:
    """The block-diagonal plant of the plant header (interleaved state [eta_1, eta_1', ...])."""

    def __init__(self, plant: DiscretePlant):
        A, B = plant.blocks_A, plant.blocks_B
        self.a11, self.a12, self.a21, self.a22 = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
        self.b1u, self.b1f, self.b2u, self.b2f = B[:, 0, 0], B[:, 0, 1], B[:, 1, 0], B[:, 1, 1]
        self.cs1, self.cs2 = plant.C[0, 0::2], plant.C[0, 1::2]
        self.ct1, self.ct2 = plant.C[1, 0::2], plant.C[1, 1::2]
        self.n_modes = plant.n_modes
        self.reset()

    def reset(self, x0=None) -> None:
        self.q1 = np.zeros(self.n_modes)
        self.q2 = np.zeros(self.n_modes)
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            self.q1[:] = x0[0::2]
            self.q2[:] = x0[1::2]

    def output(self):
        """(sensor [V], tip [m]) = C x."""
        return float(np.sum(self.cs1 * self.q1 + self.cs2 * self.q2)), float(np.sum(self.ct1 * self.q1 + self.ct2 * self.q2))

    def advance(self, u: float, f: float) -> None:
        eta = self.a11 * self.q1 + self.a12 * self.q2 + self.b1u * u + self.b1f * f
        self.q2 = self.a21 * self.q1 + self.a22 * self.q2 + self.b2u * u + self.b2f * f
        self.q1 = eta

    def state(self) -> np.ndarray:
        x = np.empty(2 * self.n_modes)
        x[0::2], x[1::2] = self.q1, self.q2
        return x


@dataclass(frozen=True)
class LoopRecord:
    t: np.ndarray
    tip: np.ndarray
    sensor: np.ndarray
    u: np.ndarray
    fault: np.ndarray


def run_loop(plant: DiscretePlant, ctrl, n_steps: int, x0=None, force=None) -> LoopRecord:
    """The contract's closed loop over ``n_steps`` from ``x0`` (interleaved; default rest) with the tip force
    ``force`` (array, F_k = force[k] for k < len, 0 after; default none).  ``ctrl``: a DiscreteController, a
    ReferenceController (used as it is, not reset) or None (the open loop)."""
    if ctrl is None:
        c = OpenReference()
    elif isinstance(ctrl, DiscreteController):
        c = ReferenceController(ctrl)
    else:
        c = ctrl
    pl = ReferencePlant(plant)
    pl.reset(x0)
    f = np.zeros(0) if force is None else np.asarray(force, dtype=float)
    nf = f.size
    tip = np.empty(n_steps)
    sens = np.empty(n_steps)
    u_rec = np.empty(n_steps)
    fault = np.empty(n_steps, dtype=np.uint8)
    for k in range(n_steps):
        y_s, y_t = pl.output()
        u = c.step(y_s)
        fk = f[k] if k < nf else 0.0
        pl.advance(u, fk)
        tip[k], sens[k], u_rec[k], fault[k] = y_t, y_s, u, c.fault
    return LoopRecord(t=np.arange(n_steps) * plant.ts_s, tip=tip, sensor=sens, u=u_rec, fault=fault)


def run_scenario(dset, cid: str | None, scenario: str, n_steps: int, seed: int = 1, plant: str = "truth") -> LoopRecord:
    """A scenario of the native executable on a DiscreteSet: "initial" (from the initial field, no force) or
    "white-noise" (from rest, the held noise of ``seed``); ``cid`` None is the open loop."""
    pl = dset.truth if plant == "truth" else dset.design
    x0 = dset.x0_truth if plant == "truth" else dset.x0_design
    ctrl = None if cid is None else dset.controllers[cid]
    if scenario == "initial":
        return run_loop(pl, ctrl, n_steps, x0=x0)
    if scenario in ("white-noise", "white_noise"):
        return run_loop(pl, ctrl, n_steps, force=held_force(seed, n_steps, dset.noise_hold_steps, dset.noise_std_n))
    raise ValueError(f"scenario {scenario!r}: allowed 'initial', 'white-noise'")
