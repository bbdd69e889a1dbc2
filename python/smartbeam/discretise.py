"""Fixed-rate discretisation of the plant and the controllers, and the stability / spillover checks.

Everything here feeds the generated C headers (smartbeam.headers, contract: firmware/GENERATED_HEADERS.md) and
the Python reference of the firmware loop (smartbeam.discrete_loop).

Plants (exact zero-order hold, both inputs held over the sample)
    Every plant is a modal model discretised mode by mode: the 2x2 block of mode i, x_i = [eta_i, eta_i'],
    ZOH-sampled with both inputs [phi_a (V), F (N)] (``expm`` of the augmented 4x4 matrix).  The plant is
    block diagonal, so this is the exact ZOH of the whole model.  The *design* plant has the case's r flexural
    modes (the controllers' model); the *truth* plant every FE mode up to a cut-off (extensional modes
    included), with the design modes substituted bit for bit, so that the truth plant's flexural modes 1..r are
    exactly the design plant's, and ``case.residual_damping`` for the others.  State order: interleaved,
    [eta_1, eta_1', eta_2, eta_2', ...].

Static correction and where it acts (the sampling order)
    Both plants carry D (2x2, rows sensor [V], tip [m], columns phi_a [V], F [N]), the static correction of
    the modes they truncate: D = G_FE(0) - sum over the retained modes of their static contribution
    (:func:`smartbeam.statics.static_correction`).  The truncated modes are stiff: they follow their input
    quasi-statically, so their response at an instant is D times the input acting at that instant.  In the
    sampled loop the sensor is read at t_k *before* the controller has computed u_k (u_k depends on y_k), so
    the voltage acting on the beam at the sampling instant is the one held over the previous interval,
    u_{k-1}; likewise the force.  Hence::

        y_k = C x_k + D w_{k-1},    w_{k-1} = [u_applied_{k-1}, F_{k-1}]    (w_{-1}: the state before t = 0)

    Putting D on u_k instead would be an algebraic loop through every controller with direct feedthrough
    (the current estimator's M) and, as a model of the sample, wrong by one interval; it moves discrete zeros
    of the loop outside the unit circle.  With D on w_{k-1} the discrete plant stays strictly proper, and its
    static gains C (I - Ad)^-1 Bd + D equal the FE static solve's for any cut-off (:func:`static_gains`).
    The initial field is the beam held by a tip force F_0 (``DiscreteSet.initial_force_n``) released at
    t = 0: x_0 is its modal static shape on the retained modes and w_{-1} = [0, F_0], so the first sample is
    the FE static sensor voltage; white noise starts from rest, w_{-1} = 0.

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

Robust designs (the shipped defaults, ``Options.designs = "robust"``)
    LQG-x, LQG-y, CGVF and CAVF on the statically corrected design plant, with a Kalman filter that carries
    the correction: its state is [x^, u_{k-1}] and its innovation y_k - C x^ - D[0, 0] u_{k-1}
    (:func:`corrected_estimator_form`).  LQG-y's output weighting weights the corrected sensor voltage.  CGVF
    feeds back the estimated sensor velocity c' eta^' instead of the differentiated sensor (whose 3297 Hz
    anti-collocated extensional mode makes it unstable on the real beam at any useful gain).  Each estimator's
    sensor-noise intensity is raised by the smallest factor of :data:`DETUNE_LADDER` that passes the margin
    gate of :mod:`smartbeam.margins` on the truth plant.  The paper's designs (``"paper"``) are the discrete
    equivalents above, kept for the reports and for users who want them (``--designs paper``).

Checks: :mod:`smartbeam.margins` (stability, margins and the gate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla

from .case import Case, CaseError
from .designs import CAVFDesign, LinearController, actuation_sign, design_scenario
from .modal import ModalModel, Modes, modal_model, solve_modes
from .lti import held_noise_output_covariance, held_noise_state_covariance, zoh
from .studyconfig import StudyConfig

DEFAULT_RATE_HZ = 10_000.0
DEFAULT_TRUTH_CUTOFF_HZ = 5_000.0
CGVF_CORNER_FRACTION = 0.2          # default differentiator corner: rate / 5

# Controller ids of the generated headers: (id prefix, study name).
CONTROLLER_NAMES = (("lqg_x", "LQG-x"), ("lqg_y", "LQG-y"), ("cgvf", "CGVF"), ("cavf", "CAVF"))
SCENARIO_IDS = (("initial", "initial"), ("white_noise", "white-noise"))
CONTROLLER_IDS = tuple(f"{n}_{s}" for n, _ in CONTROLLER_NAMES for s, _ in SCENARIO_IDS)
ID_PARTS = {f"{n}_{s}": (name, sc) for n, name in CONTROLLER_NAMES for s, sc in SCENARIO_IDS}  # id -> (name, scenario)

LAW_LINEAR = 0
LAW_SIGN = 1


class OptionError(ValueError):
    """A discretisation / code-generation option with a value that is not allowed (names the option)."""

    def __init__(self, option: str, value, allowed: str):
        self.option = option
        self.value = value
        self.allowed = allowed
        super().__init__(f"option '{option}' = {value!r}: {allowed}")


# --------------------------------------------------------------------------------------------------------------
# Options and plain data
# --------------------------------------------------------------------------------------------------------------

MAX_RATE_HZ = 1e6
MAX_DELAY_SAMPLES = 16
DESIGN_KINDS = ("rig", "ladder", "robust", "paper")   # "robust": the ladder's old name

@dataclass(frozen=True)
class Options:
    """The design options of the discretisation (all part of the generated headers' input hash)."""

    rate_hz: float = DEFAULT_RATE_HZ
    truth_cutoff_hz: float = DEFAULT_TRUTH_CUTOFF_HZ
    predictor: bool = False
    cgvf_corner_hz: float | None = None      # None: CGVF_CORNER_FRACTION * rate
    designs: str = "rig"                     # "rig" (shipped default, smartbeam.rigdesigns), "ladder" (the detune
                                             # ladder, issue 7; "robust" its old name) or "paper"
    kalman_detune: float | None = None       # robust designs: sensor-noise factor; None: the gate's ladder
    delay_samples: int = 0                   # computation delay the margins are judged with

    @property
    def ts_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def corner_hz(self) -> float:
        return self.cgvf_corner_hz if self.cgvf_corner_hz is not None else CGVF_CORNER_FRACTION * self.rate_hz

    def validate(self) -> "Options":
        r = self.rate_hz
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or not r > 0:
            raise OptionError("--rate", r, "must be a finite number of Hz > 0")
        if r > MAX_RATE_HZ:
            raise OptionError("--rate", r, f"must be <= {MAX_RATE_HZ:g} Hz (a piezo amplifier loop; above that the "
                              "discrete poles crowd z = 1 and the checks lose their meaning)")
        c = self.truth_cutoff_hz
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c) or not c > 0:
            raise OptionError("--truth-cutoff", c, "must be a finite number of Hz > 0")
        if c > r / 2.0:
            if c == DEFAULT_TRUTH_CUTOFF_HZ:  # the user gave only --rate: name it
                raise OptionError("--rate", r, f"is below twice the default truth-plant cut-off {c:g} Hz: raise "
                                  f"--rate to >= {2 * c:g} Hz or lower --truth-cutoff to <= rate/2 = {r / 2.0:g} Hz")
            raise OptionError("--truth-cutoff", c, f"must not exceed the Nyquist frequency rate/2 = {r / 2.0:g} Hz")
        f = self.cgvf_corner_hz
        if f is not None and (isinstance(f, bool) or not isinstance(f, (int, float)) or not math.isfinite(f)
                              or not 0 < f < r / 2.0):
            raise OptionError("--cgvf-corner", f, f"must be a number of Hz in (0, rate/2 = {r / 2.0:g})")
        if self.designs not in DESIGN_KINDS:
            raise OptionError("--designs", self.designs, "allowed: " + ", ".join(DESIGN_KINDS))
        k = self.kalman_detune
        if k is not None and (isinstance(k, bool) or not isinstance(k, (int, float)) or not math.isfinite(k)
                              or not 1e-3 <= k <= 1e6):
            raise OptionError("--kalman-detune", k, "must be a number in [1e-3, 1e6] (1: the case's sensor noise)")
        d = self.delay_samples
        if isinstance(d, bool) or not isinstance(d, int) or not 0 <= d <= MAX_DELAY_SAMPLES:
            raise OptionError("--delay-samples", d, f"must be a whole number of samples in [0, {MAX_DELAY_SAMPLES}]")
        return self

    def as_dict(self) -> dict:
        """Canonical form for the input hash (the corner resolved)."""
        d = {"rate_hz": float(self.rate_hz), "truth_cutoff_hz": float(self.truth_cutoff_hz),
             "kalman_form": "predictor" if self.predictor else "current",
             "cgvf_corner_hz": float(self.corner_hz), "designs": self.designs}
        if self.kalman_detune is not None:
            d["kalman_detune"] = float(self.kalman_detune)
        if self.delay_samples:
            d["delay_samples"] = int(self.delay_samples)
        return d


