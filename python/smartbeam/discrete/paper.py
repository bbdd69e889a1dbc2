"""The paper's designs at a fixed rate: the discrete equivalents of the continuous LQG, CGVF and CAVF.

LQR/LQG (the discrete equivalents of the continuous designs, as MATLAB's lqrd / kalmd)
    * lqrd: the continuous cost  int x'Qx + 2x'Nu + u'Ru dt  with u held over the sample, mapped over one
      sample by Van Loan's method (Qd, Nd, Rd; Nd != 0 even for N = 0), then the discrete Riccati equation with
      the cross term; K = (Rd + G'XG)^-1 (G'X Phi + Nd').
    * kalmd: the continuous plant-noise intensity W = q B_w B_w' mapped over one sample (Van Loan:
      Wd = int_0^T e^{As} W e^{A's} ds), the sensor-noise intensity to the variance Vd = V / T of a sample,
      then the filter's discrete Riccati equation (predictor covariance Pp).  Innovation gain
      M = Pp C'(C Pp C' + Vd)^-1 (current estimator x[k|k]), predictor gain Lp = Phi M.
    * Firmware form (contract): current estimator by default (one sample less delay: u_k uses y_k),
      F = I - M C, G = M, H = -K, J = 0, P = Phi, Q = Gamma, S = 0; predictor form (option) F = I, G = 0,
      H = -K, P = Phi - Lp C, Q = Gamma, S = Lp.  On the design plant both have the same closed-loop poles
      (separation: eig(Phi - Gamma K) and eig(Phi (I - M C))).

CGVF
    u = -s G D(z) phi_s with D the Tustin-discretised band-limited differentiator s / (tau s + 1), corner
    f_c = 1 / (2 pi tau) (default rate / 5: 2 kHz at 10 kHz).  One state, the low-passed sensor voltage:
    w_{k+1} = p w_k + (1 - p) y_k, D y = k0 (y_k - w_k), p = (a - 1)/(a + 1), a = 2 tau / T, k0 = (1 - p)/T.
    Its phase loss against the ideal derivative at a frequency f is atan(tau (2/T) tan(pi f T)) (Tustin's
    frequency warping); the zero-order hold of the loop adds pi f T on top (reported beside it).

CAVF
    u = A sign(v) in the window.  The case's ``filter = "ideal"`` (the paper's perfect modal filter
    v = -s c_1 eta_1') becomes the first-mode velocity *estimated by the Kalman filter* of the LQG designs
    (same form, current or predictor), told the applied voltage: H = -s c_1 e_{eta_1'}.  ``filter = "bandpass"``
    becomes the Tustin-discretised band-pass on the band-limited derivative,
    2 z w1 s^2 / ((s^2 + 2 z w1 s + w1^2)(tau s + 1)), prewarped at w1.  The sign law is not linear: what is
    checked is the linear part, the controller's own recursion z -> P F z driven by (y, u_sat), which must be
    stable; with a stable (damped) plant the loop's signals then stay bounded for the bounded sign-law voltage,
    but whether the law pumps energy into the residual modes is not decided by a linear check.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.designs import CAVFDesign, LinearController, actuation_sign
from ..control.lti import tf_ss, tustin
from ..control.simulate import step_window
from ..control.studyconfig import StudyConfig
from ..ids import LAW_LINEAR, LAW_SIGN
from .contract import DiscreteController, DiscretePlant, Options
from .estimators import _estimator_form, corrected_kalman, start_state
from .riccati import dlqr, lqr_residual, map_cost


def _first_mode_velocity_row(d: CAVFDesign, r: int) -> np.ndarray:
    """CAVF's (2r,) velocity row on an estimator's [eta, eta'] state: v = -s c_1 eta_1' (s = d.sign)."""
    row = np.zeros(2 * r)
    row[r] = -d.sign * d.C_v[0, r]
    return row



def _cavf_controller(d: CAVFDesign, plant: DiscretePlant, cfg: StudyConfig, cid: str, scenario: str,
                     y_max: float, velocity: str, info: dict, form: dict) -> DiscreteController:
    """The contract's CAVF (paper's and robust): u = A sign(v) on the controller ``form`` (F..S, Z0), on in the
    design's window rounded to steps (:func:`smartbeam.control.simulate.step_window`); ``velocity`` is the
    description's line on where v comes from."""
    start, stop = step_window(d.t_on, d.t_off, plant.ts_s)
    window = f"steps {start} <= k < " + ("forever" if stop == -1 else f"{stop}")
    desc = (f"CAVF, scenario {scenario}: u = A sign(v), A = {d.amplitude:g} V, on for {window} "
            f"(t in [{d.t_on:g}, {d.t_off:g}) s), outside u = 0 V.",
            velocity)
    return DiscreteController(id=cid, name="CAVF", scenario=scenario, rate_hz=plant.rate_hz, law=LAW_SIGN,
                              amplitude_v=float(d.amplitude), on_start_step=start, on_stop_step=stop,
                              u_max_v=cfg.voltage_limit, y_max_v=y_max, description=desc, info=info, **form)



