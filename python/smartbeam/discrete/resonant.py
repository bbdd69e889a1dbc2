"""Positive position feedback (PPF) on mode 1: a classical, rig-friendly resonant law (Goh & Caughey 1985;
Moheimani & Fleming 2006, ch. 7).

    u = s_a g w_f^2 / (s^2 + 2 z_f w_f s + w_f^2) [ s / (s + w_w) ] phi_s

s_a: the sign of the first mode's actuator-to-sensor gain (smartbeam.control.designs.actuation_sign), so that the
law feeds the sensor's mode-1 displacement back positively through a second-order filter tuned near mode 1
(w_f = f_ratio w_1).  Below w_f it is a positive gain g on a plant whose band is dominated by the static
coupling D ~ 0.03 V/V: the classical PPF stability condition g P(0) < 1 reads g D < 1 here (the sensor's DC
block removes the true DC gain, not the plateau between 0.5 Hz and mode 1); above w_f it rolls off as
1/s^2, so the residual modes (594 Hz and up) see a gain (f_1/f)^2 smaller: gain-stabilised whatever their
damping and frequency.  The optional washout (``washout_hz`` > 0) makes the law's DC gain zero.  Discretised by
Tustin's method prewarped at w_f (the filter's peak in the right place), realised as a filter of the sensor
(contract F = I, G = 0, H = C, J = D, P = A, Q = 0, S = B).
"""

from __future__ import annotations

import math

import numpy as np

from ..control.lti import tustin
from ..errors import InputError
from ..ids import LAW_LINEAR
from .contract import DiscreteController
from .estimators import start_state


def ppf_continuous(k: float, wf: float, zeta_f: float,
                   washout_w: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of k w_f^2 / (s^2 + 2 z_f w_f s + w_f^2) [s / (s + w_w)] (the washout when ``washout_w`` > 0,
    in series before the filter: state [washout; filter velocity, filter position])."""
    A = np.array([[-2.0 * zeta_f * wf, -wf * wf], [1.0, 0.0]])
    B = np.array([[1.0], [0.0]])
    C = np.array([[0.0, k * wf * wf]])
    D = np.zeros((1, 1))
    if not washout_w > 0:
        return A, B, C, D
    Aw = np.zeros((3, 3))
    Aw[0, 0] = -washout_w
    Aw[1:, 0:1] = B * -washout_w
    Aw[1:, 1:] = A
    return Aw, np.array([[1.0], [1.0], [0.0]]), np.concatenate(([[0.0]], C), axis=1), D


def ppf(bm, cfg, rate_hz: float, gain: float, f_ratio: float, zeta_f: float, washout_hz: float = 0.0, *,
        cid: str = "ppf", name: str = "PPF", scenario: str = "", y_max: float = 10.0) -> DiscreteController:
    """The PPF law of the module docstring as a :class:`DiscreteController`.

    Raises
    ------
    InputError
        A gain, frequency ratio or filter damping that is not > 0.
    """
    from ..control.designs import actuation_sign

    if not gain > 0 or not f_ratio > 0 or not zeta_f > 0:
        raise InputError(f"PPF: gain {gain!r}, f_ratio {f_ratio!r} and zeta_f {zeta_f!r} must be > 0")
    sa = actuation_sign(bm.ss)
    wf = f_ratio * float(bm.modal.omega[0])
    a, b, c, d = tustin(*ppf_continuous(sa * gain, wf, zeta_f, 2 * math.pi * washout_hz), 1.0 / rate_hz, wf)
    n = a.shape[0]
    washout = f", washout {washout_hz:g} Hz" if washout_hz > 0 else ""
    desc = (f"{name}, scenario {scenario}: positive position feedback on mode 1, u = s g w_f^2/(s^2 + 2 z_f w_f s"
            f" + w_f^2) phi_s, g = {gain:g} V/V, w_f = {f_ratio:g} w_1 ({wf / 2 / math.pi:.2f} Hz), z_f = {zeta_f:g}"
            + washout + f", s = {sa:+g}; Tustin prewarped at w_f.",)
    info = {"design": "ppf", "gain": gain, "f_ratio": f_ratio, "zeta_f": zeta_f, "washout_hz": washout_hz,
            "method": f"positive position feedback on mode 1: g {gain:g} V/V, w_f {f_ratio:g} w_1, z_f {zeta_f:g}"
                      + washout}
    return DiscreteController(id=cid, name=name, scenario=scenario, rate_hz=rate_hz, law=LAW_LINEAR,
                              amplitude_v=0.0, on_start_step=0, on_stop_step=-1, u_max_v=cfg.voltage_limit,
                              y_max_v=y_max, F=np.eye(n), G=np.zeros(n), H=c[0], J=d[0], P=a, Q=np.zeros(n),
                              S=b[:, 0], description=desc, info=info,
                              Z0=start_state(np.eye(n), np.zeros(n), a, b[:, 0]))