@dataclass(frozen=True)
class DiscretePlant:
    """A ZOH-discretised modal plant in the contract's interleaved state order.

    ``blocks_A``/``blocks_B``: (n_modes, 2, 2) per mode (B's columns: phi_a [V], F [N]); ``C``: (2, nx), rows
    sensor [V], tip [m]; ``D``: (2, 2) the static correction of the truncated modes, acting on the inputs held
    over the previous interval (module docstring; zeros for an uncorrected plant).  ``design_index[i]``: the design mode (0-based) that truth mode i
    is, or -1."""

    name: str
    rate_hz: float
    blocks_A: np.ndarray
    blocks_B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    freq_hz: np.ndarray
    zeta: np.ndarray
    kinds: tuple
    design_index: np.ndarray
    omega: np.ndarray

    @property
    def ts_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def n_modes(self) -> int:
        return self.freq_hz.size

    @property
    def nx(self) -> int:
        return 2 * self.n_modes

    @property
    def Ad(self) -> np.ndarray:
        return sla.block_diag(*self.blocks_A) if self.n_modes else np.zeros((0, 0))

    @property
    def Bd(self) -> np.ndarray:
        return self.blocks_B.reshape(self.nx, 2)

    def open_loop_poles(self) -> np.ndarray:
        """The discrete poles exp(s_i T) of each mode, upper half plane (one per mode)."""
        s = -self.zeta * self.omega + 1j * self.omega * np.sqrt(np.maximum(1.0 - self.zeta ** 2, 0.0))
        return np.exp(s * self.ts_s)

    def to_control(self):
        """This plant as a discrete ``control.StateSpace`` (``dt`` = the sample period [s]; inputs ``phi_a`` [V],
        ``F`` [N]; outputs ``phi_s`` [V], ``w_tip`` [m]); see :func:`smartbeam.interop.plant_to_control`."""
        from .interop import plant_to_control

        return plant_to_control(self)

    def mode_label(self, i: int) -> str:
        kind = "flexural" if self.kinds[i] == "flexural" else "extensional/other"
        lab = f"{self.name} mode {i + 1} ({self.freq_hz[i]:.2f} Hz, {kind}"
        if self.design_index[i] >= 0 and self.name != "design":
            lab += f", design mode {self.design_index[i] + 1}"
        return lab + ")"


# The saturation watchdog's time (the header's SAT_WATCHDOG_STEPS = this x the rate): a loop clipped at the voltage
# limit for this long in a row is faulted (fault 4).  0.05 s is 6x the longest clipped run of a legitimate loop of
# the built-in case (LQG-y's initial transient on the design plant, 82 steps at 10 kHz), 2x the longest burst of
# LQG-y's slow drift on the truth plant (218 steps), and under one period of the first mode (86 ms), so CGVF's
# limit cycle at Nyquist on the truth plant (clipped at every step) is caught within 500 steps.
SAT_WATCHDOG_S = 0.05


@dataclass(frozen=True)
class DiscreteController:
    """One controller in the contract's generic form (GENERATED_HEADERS.md), plus what it is.

    Arrays: F (nz, nz), G (nz,), H (nz,), J (1,), P (nz, nz), Q (nz,), S (nz,)."""

    id: str
    name: str
    scenario: str
    rate_hz: float
    law: int
    amplitude_v: float
    on_start_step: int
    on_stop_step: int
    u_max_v: float
    y_max_v: float
    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    J: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    S: np.ndarray
    description: tuple = ()
    info: dict = field(default_factory=dict, compare=False)
    Z0: np.ndarray | None = None   # start state per volt of the first sample (None: zeros), see start_state()
    sat_watchdog_steps: int | None = None  # fault 4 after this many clipped steps in a row (None: SAT_WATCHDOG_S)

    @property
    def watchdog_steps(self) -> int:
        """SAT_WATCHDOG_STEPS of the header: ``sat_watchdog_steps``, by default SAT_WATCHDOG_S at the rate."""
        if self.sat_watchdog_steps is not None:
            return int(self.sat_watchdog_steps)
        return max(1, int(round(SAT_WATCHDOG_S * self.rate_hz)))

    @property
    def nz(self) -> int:
        return self.F.shape[0]

    @property
    def z0(self) -> np.ndarray:
        return np.zeros(self.nz) if self.Z0 is None else np.asarray(self.Z0, dtype=float)

    @property
    def ts_s(self) -> float:
        return 1.0 / self.rate_hz

    def to_control(self, nonlinear: bool | None = None):
        """This controller as a discrete python-control system from ``phi_s`` [V] to ``phi_a`` [V] (LTI for the
        linear law, the contract's whole step for the sign law); see
        :func:`smartbeam.interop.controller_to_control`."""
        from .interop import controller_to_control

        return controller_to_control(self, nonlinear=nonlinear)

    def own_poles(self) -> np.ndarray:
        """Poles of the controller's own recursion z -> P F z (its linear part, y and u_sat as inputs)."""
        return np.linalg.eigvals(self.P @ self.F)