def _kalman_parts(ss, plant: DiscretePlant, cfg: StudyConfig):
    """kalmd at the case's noise figures: (Phi, Gamma, Cm, M, Lp, info), :func:`corrected_kalman` without its
    correction term and detune (the paper's designs)."""
    Phi, Gam, Cm, _, M, Lp, info = corrected_kalman(ss, plant, cfg)
    info.pop("detune")
    return Phi, Gam, Cm, M, Lp, info



def discrete_lqg(ss, ctrl: LinearController, plant: DiscretePlant, cfg: StudyConfig, opts: Options,
                 cid: str, scenario: str, y_max: float) -> DiscreteController:
    """The discrete equivalent (lqrd + kalmd) of a continuous LQG (module docstring).

    Parameters
    ----------
    ss : StateSpace
        The continuous modal model.
    ctrl : LinearController
        The continuous LQG (its weights Q, R).
    plant : DiscretePlant
        The design plant.
    cfg : StudyConfig
        The study (the Kalman design's noise, the voltage limit).
    opts : Options
        The discretisation options (the Kalman form, the CGVF corner).
    cid : str
        The controller's id.
    scenario : str
        ``"initial"`` or ``"white-noise"``.
    y_max : float
        The sensor range [V] (Y_MAX).

    Returns
    -------
    DiscreteController
        The controller in the contract's form, with its description and info.
    """
    ts = plant.ts_s
    Q = np.asarray(ctrl.weights["Q"], dtype=float)
    R = np.array([[float(ctrl.weights["R"])]])
    Qd, Rd, Nd = map_cost(ss.A, ss.B_phi, Q, R, ts)
    Phi, Gam, Cm, M, Lp, kinfo = _kalman_parts(ss, plant, cfg)
    K, X = dlqr(Phi, Gam, Qd, Rd, Nd, plant.omega)
    form = _estimator_form(Phi, Gam, Cm, M, Lp, -K[0], opts.predictor)
    info = {"K": K, "X": X, "Qd": Qd, "Rd": Rd, "Nd": Nd, "K_continuous": np.asarray(ctrl.K),
            "lqr_residual": lqr_residual(Phi, Gam, Qd, Rd, Nd, X), **kinfo,
            "form": "predictor" if opts.predictor else "current"}
    kind = ("predictor x[k+1|k] (u_k = -K x[k|k-1])" if opts.predictor else
            "current estimator x[k|k] (u_k = -K x[k|k])")
    desc = (f"{ctrl.name}, scenario {scenario}: discrete LQG at {plant.rate_hz:g} Hz, the discrete equivalent of "
            f"the continuous design (lqrd: cost mapped over one sample by Van Loan incl. the cross term Nd; "
            f"kalmd: plant noise {cfg.plant_noise:g} N^2 s through B_u mapped over one sample, sensor noise "
            f"{cfg.sensor_noise:g} V^2 s -> {cfg.sensor_noise / ts:g} V^2 per sample; discrete Riccati equations).",
            f"Kalman filter form: {kind}; state: the design model's [eta_1..eta_{plant.n_modes}, "
            f"eta_1'..eta_{plant.n_modes}'] (mass-normalised modal coordinates), fed the applied voltage.",
            f"Continuous weights: R = {float(ctrl.weights['R']):g}; the design's Q as in the case's [study] table.")
    return DiscreteController(id=cid, name=ctrl.name, scenario=scenario, rate_hz=plant.rate_hz, law=LAW_LINEAR,
                              amplitude_v=0.0, on_start_step=0, on_stop_step=-1, u_max_v=cfg.voltage_limit,
                              y_max_v=y_max, description=desc, info=info, **form)



