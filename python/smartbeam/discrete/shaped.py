"""Frequency-shaped LQG on a design model that carries the rig's electronics (issue 15's "shaped" designs).

Design model: the case's r design modes, the static residual of every mode above them (so the model's static
coupling is the FE one), the rig's amplifier, DC block and anti-alias filter (smartbeam.discrete.rig's augmented
system), and in front of the amplifier a roll-off filter R(s) that is part of the controller: the controller
commands v, the DAC puts out u = R(s) v, with R(s) an n-th order Butterworth low-pass at ``rolloff_hz``
(discretised with the rest by one exact ZOH, realised as the controller's own states).  The regulator is the
lqrd of the study's continuous cost (its Q on the modal states, R on v) on that model; because v reaches the
beam only through R(s), the regulator cannot ask for gain above the roll-off, and the loop gain falls as
|R(jw)| above it where the residual modes sit.  The estimator is kalmd of the same model (plant noise on the
tip force, sensor noise intensity x ``detune``).  The sensor path is strictly proper (anti-alias filter), so
the estimator's innovation is y_k - C x^ with no feedthrough.

Controller form (contract): current estimator x[k|k] of the augmented design state z (the roll-off filter's
states included, driven by the estimator's own v, so the firmware's saturated-voltage input Q is not used:
the roll-off's states are the controller's, not the beam's), u = C_R z_R:
    zc = z + M (y - C z),  v = -K zc,  u = C_R zc_R + D_R v,  z+ = Phi zc + Gamma v.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TypedDict

import numpy as np

from ..control.lti import tf_ss, zoh
from ..ids import LAW_LINEAR
from .contract import DiscreteController
from .riccati import dare, map_cost, map_noise
from .rig import Rig, augmented


def butter_ss(order: int, f_hz: float):
    """(A, B, C, D) of an analogue Butterworth low-pass of ``order`` at ``f_hz`` (unit DC gain); order 0: 1.

    w^n / prod(s - w p_k), p_k = -exp(j pi m / 2n), m = -n+1, -n+3, ..., n-1, in tf2ss's controllable canonical
    form (:func:`smartbeam.control.lti.tf_ss`): the operations of ``scipy.signal.butter(order, w, analog=True)``
    followed by ``tf2ss`` (buttap, lp2lp_zpk, zpk2tf, tf2ss), the same bits (tests/test_shaped.py checks it
    against scipy), written out because importing scipy.signal costs every run of the study about 0.8 s of its
    5 s budget (issue 17) for two filters.
    """
    if order == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    w = 2 * math.pi * f_hz
    m = np.arange(-order + 1, order, 2)
    p = w * -np.exp(1j * math.pi * m / (2 * order))
    den = np.poly(p)
    if np.iscomplexobj(den):          # conjugate poles: zpk2tf keeps the real part
        den = den.real.copy()
    return tf_ss([w ** order], den)


def shaping_ss(order: int, f_hz: float, washout_hz: float = 0.0):
    """(A, B, C, D) of the controller's output shaping: a first-order washout s/(s + w_w) (``washout_hz`` > 0;
    the controller's gain at DC is then zero, no static feedback through the static coupling) in series with
    the Butterworth roll-off of ``order`` at ``f_hz``.

    State [washout; roll-off], the order of ``control.series(washout, roll-off)`` (the same bits, checked in
    tests/test_shaped.py; written out to keep python-control's import off the study's path)."""
    Ab, Bb, Cb, Db = butter_ss(order, f_hz)
    if not washout_hz > 0:
        return Ab, Bb, Cb, Db
    w = 2 * math.pi * washout_hz
    Aw, Bw, Cw, Dw = np.array([[-w]]), np.array([[1.0]]), np.array([[-w]]), np.array([[1.0]])
    n = order + 1
    A = np.zeros((n, n))
    A[:1, :1] = Aw
    A[1:, :1] = Bb @ Cw
    A[1:, 1:] = Ab
    B = np.concatenate((Bw, Bb @ Dw), axis=0)
    C = np.concatenate((Db @ Cw, Cb), axis=1)
    D = Db @ Dw
    return A, B, C, D


def design_model(bm, rig: Rig, rolloff_order: int, rolloff_hz: float, modes: int | None = None,
                 washout_hz: float = 0.0):
    """The continuous design model (A, B_v, B_F, C_y, Qmap, n_roll): state [roll-off (n_roll); rig augmented
    of the first ``modes`` design modes with the static residual of the rest]; ``Qmap`` (nx, 2r) maps the
    augmented state to the modal state in the study's stacked order [eta_1..eta_r, eta_1'..eta_r']."""
    from ..model.statics import static_correction

    mm = bm.modal
    if modes is not None and modes < mm.n_modes:
        sel = np.arange(modes)
        mm = replace(mm, omega=mm.omega[sel], zeta=mm.zeta[sel], kinds=tuple(mm.kinds[:modes]),
                     b_act=mm.b_act[sel], f_tip=mm.f_tip[sel], c_sens=mm.c_sens[sel], t_tip=mm.t_tip[sel],
                     shapes=mm.shapes[:, sel])
    D = static_correction(bm.fe, mm)
    aug = augmented(mm, D, rig)
    Ar, Br, Cr, Dr = shaping_ss(rolloff_order, rolloff_hz, washout_hz)
    nr, na = Ar.shape[0], aug.A.shape[0]
    n = nr + na
    A = np.zeros((n, n))
    A[:nr, :nr] = Ar
    A[nr:, nr:] = aug.A
    A[nr:, :nr] = aug.B[:, 0:1] @ Cr
    Bv = np.zeros((n, 1))
    Bv[:nr] = Br
    Bv[nr:] = aug.B[:, 0:1] * Dr[0, 0]
    BF = np.zeros((n, 1))
    BF[nr:, 0] = aug.B[:, 1]
    Cy = np.zeros((1, n))
    Cy[0, nr:] = aug.C[0]
    if aug.D[0, 0] != 0.0:
        raise ValueError("shaped LQG needs a strictly proper sensor path (an amplifier or anti-alias filter)")
    r = mm.n_modes
    Qmap = np.zeros((n, 2 * r))
    for b in aug.blocks:
        if b[3] >= 0 or b[1].startswith("mode"):
            k = int(b[1].split()[1]) - 1
            Qmap[nr + b[2][0], k] = 1.0
            Qmap[nr + b[2][1], r + k] = 1.0
    return A, Bv, BF, Cy, Qmap, nr, aug