# --------------------------------------------------------------------------------------------------------------
# Plants
# --------------------------------------------------------------------------------------------------------------

def zoh_block(omega: float, zeta: float, b_act: float, f_tip: float, ts: float):
    """Exact ZOH (Ad 2x2, Bd 2x2) of eta'' + 2 zeta omega eta' + omega^2 eta = -b phi_a + f F."""
    A = np.array([[0.0, 1.0], [-omega ** 2, -2.0 * zeta * omega]])
    B = np.array([[0.0, 0.0], [-b_act, f_tip]])
    return zoh(A, B, ts)


def discrete_plant(mm: ModalModel, rate_hz: float, name: str, design_index=None, D=None) -> DiscretePlant:
    """The exact ZOH of the modal model ``mm`` at ``rate_hz`` in the interleaved order; ``D`` (2, 2) the static
    correction of the modes ``mm`` truncates (:func:`smartbeam.statics.static_correction`; None: zeros), acting
    on the inputs held over the previous interval (module docstring)."""
    ts = 1.0 / rate_hz
    r = mm.n_modes
    Ab = np.empty((r, 2, 2))
    Bb = np.empty((r, 2, 2))
    for i in range(r):
        Ab[i], Bb[i] = zoh_block(float(mm.omega[i]), float(mm.zeta[i]), float(mm.b_act[i]), float(mm.f_tip[i]), ts)
    C = np.zeros((2, 2 * r))
    C[0, 0::2] = mm.c_sens
    C[1, 0::2] = mm.t_tip
    di = np.arange(r) if design_index is None else np.asarray(design_index, dtype=int)
    Dm = np.zeros((2, 2)) if D is None else np.array(D, dtype=float).reshape(2, 2)
    return DiscretePlant(name=name, rate_hz=float(rate_hz), blocks_A=Ab, blocks_B=Bb, C=C, D=Dm,
                         freq_hz=mm.frequencies_hz.copy(), zeta=mm.zeta.copy(), kinds=tuple(mm.kinds),
                         design_index=di, omega=mm.omega.copy())


def static_gains(plant: DiscretePlant) -> np.ndarray:
    """The static gains (2, 2) of a discrete plant, rows sensor [V], tip [m], columns phi_a [V], F [N]:
    C (I - Ad)^-1 Bd + D, mode by mode (a constant input held for ever, so w_{k-1} = w)."""
    G = plant.D.copy()
    for i in range(plant.n_modes):
        x = np.linalg.solve(np.eye(2) - plant.blocks_A[i], plant.blocks_B[i])
        G += plant.C[:, 2 * i:2 * i + 2] @ x
    return G


def truth_plant(bm, opts: "Options", damping=None, with_correction: bool = True,
                cutoff_hz: float | None = None) -> DiscretePlant:
    """The discrete truth plant of the BeamModel ``bm`` at ``opts``' rate and cut-off: every FE mode up to the
    cut-off (:func:`truth_model`), statically corrected for the modes above it (``with_correction``).
    ``damping`` replaces the damping ratios of its modes (one per truth mode; None: the design modes' ratios
    and ``case.residual_damping`` for the others).  ``cutoff_hz`` overrides ``opts.truth_cutoff_hz`` without
    the command line's Nyquist rule (the ZOH of a mode above the Nyquist frequency is still exact: the report
    compares cut-offs up to 20 kHz at 10 kHz)."""
    from .statics import static_correction

    opts = opts.validate()
    fc = opts.truth_cutoff_hz if cutoff_hz is None else float(cutoff_hz)
    tmm, index = truth_model(bm.case, bm.fe, bm.modes, bm.modal, fc)
    if damping is not None:
        z = np.asarray(damping, dtype=float)
        if z.shape != tmm.zeta.shape:
            raise ValueError(f"damping has shape {z.shape}, the truth plant has {tmm.zeta.size} modes")
        tmm = replace(tmm, zeta=z.copy())
    D = static_correction(bm.fe, tmm) if with_correction else None
    return discrete_plant(tmm, opts.rate_hz, "truth", design_index=index, D=D)


def with_residual_damping(plant: DiscretePlant, mm: ModalModel, zeta: float) -> DiscretePlant:
    """``plant`` (the ZOH of ``mm``) with every mode that is not a design mode at damping ratio ``zeta``."""
    z = np.where(plant.design_index >= 0, plant.zeta, float(zeta))
    return discrete_plant(replace(mm, zeta=z), plant.rate_hz, plant.name, design_index=plant.design_index, D=plant.D)


def stacked_order(r: int) -> np.ndarray:
    """Indices into the interleaved state that give the stacked order [eta_1..eta_r, eta_1'..eta_r']."""
    return np.concatenate([2 * np.arange(r), 2 * np.arange(r) + 1])


def design_matrices(plant: DiscretePlant):
    """(Phi, Gamma_u, Gamma_F, C) of the design plant in the stacked order of smartbeam.statespace."""
    p = stacked_order(plant.n_modes)
    Ad, Bd = plant.Ad, plant.Bd
    return Ad[np.ix_(p, p)], Bd[p, 0:1], Bd[p, 1:2], plant.C[:, p]


def truth_model(case: Case, fe, design_modes: Modes, design_mm: ModalModel, cutoff_hz: float):
    """(ModalModel of every FE mode with f <= cutoff, design_index per mode).  The design modes are matched by
    frequency and shape and substituted bit for bit; every other mode gets ``case.residual_damping``."""
    top = float(design_modes.frequencies_hz.max())
    if cutoff_hz < top:
        raise OptionError("--truth-cutoff", cutoff_hz,
                          f"must be >= the highest design mode ({top:.2f} Hz): the truth plant contains the design modes")
    modes = solve_modes(fe, count=design_modes.omega.size, f_max=cutoff_hz)
    omega = modes.omega.copy()
    shapes = modes.shapes.copy()
    flex = modes.flexural.copy()
    frac = modes.transverse_fraction.copy()
    index = -np.ones(omega.size, dtype=int)
    for i, w in enumerate(design_modes.omega):
        j = int(np.argmin(np.abs(omega - w)))
        overlap = abs(float(shapes[:, j] @ (fe.M @ design_modes.shapes[:, i])))
        if abs(omega[j] - w) > 1e-6 * w or overlap < 0.999 or index[j] >= 0:
            raise RuntimeError(f"design mode {i + 1} ({w / 2 / np.pi:.3f} Hz) not found among the truth modes")
        index[j] = i
        omega[j] = w
        shapes[:, j] = design_modes.shapes[:, i]
        flex[j] = design_modes.flexural[i]
        frac[j] = design_modes.transverse_fraction[i]
    truth_modes = Modes(omega=omega, shapes=shapes, flexural=flex, transverse_fraction=frac)
    damping = [float(design_mm.zeta[index[j]]) if index[j] >= 0 else float(case.residual_damping)
               for j in range(omega.size)]
    mm = modal_model(case, fe, truth_modes, damping)
    # The participations of the design modes exactly as the design model has them (a matrix product over more
    # columns may round differently in the last bit).
    sel = index >= 0
    arrs = {}
    for name in ("b_act", "f_tip", "c_sens", "t_tip"):
        a = getattr(mm, name).copy()
        a[sel] = getattr(design_mm, name)[index[sel]]
        arrs[name] = a
    mm = replace(mm, omega=omega, **arrs)
    return mm, index