def differentiator(corner_hz: float, ts: float):
    """The Tustin-discretised band-limited differentiator s/(tau s + 1) (module docstring).

    Parameters
    ----------
    corner_hz : float
        The corner f_c = 1/(2 pi tau) [Hz].
    ts : float
        The sample period [s].

    Returns
    -------
    p : float
        The pole of w+ = p w + (1 - p) y.
    k0 : float
        The gain of D y = k0 (y - w) [1/s].
    """
    tau = 1.0 / (2.0 * math.pi * corner_hz)
    a = 2.0 * tau / ts
    p = (a - 1.0) / (a + 1.0)
    return p, (1.0 - p) / ts



def differentiator_phase_loss_deg(corner_hz: float, ts: float, f_hz) -> np.ndarray:
    """Phase loss of the Tustin band-limited differentiator against the ideal derivative.

    Parameters
    ----------
    corner_hz : float
        The corner [Hz].
    ts : float
        The sample period [s].
    f_hz : array_like
        The frequencies [Hz].

    Returns
    -------
    numpy.ndarray
        atan(tau (2/T) tan(pi f T)) [deg].
    """
    tau = 1.0 / (2.0 * math.pi * corner_hz)
    ww = (2.0 / ts) * np.tan(np.pi * np.asarray(f_hz, dtype=float) * ts)
    return np.degrees(np.arctan(tau * ww))



def differentiator_gain_ratio(corner_hz: float, ts: float, f_hz) -> np.ndarray:
    """The differentiator's gain against the ideal derivative's, abs(D(e^{jwT})) / w.

    Parameters
    ----------
    corner_hz : float
        The corner [Hz].
    ts : float
        The sample period [s].
    f_hz : array_like
        The frequencies [Hz], > 0.

    Returns
    -------
    numpy.ndarray
        The ratio [-].
    """
    tau = 1.0 / (2.0 * math.pi * corner_hz)
    f = np.asarray(f_hz, dtype=float)
    ww = (2.0 / ts) * np.tan(np.pi * f * ts)
    return ww / np.sqrt(1.0 + (tau * ww) ** 2) / (2 * np.pi * f)



def discrete_cgvf(ss, ctrl: LinearController, plant: DiscretePlant, cfg: StudyConfig, opts: Options,
                  cid: str, scenario: str, y_max: float) -> DiscreteController:
    """The paper's CGVF at the rate: u = -s G D(z) phi_s, D the differentiator (module docstring).

    Parameters
    ----------
    ss : StateSpace
        The continuous modal model.
    ctrl : LinearController
        The continuous CGVF (its gain G).
    plant : DiscretePlant
        The design plant.
    cfg : StudyConfig
        The study (the Kalman design's noise, the voltage limit).
    opts : Options
        The discretisation options (the Kalman form, the CGVF corner).
    cid : str
        The controller's id.
    scenario : str
        ``"initial"`` or ``"white-noise"``.
    y_max : float
        The sensor range [V] (Y_MAX).

    Returns
    -------
    DiscreteController
        One state, the low-passed sensor voltage; started at rest on the first sample (Z0).
    """
    ts = plant.ts_s
    gain = float(ctrl.weights["G"])
    s = actuation_sign(ss)
    fc = opts.corner_hz
    p, k0 = differentiator(fc, ts)
    f_modes = plant.freq_hz
    loss = differentiator_phase_loss_deg(fc, ts, f_modes)
    hold = np.degrees(np.pi * f_modes * ts)
    ratio = differentiator_gain_ratio(fc, ts, f_modes)
    info = {"corner_hz": fc, "pole": p, "k0": k0, "gain": gain, "sign": s,
            "phase_loss_deg": loss, "hold_phase_deg": hold, "gain_ratio": ratio, "mode_freq_hz": f_modes}
    desc = (f"CGVF, scenario {scenario}: u = -s G D(z) phi_s, G = {gain:g} V/(V/s), s = {s:+g} (the sign of the "
            f"first mode's actuator-to-sensor gain), D = Tustin-discretised band-limited differentiator "
            f"s/(tau s + 1), corner {fc:g} Hz.",
            "One state: the low-passed sensor voltage w [V], w+ = p w + (1 - p) y, D y = k0 (y - w).",
            "Differentiator phase loss vs. the ideal derivative at the design modes: " +
            ", ".join(f"{f:.2f} Hz: {l:.2f} deg" for f, l in zip(f_modes, loss)) +
            "; the zero-order hold adds " + ", ".join(f"{h:.2f}" for h in hold) + " deg.")
    return DiscreteController(
        id=cid, name="CGVF", scenario=scenario, rate_hz=plant.rate_hz, law=LAW_LINEAR, amplitude_v=0.0,
        on_start_step=0, on_stop_step=-1, u_max_v=cfg.voltage_limit, y_max_v=y_max,
        F=np.eye(1), G=np.zeros(1), H=np.array([s * gain * k0]), J=np.array([-s * gain * k0]),
        P=np.array([[p]]), Q=np.zeros(1), S=np.array([1.0 - p]), description=desc, info=info,
        Z0=start_state(np.eye(1), np.zeros(1), np.array([[p]]), np.array([1.0 - p])))