def shaped_lqg(bm, cfg, rig: Rig, rate_hz: float, Q_modal: np.ndarray, R: float, *, rolloff_order: int = 2,
               rolloff_hz: float = 200.0, detune: float = 1.0, modes: int | None = None, cid: str = "shaped",
               name: str = "LQG", scenario: str = "", y_max: float = 10.0, plant_noise_extra: float = 0.0, washout_hz: float = 0.0,
               law_row: np.ndarray | None = None):
    """The shaped LQG of the module docstring as a :class:`DiscreteController` (``Q_modal``: the study's Q in
    its stacked order for the design model's modes; ``R`` on v)."""
    ts = 1.0 / rate_hz
    A, Bv, BF, Cy, Qmap, nr, aug = design_model(bm, rig, rolloff_order, rolloff_hz, modes, washout_hz)
    r = Qmap.shape[1] // 2
    half = Q_modal.shape[0] // 2
    keep = np.r_[0:r, half:half + r]       # the design modes' displacements and velocities of the study's Q
    Qm = np.asarray(Q_modal, dtype=float)[np.ix_(keep, keep)]
    Q = Qmap @ Qm @ Qmap.T
    n = A.shape[0]
    Phi, Gam = zoh(A, Bv, ts)
    Qd, Rd, Nd = map_cost(A, Bv, Q, np.array([[R]]), ts)
    if law_row is None:
        X = dare(Phi, Gam, Qd, Rd, Nd)
        K = np.linalg.solve(Rd + Gam.T @ X @ Gam, Gam.T @ X @ Phi + Nd.T)
    else:
        # a given law on the estimated modal state (CGVF: v = -s G c' eta^'), in the study's stacked order
        lr = np.asarray(law_row, dtype=float)
        h = lr.size // 2
        lr = np.concatenate([lr[:r], lr[h:h + r]])
        K = -(lr @ Qmap.T)[None, :]
    W = cfg.plant_noise * (BF @ BF.T)
    if plant_noise_extra:
        W = W + plant_noise_extra * cfg.plant_noise * (Bv @ Bv.T)
    Wd = map_noise(A, W, ts)
    Vd = np.array([[detune * cfg.sensor_noise / ts]])
    Pp = dare(Phi.T, Cy.T, Wd, Vd)
    Mk = Pp @ Cy.T @ np.linalg.inv(Cy @ Pp @ Cy.T + Vd)
    # u = C_R z_R + D_R v with v = -K zc; the roll-off's output of the corrected state
    _, _, Cr, Dr = shaping_ss(rolloff_order, rolloff_hz, washout_hz)
    Cu = np.zeros(n)
    Cu[:nr] = Cr[0]
    Hrow = Cu - Dr[0, 0] * K[0]
    # z+ = Phi zc + Gam v = (Phi - Gam K) zc
    F = np.eye(n) - Mk @ Cy
    G = Mk[:, 0]
    P = Phi - Gam @ K
    info = {"K": K, "M": Mk, "rolloff_hz": rolloff_hz, "rolloff_order": rolloff_order, "detune": detune,
            "design": "shaped", "modes": r}
    desc = (f"{name}, scenario {scenario}: frequency-shaped LQG at {rate_hz:g} Hz on a design model with the "
            f"rig's electronics and a {rolloff_order}-pole Butterworth roll-off at {rolloff_hz:g} Hz in the "
            f"controller's output, {r} modes and the static residual of the rest; sensor-noise factor {detune:g}.",)
    return DiscreteController(id=cid, name=name, scenario=scenario, rate_hz=rate_hz, law=LAW_LINEAR,
                              amplitude_v=0.0, on_start_step=0, on_stop_step=-1, u_max_v=cfg.voltage_limit,
                              y_max_v=y_max, F=F, G=G, H=Hrow, J=np.zeros(1), P=P, Q=np.zeros(n), S=np.zeros(n),
                              description=desc, info=info)