# --------------------------------------------------------------------------------------------------------------
# lqrd / kalmd
# --------------------------------------------------------------------------------------------------------------

def _scaled(W):
    s = float(np.max(np.abs(W)))
    return (s if s > 0 else 1.0)


def map_cost(A, B, Q, R, ts, N=None):
    """Van Loan: (Qd, Rd, Nd) of the continuous cost int x'Qx + 2x'Nu + u'Ru dt over one sample with u held."""
    n, m = B.shape
    N = np.zeros((n, m)) if N is None else np.asarray(N, dtype=float)
    Fm = np.zeros((n + m, n + m))
    Fm[:n, :n] = A
    Fm[:n, n:] = B
    W = np.block([[Q, N], [N.T, R]])
    s = _scaled(W)     # the integral is linear in W: scale it to O(1) so expm's scaling-squaring is not driven by it
    k = n + m
    H = np.zeros((2 * k, 2 * k))
    H[:k, :k] = -Fm.T
    H[:k, k:] = W / s
    H[k:, k:] = Fm
    E = sla.expm(H * ts)
    Wd = E[k:, k:].T @ E[:k, k:] * s
    Wd = 0.5 * (Wd + Wd.T)
    return Wd[:n, :n], Wd[n:, n:], Wd[:n, n:]


def map_noise(A, W, ts):
    """Van Loan: Wd = int_0^T e^{As} W e^{A's} ds, the covariance of the sampled plant noise of intensity W."""
    n = A.shape[0]
    s = _scaled(W)
    H = np.zeros((2 * n, 2 * n))
    H[:n, :n] = -A
    H[:n, n:] = W / s
    H[n:, n:] = A.T
    E = sla.expm(H * ts)
    Wd = E[n:, n:].T @ E[:n, n:] * s
    return 0.5 * (Wd + Wd.T)


def _sda(A, G, H, tol=1e-15, maxit=100):
    """Structure-preserving doubling for X = A'XA - A'X G^{1/2}(I + ...)^-1 ... + H, i.e. the DARE with
    G = B R^-1 B', H = Q (no cross term): H_k -> X quadratically (A_k -> 0 at the rate of the closed loop's
    spectral radius squared at every step)."""
    n = A.shape[0]
    eye = np.eye(n)
    for _ in range(maxit):
        W = eye + G @ H
        WA = np.linalg.solve(W, A)
        WG = np.linalg.solve(W, G)
        H1 = H + A.T @ H @ WA
        G = G + A @ WG @ A.T
        A = A @ WA
        G = 0.5 * (G + G.T)
        H1 = 0.5 * (H1 + H1.T)
        done = np.linalg.norm(H1 - H) <= tol * np.linalg.norm(H1)
        H = H1
        if done:
            return H
    raise RuntimeError("the discrete Riccati equation did not converge (is the pair stabilisable and detectable?)")


def dare(A, B, Q, R, N=None, scale=None):
    """The stabilising solution X of X = A'XA - (A'XB + N)(R + B'XB)^-1(B'XA + N') + Q.

    Solved by the structure-preserving doubling algorithm (deterministic, robust for the lightly damped modes
    at high rates, where the QZ reordering of scipy's ``solve_discrete_are`` can fail), after removing the cross
    term (A - B R^-1 N', Q - N R^-1 N'), in the state coordinates x = diag(scale) x~ and with the cost
    normalised to O(1)."""
    n = A.shape[0]
    Ri = np.linalg.inv(R)
    if N is not None:
        A = A - B @ Ri @ N.T
        Q = Q - N @ Ri @ N.T
    d = np.ones(n) if scale is None else np.asarray(scale, dtype=float)
    At = A * d[None, :] / d[:, None]
    Bt = B / d[:, None]
    Qt = Q * d[:, None] * d[None, :]
    c = _scaled(Qt)
    Gt = Bt @ np.linalg.solve(R / c, Bt.T)
    Xt = _sda(At, 0.5 * (Gt + Gt.T), 0.5 * (Qt + Qt.T) / c)
    X = Xt * c / d[:, None] / d[None, :]
    return 0.5 * (X + X.T)


def _energy_scale(omega) -> np.ndarray | None:
    """x = diag(scale) x~ with x~ = [omega_i eta_i, eta_i'] in the stacked order: energy coordinates, in which
    the sampled modal dynamics are close to rotations (well-scaled Riccati equations)."""
    if omega is None:
        return None
    w = np.asarray(omega, dtype=float)
    return np.concatenate([1.0 / w, np.ones(w.size)])


def dlqr(Phi, Gam, Qd, Rd, Nd, omega=None):
    """Discrete LQR with cross term: (K, X); ``omega`` (the modes' rad/s, stacked-order model) scales the states."""
    X = dare(Phi, Gam, Qd, Rd, Nd, scale=_energy_scale(omega))
    K = np.linalg.solve(Rd + Gam.T @ X @ Gam, Gam.T @ X @ Phi + Nd.T)
    return K, X


def lqr_residual(Phi, Gam, Qd, Rd, Nd, X) -> float:
    """Relative residual of the control DARE (Frobenius norm over that of X)."""
    T = Gam.T @ X @ Phi + Nd.T
    res = Phi.T @ X @ Phi - X - T.T @ np.linalg.solve(Rd + Gam.T @ X @ Gam, T) + Qd
    return float(np.linalg.norm(res) / np.linalg.norm(X))


def dkalman(Phi, Cm, Wd, Vd, omega=None):
    """Discrete Kalman filter: (M innovation gain, Lp = Phi M predictor gain, Pp predictor covariance), from the
    dual DARE (in the dual problem the energy scaling is inverted)."""
    sc = _energy_scale(omega)
    Pp = dare(Phi.T, Cm.T, Wd, Vd, scale=None if sc is None else 1.0 / sc)
    M = Pp @ Cm.T @ np.linalg.inv(Cm @ Pp @ Cm.T + Vd)
    return M, Phi @ M, Pp


