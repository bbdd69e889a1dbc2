"""The robust designs (the shipped defaults) on the statically corrected model.

Robust designs (the shipped defaults, ``Options.designs = "robust"``)
    LQG-x, LQG-y, CGVF and CAVF on the statically corrected design plant, with a Kalman filter that carries
    the correction: its state is [x^, u_{k-1}] and its innovation y_k - C x^ - D[0, 0] u_{k-1}
    (:func:`corrected_estimator_form`).  LQG-y's output weighting weights the corrected sensor voltage.  CGVF
    feeds back the estimated sensor velocity c' eta^' instead of the differentiated sensor (whose 3297 Hz
    anti-collocated extensional mode makes it unstable on the real beam at any useful gain).  Each estimator's
    sensor-noise intensity is raised by the smallest factor of :data:`DETUNE_LADDER` that passes the margin
    gate of :mod:`smartbeam.analysis.gate` on the truth plant.  The paper's designs (``"paper"``) are the discrete
    equivalents above, kept for the reports and for users who want them (``--designs paper``).
"""

from __future__ import annotations

import numpy as np

from ..control.designs import CAVFDesign, LinearController, actuation_sign
from ..control.studyconfig import StudyConfig
from ..ids import LAW_LINEAR
from .contract import DiscreteController, DiscretePlant, Options
from .estimators import corrected_estimator_form, corrected_kalman
from .paper import _cavf_controller, _first_mode_velocity_row
from .plants import design_matrices
from .riccati import dlqr, lqr_residual, map_cost

# Sensor-noise factors the Kalman design tries, smallest first: the first that passes the gate ships (the
# paper's noise figures are factor 1).  Raising the sensor-noise intensity slows the filter, which lowers the
# controller's gain above the design band, where the truth plant differs from the design model.
DETUNE_LADDER = (1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 50.0, 70.0, 100.0, 200.0, 500.0, 1000.0)



def corrected_lqr_gain(ss, ctrl: LinearController, plant: DiscretePlant, params: dict):
    """The discrete regulator (lqrd) of a design's LQR on the statically corrected model.

    LQR-y weights the corrected sensor voltage phi_s = c' eta + du phi_a (cost q1 phi_s^2 = x'C'q1 C x +
    2 x'C'q1 du u + q1 du^2 u^2) and the modal sensor velocity c' eta' (the quasi-static share of phi_s' needs
    u', which no state feedback weights); LQR-x's state weighting is unchanged.

    Parameters
    ----------
    ss : StateSpace
        The continuous modal model.
    ctrl : LinearController
        The continuous LQG (its weights Q, R).
    plant : DiscretePlant
        The design plant (its D[0, 0] is du).
    params : dict
        The scenario's design parameters (LQR-y's qy).

    Returns
    -------
    K : numpy.ndarray
        (1, 2r) the gain, u = -K x.
    info : dict
        K, X, Qd, Rd, Nd and the DARE's relative residual.
    """
    ts = plant.ts_s
    R = float(ctrl.weights["R"])
    du = float(plant.D[0, 0])
    Q = np.asarray(ctrl.weights["Q"], dtype=float)
    N = np.zeros((ss.n_states, 1))
    Rm = np.array([[R]])
    if ctrl.name.startswith("LQG-y"):
        q1 = float(params["LQR-y"]["qy"][0])
        cs = ss.C[0:1]
        N = cs.T * (q1 * du)
        Rm = np.array([[R + q1 * du * du]])
    Qd, Rd, Nd = map_cost(ss.A, ss.B_phi, Q, Rm, ts, N)
    Phi, Gam, _, _ = design_matrices(plant)
    K, X = dlqr(Phi, Gam, Qd, Rd, Nd, plant.omega)
    return K, {"K": K, "X": X, "Qd": Qd, "Rd": Rd, "Nd": Nd, "lqr_residual": lqr_residual(Phi, Gam, Qd, Rd, Nd, X)}



