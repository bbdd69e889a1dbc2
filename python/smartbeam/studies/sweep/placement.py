"""Placement metrics of a modal model: per-mode Gramians, Hankel singular values and H2 norms; the spillover index.

Mode i of the modal model (smartbeam.model.modal) is eta'' + 2 zeta omega eta' + omega^2 eta = -b phi_a + f F,
sensor voltage c_s eta, tip displacement t eta.  Following Gawronski (*Dynamics and Control of Structures: a
Modal Approach*, Springer 1998, ch. 4 "modal norms" and ch. 8 "actuator and sensor placement"), each mode is
taken in his modal coordinates x = [omega eta, eta'] (A = [[0, omega], [-omega, -2 zeta omega]]), with the
actuator as input (B = [0, -b]) and the sensor as output (C = [c_s / omega, 0]):

* ``wc``: the controllability Gramian's diagonal mean (trace / 2) by the actuator, Wc A' + A Wc + B B' = 0;
  ``wo``: the observability Gramian's by the sensor, Wo A + A' Wo + C' C = 0.  Gawronski's closed forms for a
  lightly damped mode, wc ~ b^2 / (4 zeta omega), wo ~ (c_s / omega)^2 / (4 zeta omega), hold to O(zeta)
  (tests/test_sweep.py).  They depend on the coordinates; the two numbers below do not.
* ``hankel``: the mode's Hankel singular value sqrt(lambda_max(Wc Wo)) (~ |b c_s| / (4 zeta omega^2)).
* ``h2``: the H2 norm of the mode's actuator-to-sensor transfer -b c_s / (s^2 + 2 zeta omega s + omega^2):
  exactly |b c_s| / (2 sqrt(zeta omega^3)) (the closed form Gawronski's approximation becomes for one mode with
  a displacement output; tests/test_sweep.py checks the Lyapunov solution against it to 1e-10).
  The same norm from the tip force to the sensor (``h2_force``: how well the sensor sees the disturbance's
  mode) and from the actuator to the tip (``h2_tip``: how well the actuator moves what is to be reduced).

Placement by the modal Gramians of the controlled modes is Hac & Liu's ("Sensor and actuator location in motion
control of flexible structures", J. Sound Vib. 167(2), 1993, 239-261): a location is good when every mode of the
band is controllable and observable, not only the sum; hence the table gives each of modes 1-4 and the map's
performance is judged with the controller in the loop.

Spillover index: the H2 norm (actuator to sensor) of the modes above the design band, every truth-plant mode
up to the cut-off, extensional ones included, at the case's residual damping, relative to the band's:
sqrt(sum_{j > r} h2_j^2 / sum_{i <= r} h2_i^2).  It measures how much of the loop's own path the controller's
model does not have (Balas 1978's control and observation spillover, in one number).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla


def mode_metrics(omega: float, zeta: float, b: float, c_s: float, t: float, f: float) -> dict:
    """The metrics of one mode (module docstring)."""
    A = np.array([[0.0, omega], [-omega, -2.0 * zeta * omega]])
    B = np.array([[0.0], [-b]])
    C = np.array([[c_s / omega, 0.0]])
    Wc = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = sla.solve_continuous_lyapunov(A.T, -C.T @ C)
    hankel = math.sqrt(max(float(np.max(np.linalg.eigvals(Wc @ Wo).real)), 0.0))

    def h2(bin_, cout):
        Bi = np.array([[0.0], [bin_]])
        W = sla.solve_continuous_lyapunov(A, -Bi @ Bi.T)
        Ci = np.array([[cout / omega, 0.0]])
        return math.sqrt(max(float((Ci @ W @ Ci.T)[0, 0]), 0.0))

    return {"f_hz": omega / (2.0 * math.pi), "zeta": zeta, "wc": float(np.trace(Wc) / 2.0),
            "wo": float(np.trace(Wo) / 2.0), "hankel": hankel, "h2": h2(-b, c_s), "h2_force": h2(f, c_s),
            "h2_tip": h2(-b, t)}


def modal_metrics(mm, n: int = 4) -> list:
    """The metrics of the first ``n`` modes of the ModalModel ``mm``."""
    return [mode_metrics(float(mm.omega[i]), float(mm.zeta[i]), float(mm.b_act[i]), float(mm.c_sens[i]),
                         float(mm.t_tip[i]), float(mm.f_tip[i])) for i in range(min(n, mm.n_modes))]


def spillover_index(truth_mm, design_index) -> float:
    """sqrt(sum of h2^2 of the truth modes that are not design modes / sum over the design modes)."""
    h2 = np.array([abs(float(truth_mm.b_act[j] * truth_mm.c_sens[j])) /
                   (2.0 * math.sqrt(float(truth_mm.zeta[j]) * float(truth_mm.omega[j]) ** 3))
                   for j in range(truth_mm.n_modes)])
    band = np.asarray(design_index) >= 0
    return float(math.sqrt(np.sum(h2[~band] ** 2) / np.sum(h2[band] ** 2)))