def kalman_residual(Phi, Cm, Wd, Vd, Pp) -> float:
    S = Cm @ Pp @ Cm.T + Vd
    res = Phi @ Pp @ Phi.T - Pp - Phi @ Pp @ Cm.T @ np.linalg.solve(S, Cm @ Pp @ Phi.T) + Wd
    return float(np.linalg.norm(res) / np.linalg.norm(Pp))


# --------------------------------------------------------------------------------------------------------------
# Controllers
# --------------------------------------------------------------------------------------------------------------

def _window(t_on: float, t_off: float, ts: float):
    """Step window [START, STOP) of a time window [t_on, t_off) (the rounding of smartbeam.simulate)."""
    start = int(math.ceil(t_on / ts - 1e-9))
    stop = -1 if not math.isfinite(t_off) else int(math.ceil(t_off / ts - 1e-9))
    return start, stop


def _kalman_parts(ss, plant: DiscretePlant, cfg: StudyConfig):
    """kalmd at the case's noise figures: (Phi, Gamma, Cm, M, Lp, info), :func:`corrected_kalman` without its
    correction term and detune (the paper's designs)."""
    Phi, Gam, Cm, _, M, Lp, info = corrected_kalman(ss, plant, cfg)
    info.pop("detune")
    return Phi, Gam, Cm, M, Lp, info


def _estimator_form(Phi, Gam, Cm, M, Lp, H_row, predictor: bool):
    n = Phi.shape[0]
    if predictor:
        return dict(F=np.eye(n), G=np.zeros(n), H=H_row, J=np.zeros(1), P=Phi - Lp @ Cm, Q=Gam[:, 0],
                    S=Lp[:, 0])
    return dict(F=np.eye(n) - M @ Cm, G=M[:, 0], H=H_row, J=np.zeros(1), P=Phi.copy(), Q=Gam[:, 0],
                S=np.zeros(n))


def discrete_lqg(ss, ctrl: LinearController, plant: DiscretePlant, cfg: StudyConfig, opts: Options,
                 cid: str, scenario: str, y_max: float) -> DiscreteController:
    """The discrete equivalent (lqrd + kalmd) of the continuous LQG ``ctrl`` (module docstring)."""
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
    """Tustin s/(tau s + 1): (p, k0) of w+ = p w + (1 - p) y, D y = k0 (y - w) (module docstring)."""
    tau = 1.0 / (2.0 * math.pi * corner_hz)
    a = 2.0 * tau / ts
    p = (a - 1.0) / (a + 1.0)
    return p, (1.0 - p) / ts


def differentiator_phase_loss_deg(corner_hz: float, ts: float, f_hz) -> np.ndarray:
    """Phase loss of the Tustin band-limited differentiator against the ideal derivative at ``f_hz``."""
    tau = 1.0 / (2.0 * math.pi * corner_hz)
    ww = (2.0 / ts) * np.tan(np.pi * np.asarray(f_hz, dtype=float) * ts)
    return np.degrees(np.arctan(tau * ww))


def differentiator_gain_ratio(corner_hz: float, ts: float, f_hz) -> np.ndarray:
    """|D(e^{jwT})| / w: the differentiator's gain against the ideal derivative's."""
    tau = 1.0 / (2.0 * math.pi * corner_hz)
    f = np.asarray(f_hz, dtype=float)
    ww = (2.0 / ts) * np.tan(np.pi * f * ts)
    return ww / np.sqrt(1.0 + (tau * ww) ** 2) / (2 * np.pi * f)


def discrete_cgvf(ss, ctrl: LinearController, plant: DiscretePlant, cfg: StudyConfig, opts: Options,
                  cid: str, scenario: str, y_max: float) -> DiscreteController:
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


def start_state(F, G, P, S) -> np.ndarray:
    """Z0 of a filter of the sensor (Q = 0): its rest state per volt of a constant input,
    z = P (F z + G y) + S y, i.e. Z0 = (I - P F)^-1 (P G + S).  Started there from the first sample, a filter
    switched on under a static deflection outputs no derivative (the paper's beam is released from rest)
    instead of a step.  Estimators (Q != 0) start from x^(0) = 0 as in the paper's Eq. (25): Z0 = 0."""
    n = F.shape[0]
    return np.linalg.solve(np.eye(n) - P @ F, P @ G + S)


def _tustin(num, den, ts, prewarp):
    import control

    sysd = control.sample_system(control.tf2ss(control.tf(num, den)), ts, method="tustin",
                                 prewarp_frequency=prewarp)
    return (np.asarray(sysd.A, dtype=float), np.asarray(sysd.B, dtype=float), np.asarray(sysd.C, dtype=float),
            np.asarray(sysd.D, dtype=float))


def discrete_cavf(ss, d: CAVFDesign, plant: DiscretePlant, cfg: StudyConfig, opts: Options,
                  cid: str, scenario: str, y_max: float) -> DiscreteController:
    ts = plant.ts_s
    start, stop = _window(d.t_on, d.t_off, ts)
    r = plant.n_modes
    if d.filter == "ideal":
        Phi, Gam, Cm, M, Lp, kinfo = _kalman_parts(ss, plant, cfg)
        H = np.zeros(2 * r)
        H[r] = -d.sign * d.C_v[0, r]          # v = -s c_1 eta_1'
        form = _estimator_form(Phi, Gam, Cm, M, Lp, H, opts.predictor)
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
        a, b, c, dd = _tustin(num, den, ts, w1)
        n = a.shape[0]
        form = dict(F=np.eye(n), G=np.zeros(n), H=-d.sign * c[0], J=-d.sign * dd[0], P=a, Q=np.zeros(n), S=b[:, 0],
                    Z0=start_state(np.eye(n), np.zeros(n), a, b[:, 0]))
        src = (f"a Tustin band-pass on the band-limited derivative, 2 z w1 s^2/((s^2 + 2 z w1 s + w1^2)(tau s + 1)), "
               f"z = {z:g}, w1 = mode 1, corner {opts.corner_hz:g} Hz, prewarped at w1: v = -s (filtered phi_s')")
        info = {"velocity_source": "bandpass", "corner_hz": opts.corner_hz, "bandpass_damping": z}
    window = f"steps {start} <= k < " + ("forever" if stop == -1 else f"{stop}")
    desc = (f"CAVF, scenario {scenario}: u = A sign(v), A = {d.amplitude:g} V, on for {window} "
            f"(t in [{d.t_on:g}, {d.t_off:g}) s), outside u = 0 V.",
            f"v: {src}; s = {d.sign:+g}.")
    return DiscreteController(id=cid, name="CAVF", scenario=scenario, rate_hz=plant.rate_hz, law=LAW_SIGN,
                              amplitude_v=float(d.amplitude), on_start_step=start, on_stop_step=stop,
                              u_max_v=cfg.voltage_limit, y_max_v=y_max, description=desc, info=info, **form)


