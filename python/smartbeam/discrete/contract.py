"""The contract's plain data: the discretisation options, the discrete plant and the discrete controller.

These are the types the generated headers carry (contract: firmware/GENERATED_HEADERS.md) and every later
stage takes; the sampling order of a plant (where its static correction D acts) is written in
:mod:`smartbeam.discrete.plants`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import OptionError

DEFAULT_RATE_HZ = 10_000.0



DEFAULT_TRUTH_CUTOFF_HZ = 5_000.0



CGVF_CORNER_FRACTION = 0.2          # default differentiator corner: rate / 5



MAX_RATE_HZ = 1e6



MAX_DELAY_SAMPLES = 16   # the firmware's delay line capacity (rig.hpp kMaxDelaySamples); one definition



DESIGN_KINDS = ("rig", "ladder", "robust", "paper")   # "robust": the ladder's old name



@dataclass(frozen=True)
class Options:
    """The design options of the discretisation (all part of the generated headers' input hash).

    Parameters
    ----------
    rate_hz : float, optional
        The sample rate [Hz].
    truth_cutoff_hz : float, optional
        The truth plant keeps the modes below this frequency [Hz] (at most rate/2).
    predictor : bool, optional
        Kalman filter in predictor form x[k+1|k]; default the current estimator x[k|k].
    cgvf_corner_hz : float, optional
        The corner of CGVF's band-limited differentiator [Hz]; None: CGVF_CORNER_FRACTION * rate.
    designs : {"robust", "paper"}, optional
        The shipped robust designs or the paper's.
    kalman_detune : float, optional
        Robust designs: the sensor-noise factor of the Kalman design; None: the gate's ladder.
    delay_samples : int, optional
        The computation delay the margins are judged with [samples], 0..MAX_DELAY_SAMPLES.
    """

    rate_hz: float = DEFAULT_RATE_HZ
    truth_cutoff_hz: float = DEFAULT_TRUTH_CUTOFF_HZ
    predictor: bool = False
    cgvf_corner_hz: float | None = None      # None: CGVF_CORNER_FRACTION * rate
    designs: str = "rig"                     # "rig" (shipped default: pipeline.discretise_rig), "ladder" (the
                                             # detune ladder of issue 7; "robust" its old name) or "paper"
    kalman_detune: float | None = None       # robust designs: sensor-noise factor; None: the gate's ladder
    delay_samples: int = 0                   # computation delay the margins are judged with

    @property
    def ts_s(self) -> float:
        """The sample period [s]."""
        return 1.0 / self.rate_hz

    @property
    def corner_hz(self) -> float:
        """CGVF's differentiator corner in effect [Hz] (the default resolved)."""
        return self.cgvf_corner_hz if self.cgvf_corner_hz is not None else CGVF_CORNER_FRACTION * self.rate_hz

    def validate(self) -> "Options":
        """Check every option, as the command line does.

        Returns
        -------
        Options
            ``self``, unchanged.

        Raises
        ------
        OptionError
            The first option out of range, named by its command-line flag.
        """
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
        if self.designs == "rig" and k is not None:
            raise OptionError("--kalman-detune", k, "applies to --designs ladder only (each rig design carries its "
                              "own estimator tuning, discrete.shaped.CANDIDATES)")
        d = self.delay_samples
        if isinstance(d, bool) or not isinstance(d, int) or not 0 <= d <= MAX_DELAY_SAMPLES:
            raise OptionError("--delay-samples", d, f"must be a whole number of samples in [0, {MAX_DELAY_SAMPLES}]")
        return self

    def as_dict(self) -> dict:
        """Canonical form for the input hash (the corner resolved).

        Returns
        -------
        dict
            JSON-ready; the detune and the delay only when set.
        """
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

    Parameters
    ----------
    name : str
        ``"design"`` or ``"truth"``.
    rate_hz : float
        The sample rate [Hz].
    blocks_A : numpy.ndarray
        (n_modes, 2, 2) each mode's block of Ad.
    blocks_B : numpy.ndarray
        (n_modes, 2, 2) each mode's block of Bd; columns phi_a [V], F [N].
    C : numpy.ndarray
        (2, nx) rows sensor [V], tip [m].
    D : numpy.ndarray
        (2, 2) the static correction of the truncated modes, acting on the inputs held over the previous
        interval (:mod:`smartbeam.discrete.plants`); zeros for an uncorrected plant.
    freq_hz : numpy.ndarray
        (n_modes,) natural frequencies [Hz].
    zeta : numpy.ndarray
        (n_modes,) damping ratios [-].
    kinds : tuple of str
        Each mode's kind (``"flexural"`` or another).
    design_index : numpy.ndarray
        (n_modes,) the design mode (0-based) that mode i is, or -1.
    omega : numpy.ndarray
        (n_modes,) natural frequencies [rad/s].
    """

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
        """The sample period [s]."""
        return 1.0 / self.rate_hz

    @property
    def n_modes(self) -> int:
        """The number of modes."""
        return self.freq_hz.size

    @property
    def nx(self) -> int:
        """The number of states, 2 n_modes."""
        return 2 * self.n_modes

    @property
    def Ad(self) -> np.ndarray:
        """The (nx, nx) block-diagonal state matrix (a fresh array each call: callers may write into it).

        Assembled by index (the same numbers as ``scipy.linalg.block_diag``, a tenth of its time, which the
        margins pay on every plant they build a closed loop of)."""
        n = self.n_modes
        out = np.zeros((n, 2, n, 2))
        i = np.arange(n)
        out[i, :, i, :] = self.blocks_A
        return out.reshape(2 * n, 2 * n)

    @property
    def Bd(self) -> np.ndarray:
        """The (nx, 2) input matrix; columns phi_a [V], F [N]."""
        return self.blocks_B.reshape(self.nx, 2)

    def open_loop_poles(self) -> np.ndarray:
        """The discrete poles exp(s_i T) of each mode, upper half plane (one per mode).

        Returns
        -------
        numpy.ndarray
            (n_modes,) complex.
        """
        s = -self.zeta * self.omega + 1j * self.omega * np.sqrt(np.maximum(1.0 - self.zeta ** 2, 0.0))
        return np.exp(s * self.ts_s)

    def to_control(self):
        """This plant as a discrete ``control.StateSpace`` (see :func:`smartbeam.interop.plant_to_control`).

        Returns
        -------
        control.StateSpace
            ``dt`` = the sample period [s]; inputs ``phi_a`` [V], ``F`` [N]; outputs ``phi_s`` [V], ``w_tip`` [m].
        """
        from ..interop import plant_to_control

        return plant_to_control(self)

    def mode_label(self, i: int) -> str:
        """How messages name mode ``i``: plant, number, frequency, kind and the design mode it is.

        Parameters
        ----------
        i : int
            The mode's index (0-based).

        Returns
        -------
        str
            For example ``"truth mode 5 (1008.13 Hz, flexural)"``.
        """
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
# The watchdog's leak (the header's SAT_WATCHDOG_LEAK): its count is a leaky bucket, +1 for a clipped step, -LEAK
# (not below 0) for a step inside the limits, fault 4 at SAT_WATCHDOG_STEPS.  So a loop clipped at every step
# faults after SAT_WATCHDOG_STEPS steps, and one clipped in more than LEAK / (LEAK + 1) of its steps (a half)
# faults however its clipped runs are broken up: a limit cycle at the voltage limit whose count of consecutive
# clipped steps is reset by every zero crossing (runs of 217-433 steps, 74-99 % of the samples clipped) faults.
SAT_WATCHDOG_LEAK = 1



@dataclass(frozen=True)
class DiscreteController:
    """One controller in the contract's generic form (GENERATED_HEADERS.md), plus what it is.

    One step (:mod:`smartbeam.discrete.reference`): correction zc = F z + G y, law input v = H zc + J y, the
    law within the on-window, saturation to +-u_max_v, update z = P zc + Q u_sat + S y.

    Parameters
    ----------
    id : str
        The header id (``lqg_x_initial``).
    name : str
        The paper's name (``LQG-x``).
    scenario : str
        ``"initial"`` or ``"white-noise"``.
    rate_hz : float
        The sample rate [Hz].
    law : int
        LAW_LINEAR (u = v) or LAW_SIGN (u = amplitude_v sign(v)).
    amplitude_v : float
        The sign law's amplitude [V].
    on_start_step : int
        The first step of the on-window.
    on_stop_step : int
        The step the window ends before; -1: never.
    u_max_v : float
        The saturation [V].
    y_max_v : float
        The sensor range [V]; a sample beyond it is a latched fault.
    F : numpy.ndarray
        (nz, nz).
    G : numpy.ndarray
        (nz,).
    H : numpy.ndarray
        (nz,).
    J : numpy.ndarray
        (1,).
    P : numpy.ndarray
        (nz, nz).
    Q : numpy.ndarray
        (nz,).
    S : numpy.ndarray
        (nz,).
    description : tuple of str, optional
        Lines for the header's comment.
    info : dict, optional
        What the design is (gains, corner, detune ...), for reports; not compared.
    Z0 : numpy.ndarray, optional
        (nz,) start state per volt of the first sample (None: zeros), see
        :func:`smartbeam.discrete.estimators.start_state`.
    sat_watchdog_steps : int, optional
        The saturation watchdog's threshold (fault 4), in steps (None: SAT_WATCHDOG_S at the rate).
    sat_watchdog_leak : int, optional
        What an unclipped step takes off the watchdog's count (None: SAT_WATCHDOG_LEAK).
    """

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
    sat_watchdog_steps: int | None = None  # the watchdog's count of fault 4 (None: SAT_WATCHDOG_S at the rate)
    sat_watchdog_leak: int | None = None   # what an unclipped step takes off the count (None: SAT_WATCHDOG_LEAK)

    @property
    def watchdog_steps(self) -> int:
        """SAT_WATCHDOG_STEPS of the header: ``sat_watchdog_steps``, by default SAT_WATCHDOG_S at the rate."""
        if self.sat_watchdog_steps is not None:
            return int(self.sat_watchdog_steps)
        return max(1, int(round(SAT_WATCHDOG_S * self.rate_hz)))

    @property
    def watchdog_leak(self) -> int:
        """SAT_WATCHDOG_LEAK of the header: ``sat_watchdog_leak``, by default SAT_WATCHDOG_LEAK."""
        return SAT_WATCHDOG_LEAK if self.sat_watchdog_leak is None else int(self.sat_watchdog_leak)

    @property
    def nz(self) -> int:
        """The number of controller states."""
        return self.F.shape[0]

    @property
    def z0(self) -> np.ndarray:
        """Z0, zeros when None."""
        return np.zeros(self.nz) if self.Z0 is None else np.asarray(self.Z0, dtype=float)

    @property
    def ts_s(self) -> float:
        """The sample period [s]."""
        return 1.0 / self.rate_hz

    def to_control(self, nonlinear: bool | None = None):
        """This controller as a discrete python-control system from ``phi_s`` [V] to ``phi_a`` [V].

        Parameters
        ----------
        nonlinear : bool, optional
            The contract's whole step (window, law, saturation) as a nonlinear system; default: LTI for the
            linear law, nonlinear for the sign law (see :func:`smartbeam.interop.controller_to_control`).

        Returns
        -------
        control.StateSpace or control.NonlinearIOSystem
            The system, ``dt`` = the sample period.
        """
        from ..interop import controller_to_control

        return controller_to_control(self, nonlinear=nonlinear)

    def own_poles(self) -> np.ndarray:
        """Poles of the controller's own recursion z -> P F z (its linear part, y and u_sat as inputs).

        Returns
        -------
        numpy.ndarray
            (nz,) complex.
        """
        return np.linalg.eigvals(self.P @ self.F)