def discrete_cavf(ss, d: CAVFDesign, plant: DiscretePlant, cfg: StudyConfig, opts: Options,
                  cid: str, scenario: str, y_max: float) -> DiscreteController:
    """The paper's CAVF at the rate: the sign law on the Kalman filter's or a band-pass's velocity estimate.

    Parameters
    ----------
    ss : StateSpace
        The continuous modal model.
    d : CAVFDesign
        The continuous design (amplitude, window, filter).
    plant : DiscretePlant
        The design plant.
    cfg : StudyConfig
        The study (the Kalman design's noise, the voltage limit).
    opts : Options
        The discretisation options (the Kalman form, the CGVF corner).
    cid : str
        The controller's id.
    scenario : str
        ``"initial"`` or ``"white-noise"``.
    y_max : float
        The sensor range [V] (Y_MAX).

    Returns
    -------
    DiscreteController
        With the sign law and the window in steps.
    """
    ts = plant.ts_s
    r = plant.n_modes
    if d.filter == "ideal":
        Phi, Gam, Cm, M, Lp, kinfo = _kalman_parts(ss, plant, cfg)
        form = _estimator_form(Phi, Gam, Cm, M, Lp, _first_mode_velocity_row(d, r), opts.predictor)
        src = ("the first-mode velocity estimated by the Kalman filter of the LQG designs (" +
               ("predictor" if opts.predictor else "current estimator") + " form, told the applied voltage): "
               "v = -s c_1 eta_1'")
        info = {"velocity_source": "estimator", **kinfo, "form": "predictor" if opts.predictor else "current"}
    else:
        w1 = float(ss.omega[0])
        z = d.bandpass[2][0, 1] / (2 * w1) if d.bandpass is not None else 0.2
        tau = 1.0 / (2.0 * math.pi * opts.corner_hz)
        num = [2 * z * w1, 0.0, 0.0]
        den = np.polymul([1.0, 2 * z * w1, w1 ** 2], [tau, 1.0])
        Ac, Bc, Cc, Dc = tf_ss(num, den)
        a, b, c, dd = tustin(Ac, Bc, Cc, Dc, ts, w1)
        n = a.shape[0]
        form = dict(F=np.eye(n), G=np.zeros(n), H=-d.sign * c[0], J=-d.sign * dd[0], P=a, Q=np.zeros(n), S=b[:, 0],
                    Z0=start_state(np.eye(n), np.zeros(n), a, b[:, 0]))
        src = (f"a Tustin band-pass on the band-limited derivative, 2 z w1 s^2/((s^2 + 2 z w1 s + w1^2)(tau s + 1)), "
               f"z = {z:g}, w1 = mode 1, corner {opts.corner_hz:g} Hz, prewarped at w1: v = -s (filtered phi_s')")
        info = {"velocity_source": "bandpass", "corner_hz": opts.corner_hz, "bandpass_damping": z}
    return _cavf_controller(d, plant, cfg, cid, scenario, y_max, f"v: {src}; s = {d.sign:+g}.", info, form)