# --------------------------------------------------------------------------------------------------------------
# Robust designs (the shipped defaults): the statically corrected model, an estimator that carries the correction
# --------------------------------------------------------------------------------------------------------------

# Sensor-noise factors the Kalman design tries, smallest first: the first that passes the gate ships (the
# paper's noise figures are factor 1).  Raising the sensor-noise intensity slows the filter, which lowers the
# controller's gain above the design band, where the truth plant differs from the design model.
DETUNE_LADDER = (1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 50.0, 70.0, 100.0, 200.0, 500.0, 1000.0)


def corrected_kalman(ss, plant: DiscretePlant, cfg: StudyConfig, detune: float = 1.0):
    """kalmd on the statically corrected design plant: (Phi, Gamma, Cm, du, M, Lp, info).  The measurement is
    y_k = Cm x_k + du u_{k-1} + (the force's share, noise to the filter); the controller knows u_{k-1} (its
    own applied voltage), so the innovation is y_k - Cm x^ - du u_{k-1}.  ``detune`` multiplies the sensor-noise
    intensity (the robust tuning, :data:`DETUNE_LADDER`).  The force's feedthrough D[0, 1] F_{k-1} correlates
    the measurement with the plant noise of the previous interval; the filter ignores that correlation (it
    is 1e-3 of the sensor's response to the force on the paper's beam), a small loss of optimality, not of
    robustness."""
    ts = plant.ts_s
    Phi, Gam, _, Cd = design_matrices(plant)
    Cm = Cd[0:1]
    W = cfg.plant_noise * (ss.B_u @ ss.B_u.T)
    Wd = map_noise(ss.A, W, ts)
    Vd = np.array([[detune * cfg.sensor_noise / ts]])
    M, Lp, Pp = dkalman(Phi, Cm, Wd, Vd, plant.omega)
    info = {"Wd": Wd, "Vd": Vd, "Pp": Pp, "M": M, "Lp": Lp, "detune": float(detune),
            "kalman_residual": kalman_residual(Phi, Cm, Wd, Vd, Pp)}
    return Phi, Gam, Cm, float(plant.D[0, 0]), M, Lp, info


def corrected_estimator_form(Phi, Gam, Cm, du: float, M, Lp, K_row, predictor: bool) -> dict:
    """The contract's arrays of u = K_row x^ with the estimator of :func:`corrected_kalman`; the state is
    z = [x^ (2r); u_{k-1}] (the last entry the applied voltage of the previous step, Q's last entry 1).

    Current estimator: zc = [x^ + M (y - Cm x^ - du u_prev); u_prev], u = K_row x^c,
    z+ = [Phi x^c + Gamma u_sat; u_sat].  Predictor: u = K_row x^,
    z+ = [Phi x^ + Gamma u_sat + Lp (y - Cm x^ - du u_prev); u_sat]."""
    n = Phi.shape[0]
    m = n + 1
    H = np.zeros(m)
    H[:n] = K_row
    P = np.zeros((m, m))
    Q = np.zeros(m)
    Q[:n], Q[n] = Gam[:, 0], 1.0
    S = np.zeros(m)
    F = np.eye(m)
    G = np.zeros(m)
    if predictor:
        P[:n, :n] = Phi - Lp @ Cm
        P[:n, n] = -Lp[:, 0] * du
        S[:n] = Lp[:, 0]
    else:
        F[:n, :n] = np.eye(n) - M @ Cm
        F[:n, n] = -M[:, 0] * du
        G[:n] = M[:, 0]
        P[:n, :n] = Phi
    return dict(F=F, G=G, H=H, J=np.zeros(1), P=P, Q=Q, S=S)


def corrected_lqr_gain(ss, ctrl: LinearController, plant: DiscretePlant, params: dict):
    """lqrd of the regulator of ``ctrl`` on the corrected model: LQR-y weights the corrected sensor voltage
    phi_s = c' eta + du phi_a (cost q1 phi_s^2 = x'C'q1 C x + 2 x'C'q1 du u + q1 du^2 u^2) and the modal
    sensor velocity c' eta' (the quasi-static share of phi_s' needs u', which no state feedback weights);
    LQR-x's state weighting is unchanged.  Returns (K, info)."""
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
    """A linear controller u = K_row x^ on the corrected estimator at sensor-noise factor ``detune``."""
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
    """K_row of CGVF on the estimated sensor velocity: u = -s G c' eta^' (paper Eq. 15 with phi_s' estimated)."""
    r = ss.omega.size
    row = np.zeros(2 * r)
    row[r:] = -actuation_sign(ss) * gain * ss.C[1, r:]
    return row


def robust_cavf(ss, d: CAVFDesign, plant: DiscretePlant, cfg: StudyConfig, opts: Options, cid: str,
                scenario: str, y_max: float, detune: float) -> DiscreteController:
    """CAVF on the first-mode velocity of the corrected estimator (the sign law, its window as the paper's)."""
    ts = plant.ts_s
    start, stop = _window(d.t_on, d.t_off, ts)
    r = plant.n_modes
    Phi, Gam, Cm, du, M, Lp, kinfo = corrected_kalman(ss, plant, cfg, detune)
    row = np.zeros(2 * r)
    row[r] = -d.sign * d.C_v[0, r]
    form = corrected_estimator_form(Phi, Gam, Cm, du, M, Lp, row, opts.predictor)
    window = f"steps {start} <= k < " + ("forever" if stop == -1 else f"{stop}")
    desc = (f"CAVF, scenario {scenario}: u = A sign(v), A = {d.amplitude:g} V, on for {window} "
            f"(t in [{d.t_on:g}, {d.t_off:g}) s), outside u = 0 V.",
            "v = -s c_1 eta_1' from the statically corrected Kalman filter ("
            + ("predictor" if opts.predictor else "current estimator") + f" form, sensor-noise factor {detune:g}); "
            f"s = {d.sign:+g}.")
    info = {"velocity_source": "estimator", **kinfo, "form": "predictor" if opts.predictor else "current",
            "design": "robust"}
    return DiscreteController(id=cid, name="CAVF", scenario=scenario, rate_hz=plant.rate_hz, law=LAW_SIGN,
                              amplitude_v=float(d.amplitude), on_start_step=start, on_stop_step=stop,
                              u_max_v=cfg.voltage_limit, y_max_v=y_max, description=desc, info=info, **form)


# --------------------------------------------------------------------------------------------------------------
# Stationary figures
# --------------------------------------------------------------------------------------------------------------