# --------------------------------------------------------------------------------------------------------------
# The rig designs' candidates (codegen's default, Options.designs = "rig")
# --------------------------------------------------------------------------------------------------------------

_RIG_DESIGNS_DOC = """The rig designs (codegen's default, ``Options.designs = "rig"``): per controller id a short list of candidate
designs, each a stated method, and the rule that picks the one to ship.

Methods (smartbeam.discrete.shaped, smartbeam.discrete.resonant):

* LQG-x, LQG-y: frequency-shaped LQG on a design model with the rig's electronics, the first ``modes`` design
  modes and the static residual of the rest; the study's cost (its Q, its R times ``r_factor``), the controller's
  output through a washout (no feedback at DC: the static coupling cannot close a positive loop) and a
  2-pole Butterworth roll-off (the residual modes are gain-stabilised at any damping and frequency); Kalman
  estimator with the case's noises, sensor noise x ``detune``.
* CGVF: the paper's law u = -s G c' eta', G of the case (its mode-1 damping), with the modal sensor velocity
  from a reduced observer of the first ``modes`` modes and the electronics (the raw sensor is 90 % static
  coupling: differentiated, it is mostly the controller's own voltage), shaped like the LQG designs.
* CAVF: the ladder's design (its sign law is judged by its linear parts only).

Rule: the candidates of an id are ordered by their performance on the built-in case (the initial-field designs
by 5 % settling time, the white-noise designs by the stationary tip std; ``tools/tune_rig.py`` measures a grid of
them: the searches covered roll-off 40-500 Hz of order 1-3, washout 0-8 Hz, detune 1-150, r_factor 0.5-4,
modes 1-4); the first that passes the rig gate (smartbeam.analysis.gate.rig_gate) ships.  The later candidates
trade performance for margin (more R, more detune), so a user's case that fails the first has somewhere to go
before codegen refuses.
"""


@dataclass(frozen=True)
class ShapedSpec:
    """One candidate: frequency-shaped LQG (``law`` "lqr") or CGVF on the reduced observer (``law`` "cgvf")."""

    modes: int
    rolloff_hz: float
    washout_hz: float
    detune: float
    r_factor: float = 1.0
    rolloff_order: int = 2
    law: str = "lqr"

    def label(self) -> str:
        what = "frequency-shaped LQG" if self.law == "lqr" else "CGVF on a reduced observer"
        return (f"{what}: {self.modes} mode(s) + electronics + static residual, {self.rolloff_order}-pole "
                f"roll-off {self.rolloff_hz:g} Hz, washout {self.washout_hz:g} Hz, sensor-noise x{self.detune:g}"
                + (f", R x{self.r_factor:g}" if self.law == "lqr" else ""))


class _LawKw(TypedDict):
    """The keyword that makes a :class:`ShapedSpec` a CGVF candidate (typed so ``**_CG`` checks)."""

    law: str