def robust_controller(ss, name: str, K_row, plant: DiscretePlant, cfg: StudyConfig, opts: Options, cid: str,
                      scenario: str, y_max: float, detune: float, extra_desc=(), info=None) -> DiscreteController:
    """A linear controller u = K_row x^ on the corrected estimator at a sensor-noise factor.

    Parameters
    ----------
    ss : StateSpace
        The continuous modal model.
    name : str
        The paper's name (``"LQG-x"``).
    K_row : array_like
        (2r,) the state-feedback row.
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
    detune : float
        The sensor-noise factor of the Kalman design.
    extra_desc : tuple of str, optional
        More lines for the header's description.
    info : dict, optional
        More entries for the controller's info.

    Returns
    -------
    DiscreteController
        The controller in the contract's form, with its description and info.
    """
    Phi, Gam, Cm, du, M, Lp, kinfo = corrected_kalman(ss, plant, cfg, detune)
    form = corrected_estimator_form(Phi, Gam, Cm, du, M, Lp, np.asarray(K_row, dtype=float), opts.predictor)
    kind = "predictor x[k+1|k]" if opts.predictor else "current estimator x[k|k]"
    desc = (f"{name}, scenario {scenario}: the shipped robust design at {plant.rate_hz:g} Hz on the statically "
            f"corrected {plant.n_modes}-mode model (feedthrough {du:.6g} V/V of the truncated modes on the "
            f"previous sample's voltage).",
            f"Kalman filter ({kind}) carrying the correction, sensor-noise intensity {detune:g} x the case's "
            f"{cfg.sensor_noise:g} V^2 s (the smallest factor of the ladder that passes the margin gate).",
            "State: [eta_1..eta_r, eta_1'..eta_r' (mass-normalised modal coordinates), u_{k-1} [V]].") + tuple(extra_desc)
    inf = {**kinfo, **(info or {}), "form": "predictor" if opts.predictor else "current", "design": "robust",
           "K_row": np.asarray(K_row, dtype=float)}
    return DiscreteController(id=cid, name=name, scenario=scenario, rate_hz=plant.rate_hz, law=LAW_LINEAR,
                              amplitude_v=0.0, on_start_step=0, on_stop_step=-1, u_max_v=cfg.voltage_limit,
                              y_max_v=y_max, description=desc, info=inf, **form)



def estimator_cgvf_row(ss, gain: float) -> np.ndarray:
    """K_row of CGVF on the estimated sensor velocity: u = -s G c' eta^' (paper Eq. 15 with phi_s' estimated).

    Parameters
    ----------
    ss : StateSpace
        The continuous modal model.
    gain : float
        G [s].

    Returns
    -------
    numpy.ndarray
        (2r,) the row.
    """
    r = ss.omega.size
    row = np.zeros(2 * r)
    row[r:] = -actuation_sign(ss) * gain * ss.C[1, r:]
    return row



def robust_cavf(ss, d: CAVFDesign, plant: DiscretePlant, cfg: StudyConfig, opts: Options, cid: str,
                scenario: str, y_max: float, detune: float) -> DiscreteController:
    """CAVF on the first-mode velocity of the corrected estimator (the sign law, its window as the paper's).

    Parameters
    ----------
    ss : StateSpace
        The continuous modal model.
    d : CAVFDesign
        The continuous design.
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
    detune : float
        The sensor-noise factor of the Kalman design.

    Returns
    -------
    DiscreteController
        The controller in the contract's form, with its description and info.
    """
    Phi, Gam, Cm, du, M, Lp, kinfo = corrected_kalman(ss, plant, cfg, detune)
    form = corrected_estimator_form(Phi, Gam, Cm, du, M, Lp, _first_mode_velocity_row(d, plant.n_modes),
                                    opts.predictor)
    velocity = ("v = -s c_1 eta_1' from the statically corrected Kalman filter ("
                + ("predictor" if opts.predictor else "current estimator") + f" form, sensor-noise factor "
                f"{detune:g}); s = {d.sign:+g}.")
    info = {"velocity_source": "estimator", **kinfo, "form": "predictor" if opts.predictor else "current",
            "design": "robust"}
    return _cavf_controller(d, plant, cfg, cid, scenario, y_max, velocity, info, form)