def stationary_std(plant: DiscretePlant, ctrl: DiscreteController, hold: int, force_variance: float):
    """Stationary std of (tip [m], voltage [V], sensor [V]) of the linear discrete loop driven by a tip force
    held over ``hold`` steps (variance per held sample), averaged over the steps of a hold interval."""
    from .margins import closed_loop

    A, B, C = closed_loop(plant, ctrl)
    W = np.array([[force_variance]])
    X, subs = held_noise_state_covariance(A, B, hold, W)
    Y = held_noise_output_covariance(X, subs, C, np.zeros((C.shape[0], 1)), W)
    return np.sqrt(np.diag(Y))


# --------------------------------------------------------------------------------------------------------------
# The whole set
# --------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class DiscreteSet:
    options: Options
    design: DiscretePlant
    truth: DiscretePlant
    controllers: dict            # id -> DiscreteController (CONTROLLER_IDS order)
    checks: dict                 # id -> (design check, truth check)
    x0_truth: np.ndarray         # initial field on the truth modes, interleaved
    x0_design: np.ndarray        # initial field on the design modes, interleaved
    initial_tip_m: float         # C_tip x0_truth
    noise_std_n: float
    noise_hold_steps: int
    sensor_range: dict           # how Y_MAX was chosen
    continuous_truth: dict = field(default_factory=dict)   # id -> max Re s of the continuous design with the
                                                           # continuous truth plant [1/s] (linear designs only)
    initial_force_n: float = 0.0  # the tip force that holds the initial field, released at t = 0 [N]
    truth_modal: ModalModel | None = None                  # the truth plant's modal model (re-damping, reports)
    gates: dict = field(default_factory=dict)              # id -> margins.GateResult on the truth plant
    paper: dict = field(default_factory=dict)              # id -> the paper's design discretised (robust sets)
    rig: object = None                                     # rig designs: the smartbeam.rig.RigTruth of `truth`
    firmware_truth: DiscretePlant | None = None            # the compiled plant (None: `truth`)
    x0_firmware: np.ndarray | None = None                  # the initial field on it

    def truth_at(self, zeta: float) -> DiscretePlant:
        """The truth plant with residual damping ``zeta`` (the design modes keep theirs)."""
        if self.rig is not None:
            return self.rig.plant(zeta)
        return with_residual_damping(self.truth, self.truth_modal, zeta)


def _round_up_125(x: float) -> float:
    e = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0 ** e >= x * (1.0 - 1e-12):
            return float(m * 10.0 ** e)
    return float(10.0 ** (e + 1))


def sensor_range(truth: DiscretePlant, x0_truth: np.ndarray, cfg: StudyConfig, initial_force_n: float = 0.0) -> dict:
    """Y_MAX [V]: ten times the largest sensor voltage of the open-loop scenarios and of a full actuator
    reversal, rounded up to 1-2-5, all on the truth plant:

    * the initial field's sensor voltage at release (t = 0);
    * four standard deviations of the stationary open-loop sensor voltage under the white-noise force;
    * the peak of the sensor's response to the actuator reversing from -U_MAX to +U_MAX (a 2 U_MAX step from
      the static state at -U_MAX) over one period of mode 1: the largest step any controller can command.

    The margin of ten leaves room for the closed loops' own transients (a sign law pumping the residual modes)
    while a diverging loop or a broken sensor line still trips the range check."""
    y0 = abs(float(truth.C[0] @ x0_truth + truth.D[0, 1] * initial_force_n))
    hold = int(round(cfg.noise_hold * truth.rate_hz))
    X, _ = held_noise_state_covariance(truth.Ad, truth.Bd[:, 1:2], hold, np.array([[cfg.noise_variance]]))
    s_open = float(np.sqrt(truth.C[0] @ X @ truth.C[0]))
    n = int(math.ceil(truth.rate_hz / truth.freq_hz[0]))
    A, B = truth.blocks_A, truth.blocks_B[:, :, 0] * (2.0 * cfg.voltage_limit)
    q = np.zeros((truth.n_modes, 2))
    peak = 0.0
    du = truth.D[0, 0] * 2.0 * cfg.voltage_limit      # the feedthrough sees the step from the next sample on
    for k in range(n):
        peak = max(peak, abs(float(truth.C[0, 0::2] @ q[:, 0] + truth.C[0, 1::2] @ q[:, 1]) + (du if k else 0.0)))
        q = np.einsum("mij,mj->mi", A, q) + B
    worst = max(y0, 4.0 * s_open, peak)
    return {"initial_field_v": y0, "white_noise_open_4std_v": 4.0 * s_open, "reversal_peak_v": peak,
            "largest_v": worst, "y_max_v": _round_up_125(10.0 * worst)}


def continuous_truth_growth(ss_truth, ctrl, d_su: float = 0.0) -> float | None:
    """The largest real part [1/s] of the poles of the *continuous* design ``ctrl`` closed around the continuous
    truth plant ``ss_truth`` (a StateSpace) whose sensor voltage carries the static correction
    phi_s = c x + d_su phi_a: > 0 means the instability is the design's, not the discretisation's.  None for
    CAVF (not linear).

    LQG (z = phi_s): [x; x_c]' = [[A, B C_c], [B_c c, A_c + B_c d C_c]] [x; x_c].  CGVF (u = -s G phi_s',
    phi_s' = c A x + d u' since c B = 0): s G d u' = -u - s G c A x, one more state; with d = 0,
    x' = (A - s G B c A) x."""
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


def _paper_controller(bm, c, name, design, cfg, opts, cid, scenario, y_max):
    if name.startswith("LQG"):
        return discrete_lqg(bm.ss, c, design, cfg, opts, cid, scenario, y_max)
    if name == "CGVF":
        return discrete_cgvf(bm.ss, c, design, cfg, opts, cid, scenario, y_max)
    return discrete_cavf(bm.ss, c, design, cfg, opts, cid, scenario, y_max)


def _robust_controller(bm, c, name, design, cfg, opts, cid, scenario, y_max, params, detune):
    if name.startswith("LQG"):
        K, linfo = corrected_lqr_gain(bm.ss, c, design, params)
        return robust_controller(bm.ss, name, -K[0], design, cfg, opts, cid, scenario, y_max, detune,
                                 info={**linfo, "K_continuous": np.asarray(c.K)})
    if name == "CGVF":
        gain = float(c.weights["G"])
        return robust_controller(
            bm.ss, "CGVF", estimator_cgvf_row(bm.ss, gain), design, cfg, opts, cid, scenario, y_max, detune,
            extra_desc=(f"CGVF on the estimated sensor velocity: u = -s G c' eta^', G = {gain:g} V/(V/s), "
                        f"s = {actuation_sign(bm.ss):+g} (the paper's differentiated sensor is unstable on the real "
                        "beam: its 3297 Hz extensional mode is anti-collocated).",),
            info={"gain": gain, "velocity_source": "estimator"})
    if c.filter != "ideal":
        # a band-pass on the sensor: no estimator to correct; the paper's discretisation
        return discrete_cavf(bm.ss, c, design, cfg, opts, cid, scenario, y_max)
    return robust_cavf(bm.ss, c, design, cfg, opts, cid, scenario, y_max, detune)