class _ShapedKw(TypedDict):
    """The keywords :func:`build` passes to :func:`shaped_lqg` for either law (typed so ``**common`` checks)."""

    rolloff_order: int
    rolloff_hz: float
    detune: float
    modes: int
    washout_hz: float
    cid: str
    name: str
    scenario: str
    y_max: float


_CG = _LawKw(law="cgvf")
CANDIDATES = {
    # LQG-x: a smaller R (more mode-1 gain) with the estimator detuned x30 and a slower washout, found by a search
    # of 3900 one-mode candidates (washout 0.05-8 Hz, detune 1-100, r_factor 0.3-8, roll-off 40-500 Hz of order
    # 1-3): every passing design lies on one curve of performance against the upper gain limit (the x2 actuator
    # check binds); these two sit on it with the gate passed at every point and the Monte Carlo at 100 %.
    "lqg_x_initial": (ShapedSpec(1, 60.0, 1.5, 30.0, 0.68),
                      ShapedSpec(1, 60.0, 3.0, 15.0, 1.05), ShapedSpec(1, 60.0, 4.0, 10.0, 1.1),
                      ShapedSpec(1, 60.0, 3.0, 10.0, 2.0), ShapedSpec(1, 60.0, 3.0, 10.0, 4.0)),
    # One design mode first: the two-mode candidates (NZ 11) exceed the Cortex-M4F step's budget (issue 16: 360
    # instructions for the C step > 300, flash 3312 B, RAM 800 B); they stay as fallbacks for other cases.
    "lqg_x_white_noise": (ShapedSpec(1, 60.0, 0.1, 30.0, 1.7),
                          ShapedSpec(1, 60.0, 3.0, 10.0, 4.0), ShapedSpec(1, 60.0, 3.0, 30.0, 2.0),
                          ShapedSpec(2, 60.0, 2.0, 30.0, 1.5), ShapedSpec(2, 60.0, 3.0, 30.0, 1.5),
                          ShapedSpec(2, 60.0, 6.0, 10.0, 3.0),
                          # the fallback for a beam off the built-in one (the identified beam of the README's
                          # measured-beam example, core E -4 %, coupling +8 %): a gentler regulator
                          ShapedSpec(1, 60.0, 3.0, 10.0, 8.0)),
    "lqg_y_initial": (ShapedSpec(1, 60.0, 3.0, 10.0, 0.6), ShapedSpec(1, 60.0, 3.0, 10.0, 0.8),
                      ShapedSpec(1, 60.0, 3.0, 10.0, 2.0)),
    "lqg_y_white_noise": (ShapedSpec(1, 60.0, 3.0, 10.0, 1.0), ShapedSpec(1, 60.0, 3.0, 10.0, 2.0),
                          ShapedSpec(1, 60.0, 3.0, 30.0, 2.0)),
    "cgvf_initial": (ShapedSpec(1, 60.0, 3.0, 1.0, **_CG), ShapedSpec(1, 60.0, 3.0, 10.0, **_CG),
                     ShapedSpec(1, 60.0, 0.0, 10.0, **_CG)),
}
CANDIDATES["cgvf_white_noise"] = CANDIDATES["cgvf_initial"]


def build(bm, cfg, rig, rate_hz: float, cid: str, spec: ShapedSpec, continuous, y_max: float):
    """The DiscreteController of candidate ``spec`` for ``cid`` (``continuous``: the study's continuous design
    of that id, for its weights)."""
    from ..ids import ID_PARTS
    from .robust import estimator_cgvf_row

    name, scenario = ID_PARTS[cid]
    common = _ShapedKw(rolloff_order=spec.rolloff_order, rolloff_hz=spec.rolloff_hz, detune=spec.detune,
                       modes=spec.modes, washout_hz=spec.washout_hz, cid=cid, name=name, scenario=scenario,
                       y_max=y_max)
    if spec.law == "cgvf":
        G = float(continuous.weights["G"])
        n = bm.ss.n_states
        ctrl = shaped_lqg(bm, cfg, rig, rate_hz, np.zeros((n, n)), 1.0, law_row=estimator_cgvf_row(bm.ss, G),
                          **common)
        ctrl.info["gain"] = G
    else:
        ctrl = shaped_lqg(bm, cfg, rig, rate_hz, np.asarray(continuous.weights["Q"], dtype=float),
                          float(continuous.weights["R"]) * spec.r_factor, **common)
    ctrl.info["spec"] = spec
    ctrl.info["method"] = spec.label()
    return ctrl


