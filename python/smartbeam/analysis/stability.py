"""Closed-loop stability of a discrete loop, pole by pole, and the continuous design on the continuous truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.designs import LinearController
from ..discrete.contract import DiscreteController, DiscretePlant
from ..ids import LAW_LINEAR
from .loops import closed_loop


def continuous_truth_growth(ss_truth, ctrl, d_su: float = 0.0) -> float | None:
    """The growth rate of the *continuous* design closed around the continuous truth plant.

    The truth plant's sensor voltage carries the static correction phi_s = c x + d_su phi_a.  A growth > 0
    means the instability is the design's, not the discretisation's.

    LQG (z = phi_s): [x; x_c]' = [[A, B C_c], [B_c c, A_c + B_c d C_c]] [x; x_c].  CGVF (u = -s G phi_s',
    phi_s' = c A x + d u' since c B = 0): s G d u' = -u - s G c A x, one more state; with d = 0,
    x' = (A - s G B c A) x.

    Parameters
    ----------
    ss_truth : StateSpace
        The continuous truth plant.
    ctrl : LinearController or CAVFDesign
        The continuous design.
    d_su : float, optional
        The sensor's static correction [V/V].

    Returns
    -------
    float or None
        The largest real part of the closed-loop poles [1/s]; None for CAVF (not linear).
    """
    if not isinstance(ctrl, LinearController):
        return None
    A, b, c = ss_truth.A, ss_truth.B_phi, ss_truth.C[0:1]
    rows = ctrl.C_z.shape[0]
    if ctrl.n_states == 0 and rows == 2:          # CGVF: u = D_c[0, 1] phi_s'
        g = float(ctrl.D_c[0, 1])                 # -s G
        if d_su == 0.0:
            Acl = A + g * b @ c @ A
        else:
            Acl = np.block([[A, b], [-(c @ A) / d_su, np.array([[1.0 / (g * d_su)]])]])
    elif rows == 1:                               # LQG: phi_s
        Ac, Bc, Cc = ctrl.A_c, ctrl.B_c, ctrl.C_c
        Acl = np.block([[A, b @ Cc], [Bc @ c, Ac + Bc @ Cc * d_su]])
    else:
        return None
    return float(np.max(np.linalg.eigvals(Acl).real))


@dataclass(frozen=True)
class PoleReport:
    """A closed-loop pole outside (or on) the unit circle and the open-loop pole nearest to it.

    Parameters
    ----------
    pole : complex
        The pole z.
    radius : float
        abs(z).
    freq_hz : float
        Its angle as a frequency, abs(angle) / (2 pi T) [Hz].
    nearest : str
        The nearest open-loop pole, e.g. ``"truth mode 12 (3297.06 Hz, extensional/other)"``.
    nearest_freq_hz : float
        Its frequency [Hz].
    sigma : float, optional
        ln(radius) / T [1/s]: the growth rate.
    """

    pole: complex
    radius: float
    freq_hz: float          # |angle| / (2 pi T)
    nearest: str            # e.g. "truth mode 12 (3297.06 Hz, extensional/other)"
    nearest_freq_hz: float
    sigma: float = 0.0      # ln(radius) / T [1/s]: the growth rate

    def describe(self) -> str:
        """One line for messages: the pole, its radius, angle, growth rate and the nearest open-loop pole.

        Returns
        -------
        str
            The line.
        """
        return (f"closed-loop pole z = {self.pole.real:.6f}{self.pole.imag:+.6f}j, radius {self.radius:.6f} "
                f"(angle = {self.freq_hz:.1f} Hz, growth rate ln|z|/T = {self.sigma:+.4g} 1/s), "
                f"nearest open-loop pole: {self.nearest}")



@dataclass(frozen=True)
class StabilityCheck:
    """The verdict of :func:`check` on one loop.

    Parameters
    ----------
    controller : str
        The controller's id.
    plant : str
        ``"design"`` or ``"truth"``.
    what : str
        What was checked (the closed loop, or the sign law's linear parts).
    stable : bool
        Every pole strictly inside the unit circle.
    max_radius : float
        The largest pole radius.
    unstable : tuple of PoleReport, optional
        The poles outside, worst first.
    """

    controller: str
    plant: str               # "design" / "truth"
    what: str                # what was checked
    stable: bool
    max_radius: float
    unstable: tuple = ()     # PoleReport, worst first

    def verdict(self) -> str:
        """One line: stable with the largest radius, or UNSTABLE with the worst pole.

        Returns
        -------
        str
            The line.
        """
        if self.stable:
            return f"{self.controller} with the {self.plant} plant: stable ({self.what}; max pole radius {self.max_radius:.6f})"
        worst = self.unstable[0]
        more = f" (+{len(self.unstable) - 1} more poles outside)" if len(self.unstable) > 1 else ""
        return (f"{self.controller} with the {self.plant} plant: UNSTABLE ({self.what}): {worst.describe()}{more}")



def _nearest(lam: complex, plant: DiscretePlant, ctrl: DiscreteController | None):
    cands = []
    for i, p in enumerate(plant.open_loop_poles()):
        cands.append((p, plant.mode_label(i), float(plant.freq_hz[i])))
    if ctrl is not None:
        for p in ctrl.own_poles():
            f = abs(np.angle(p)) / (2 * np.pi * plant.ts_s)
            cands.append((p, f"{ctrl.id}'s own pole (z = {p.real:.4f}{p.imag:+.4f}j, {f:.1f} Hz)", f))
    q = complex(lam.real, abs(lam.imag))
    best = min(cands, key=lambda c: abs(q - complex(c[0].real, abs(c[0].imag))))
    return best[1], best[2]



def _report(lams, plant, ctrl) -> tuple:
    ts = plant.ts_s
    out = []
    for lam in sorted(lams, key=lambda l: -abs(l)):
        if lam.imag < -1e-12 * abs(lam):
            continue
        lab, f = _nearest(lam, plant, ctrl)
        out.append(PoleReport(pole=complex(lam), radius=float(abs(lam)),
                              freq_hz=float(abs(np.angle(lam)) / (2 * np.pi * ts)), nearest=lab, nearest_freq_hz=f,
                              sigma=float(np.log(abs(lam)) / ts)))
    return tuple(out)



def check(plant: DiscretePlant, ctrl: DiscreteController, delay_samples: int = 0) -> StabilityCheck:
    """Stability of a controller with a plant: the closed loop for a linear law, the linear parts for the sign law.

    For the sign law: the controller's own recursion P F and the open-loop plant (the sign law's voltage is a
    bounded input, so the loop's signals stay bounded; whether it pumps energy into the residual modes no linear
    check decides).

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    ctrl : DiscreteController
        The controller.
    delay_samples : int, optional
        The computation delay [samples] (linear law).

    Returns
    -------
    StabilityCheck
        The verdict, with the poles outside the unit circle.
    """
    if ctrl.law == LAW_LINEAR:
        lam = np.linalg.eigvals(closed_loop(plant, ctrl, delay_samples)[0])
        what = "closed loop, unsaturated" + (f", {delay_samples}-sample delay" if delay_samples else "")
    else:
        lam = np.concatenate([ctrl.own_poles(), np.linalg.eigvals(plant.blocks_A).ravel()])
        what = "sign law: linear parts only (controller's own recursion P F and the open-loop plant)"
    rad = np.abs(lam)
    bad = lam[rad >= 1.0]
    return StabilityCheck(controller=ctrl.id, plant=plant.name, what=what, stable=bool(bad.size == 0),
                          max_radius=float(rad.max()), unstable=_report(bad, plant, ctrl) if bad.size else ())



def is_stable(plant: DiscretePlant, ctrl: DiscreteController, delay_samples: int = 0, gain: complex = 1.0) -> bool:
    """Whether the linear loop has every pole strictly inside the unit circle.

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    ctrl : DiscreteController
        The controller (law taken as linear).
    delay_samples : int, optional
        The computation delay [samples].
    gain : complex, optional
        A gain at the actuator input.

    Returns
    -------
    bool
        Stable.
    """
    return bool(np.max(np.abs(np.linalg.eigvals(closed_loop(plant, ctrl, delay_samples, gain)[0]))) < 1.0)