def discretise(bm, cfg: StudyConfig, opts: Options, ids=CONTROLLER_IDS) -> DiscreteSet:
    """Every discrete design of ``ids`` (controller ids), both plants, their checks and their gate results.

    ``opts.designs == "robust"`` (default): the shipped designs on the statically corrected model, each
    estimator at the smallest sensor-noise factor of :data:`DETUNE_LADDER` whose loop passes the margin gate on
    the truth plant (or at ``opts.kalman_detune``); the paper's designs, discretised, are kept beside them in
    ``paper`` for the reports.  ``"paper"``: the paper's designs only (lqrd/kalmd of the continuous ones, CGVF on
    the differentiated sensor)."""
    from . import margins as Mg
    from .statics import static_correction, static_tip_force_shape

    opts = opts.validate()
    if not bm.case.residual_damping > 0:
        raise CaseError("modal.residual_damping", bm.case.residual_damping,
                        "must be > 0 for the truth plant: undamped residual modes have no stationary response and "
                        "every loop would be marginal on them")
    hold = cfg.noise_hold * opts.rate_hz
    if abs(hold - round(hold)) > 1e-6 or round(hold) < 1:
        raise OptionError("--rate", opts.rate_hz,
                          f"must make the noise hold study.noise_hold = {cfg.noise_hold:g} s a whole number of steps")
    unknown = [i for i in ids if i not in CONTROLLER_IDS]
    if unknown:
        raise OptionError("--controllers", ",".join(unknown), f"unknown; allowed: {', '.join(CONTROLLER_IDS)}")
    if opts.designs == "rig":
        from .rigdesigns import discretise_rig

        return discretise_rig(bm, cfg, opts, ids)
    # The design plant is the model the designs are made on: the statically corrected one for the robust designs,
    # the paper's own (uncorrected) 4-mode model for the paper's designs.
    design = discrete_plant(bm.modal, opts.rate_hz, "design",
                            D=static_correction(bm.fe, bm.modal) if opts.designs != "paper" else None)
    tmm, index = truth_model(bm.case, bm.fe, bm.modes, bm.modal, opts.truth_cutoff_hz)
    truth = discrete_plant(tmm, opts.rate_hz, "truth", design_index=index, D=static_correction(bm.fe, tmm))
    q, f0 = static_tip_force_shape(bm.fe, cfg.initial_tip)
    Mq = bm.fe.M @ q
    x0t = np.zeros(truth.nx)
    x0t[0::2] = tmm.shapes.T @ Mq
    x0t[2 * np.flatnonzero(index >= 0)] = bm.modal.shapes.T @ Mq    # design modes: exactly the study's projection
    x0d = np.zeros(design.nx)
    x0d[0::2] = bm.modal.shapes.T @ Mq
    rng = sensor_range(truth, x0t, cfg, f0)
    y_max = rng["y_max_v"]

    from .statespace import state_space

    ss_truth = state_space(tmm)
    plants = {}

    def truth_at(z):
        if z not in plants:
            plants[z] = with_residual_damping(truth, tmm, z)
        return plants[z]

    paper_design = discrete_plant(bm.modal, opts.rate_hz, "design")
    zeta_case = float(bm.case.residual_damping)
    ctrls, checks, cont, gates, paper = {}, {}, {}, {}, {}
    designs = {}
    for cid in CONTROLLER_IDS:
        if cid not in ids:
            continue
        name, scenario = ID_PARTS[cid]
        if scenario not in designs:
            designs[scenario] = design_scenario(bm.ss, cfg.designs[scenario], cfg)
        c = designs[scenario][name]
        pc = _paper_controller(bm, c, name, design if opts.designs == "paper" else paper_design, cfg, opts, cid,
                               scenario, y_max)
        if opts.designs == "paper":
            dc = pc
            g = Mg.gate(truth_at, dc, zeta_case, delay_samples=opts.delay_samples)
        else:
            paper[cid] = pc
            ladder = DETUNE_LADDER if opts.kalman_detune is None else (float(opts.kalman_detune),)
            for detune in ladder:
                dc = _robust_controller(bm, c, name, design, cfg, opts, cid, scenario, y_max,
                                        cfg.designs[scenario], detune)
                g = Mg.gate(truth_at, dc, zeta_case, delay_samples=opts.delay_samples)
                if g.passed:
                    break
        ctrls[cid] = dc
        gates[cid] = g
        checks[cid] = (Mg.check(design, dc), Mg.check(truth, dc, opts.delay_samples))
        gc = continuous_truth_growth(ss_truth, c, float(truth.D[0, 0]))
        if gc is not None:
            cont[cid] = gc
    return DiscreteSet(options=opts, design=design, truth=truth, controllers=ctrls, checks=checks, x0_truth=x0t,
                       x0_design=x0d, initial_tip_m=float(truth.C[1] @ x0t + truth.D[1, 1] * f0),
                       noise_std_n=math.sqrt(cfg.noise_variance), noise_hold_steps=int(round(hold)),
                       sensor_range=rng, continuous_truth=cont, initial_force_n=float(f0), truth_modal=tmm,
                       gates=gates, paper=paper)


def enforce(dset: DiscreteSet, override_gate: bool = False) -> None:
    """Raise :class:`~smartbeam.margins.StabilityError` for a loop unstable with the design plant (always) or
    below the margin gate on the truth plant (unless ``override_gate``), naming the margin that fails, by how
    much and where."""
    from .margins import StabilityError

    bad_design = [d for d, _ in dset.checks.values() if not d.stable]
    if bad_design:
        raise StabilityError(f"refused: unstable with the design plant (the {dset.design.n_modes}-mode model):\n" +
                             "\n".join("  - " + c.verdict() for c in bad_design), bad_design)
    bad = [g for g in dset.gates.values() if not g.passed]
    if bad and not override_gate:
        where = ("the rig truth plant (smartbeam.rig: FE modes, static residual, electronics" if dset.rig is not None
                 else f"the truth plant (every FE mode below {dset.options.truth_cutoff_hz:g} Hz, statically corrected")
        raise StabilityError(
            f"refused: below the margin gate on {where}; gate: disk margin alpha >= "
            f"{bad[0].spec.min_disk_alpha:g}, delay margin >= {bad[0].spec.min_delay_samples:g} samples, stable for "
            f"residual damping {min(bad[0].spec.damping):g} to {max(bad[0].spec.damping):g}); pass --override-gate "
            "to generate anyway (the headers then say so):\n" +
            "\n".join(f"  - {g.controller}: " + "; ".join(g.failures) for g in bad), bad)
