"""Fixed-rate plants: the exact ZOH of a modal model, the one truth-plant builder, the sensor range.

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
    (:func:`smartbeam.model.statics.static_correction`).  The truncated modes are stiff: they follow their input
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
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..control.lti import held_noise_state_covariance, zoh
from ..control.studyconfig import StudyConfig
from ..errors import CaseError, InputError, OptionError
from ..model.case import Case
from ..model.modal import ModalModel, Modes, modal_model, solve_modes
from .contract import DiscretePlant, Options


def zoh_block(omega: float, zeta: float, b_act: float, f_tip: float, ts: float):
    """Exact ZOH of one mode, eta'' + 2 zeta omega eta' + omega^2 eta = -b phi_a + f F.

    Parameters
    ----------
    omega : float
        The natural frequency [rad/s].
    zeta : float
        The damping ratio [-].
    b_act : float
        The actuator's participation b.
    f_tip : float
        The tip force's participation f.
    ts : float
        The sample period [s].

    Returns
    -------
    Ad : numpy.ndarray
        (2, 2) on [eta, eta'].
    Bd : numpy.ndarray
        (2, 2) columns phi_a [V], F [N].
    """
    A = np.array([[0.0, 1.0], [-omega ** 2, -2.0 * zeta * omega]])
    B = np.array([[0.0, 0.0], [-b_act, f_tip]])
    return zoh(A, B, ts)



def discrete_plant(mm: ModalModel, rate_hz: float, name: str, design_index=None, D=None) -> DiscretePlant:
    """The exact ZOH of a modal model in the interleaved order (module docstring).

    Parameters
    ----------
    mm : ModalModel
        The modal model.
    rate_hz : float
        The sample rate [Hz].
    name : str
        ``"design"`` or ``"truth"``.
    design_index : array_like, optional
        Per mode, the design mode it is (0-based) or -1; default every mode its own.
    D : numpy.ndarray, optional
        (2, 2) the static correction of the modes ``mm`` truncates
        (:func:`smartbeam.model.statics.static_correction`), acting on the inputs held over the previous
        interval; None: zeros.

    Returns
    -------
    DiscretePlant
        The plant.
    """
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
    """The static gains of a discrete plant: C (I - Ad)^-1 Bd + D, mode by mode.

    A constant input held for ever, so w_{k-1} = w.

    Parameters
    ----------
    plant : DiscretePlant
        The plant.

    Returns
    -------
    numpy.ndarray
        (2, 2) rows sensor [V], tip [m]; columns phi_a [V], F [N].
    """
    G = plant.D.copy()
    for i in range(plant.n_modes):
        x = np.linalg.solve(np.eye(2) - plant.blocks_A[i], plant.blocks_B[i])
        G += plant.C[:, 2 * i:2 * i + 2] @ x
    return G



def truth_plant(bm, opts: "Options", damping=None, with_correction: bool = True,
                cutoff_hz: float | None = None, damping_factors=None) -> DiscretePlant:
    """The discrete truth plant of a model: every FE mode up to the cut-off, statically corrected for the rest.

    Parameters
    ----------
    bm : BeamModel
        The model.
    opts : Options
        The rate and the cut-off.
    damping : array_like, optional
        Replaces the damping ratios of its modes (one per truth mode); None: the design modes' ratios and
        ``case.residual_damping`` for the others.
    with_correction : bool, optional
        Carry the static correction of the modes above the cut-off.
    cutoff_hz : float, optional
        Overrides ``opts.truth_cutoff_hz`` without the command line's Nyquist rule (the ZOH of a mode above the
        Nyquist frequency is still exact: the report compares cut-offs up to 20 kHz at 10 kHz).
    damping_factors : callable, optional
        Instead of ``damping``: ``damping_factors(n)`` returns n factors on the n truth modes' ratios (the number
        of truth modes is known only after the modal solve, so an as-built beam's scattered damping is applied
        here in the one solve, smartbeam.studies.robustness).

    Returns
    -------
    DiscretePlant
        Named ``"truth"`` (:func:`truth_model` has the modes).
    """
    from ..model.statics import static_correction

    opts = opts.validate()
    fc = opts.truth_cutoff_hz if cutoff_hz is None else float(cutoff_hz)
    tmm, index = truth_model(bm.case, bm.fe, bm.modes, bm.modal, fc)
    if damping is not None:
        z = np.asarray(damping, dtype=float)
        if z.shape != tmm.zeta.shape:
            raise InputError(f"damping has shape {z.shape}, the truth plant has {tmm.zeta.size} modes")
        tmm = replace(tmm, zeta=z.copy())
    if damping_factors is not None:
        if damping is not None:
            raise InputError("truth_plant: give damping or damping_factors, not both")
        tmm = replace(tmm, zeta=np.asarray(tmm.zeta, dtype=float) * damping_factors(tmm.n_modes))
    D = static_correction(bm.fe, tmm) if with_correction else None
    return discrete_plant(tmm, opts.rate_hz, "truth", design_index=index, D=D)



def with_residual_damping(plant: DiscretePlant, mm: ModalModel, zeta: float) -> DiscretePlant:
    """A plant with every mode that is not a design mode at another damping ratio.

    Parameters
    ----------
    plant : DiscretePlant
        The plant, the ZOH of ``mm``.
    mm : ModalModel
        Its modal model.
    zeta : float
        The residual modes' damping ratio.

    Returns
    -------
    DiscretePlant
        The re-damped plant (the same D).
    """
    z = np.where(plant.design_index >= 0, plant.zeta, float(zeta))
    return discrete_plant(replace(mm, zeta=z), plant.rate_hz, plant.name, design_index=plant.design_index, D=plant.D)



def stacked_order(r: int) -> np.ndarray:
    """Indices into the interleaved state that give the stacked order [eta_1..eta_r, eta_1'..eta_r'].

    Parameters
    ----------
    r : int
        The number of modes.

    Returns
    -------
    numpy.ndarray
        (2r,) the indices.
    """
    return np.concatenate([2 * np.arange(r), 2 * np.arange(r) + 1])



def design_matrices(plant: DiscretePlant):
    """The design plant's matrices in the stacked order of smartbeam.model.statespace.

    Parameters
    ----------
    plant : DiscretePlant
        The design plant.

    Returns
    -------
    Phi : numpy.ndarray
        (2r, 2r).
    Gamma_u : numpy.ndarray
        (2r, 1) the voltage's input.
    Gamma_F : numpy.ndarray
        (2r, 1) the force's input.
    C : numpy.ndarray
        (2, 2r) rows sensor, tip.
    """
    p = stacked_order(plant.n_modes)
    Ad, Bd = plant.Ad, plant.Bd
    return Ad[np.ix_(p, p)], Bd[p, 0:1], Bd[p, 1:2], plant.C[:, p]



# The truth plant's size budget: every FE mode up to the cutoff is one 2x2 block of the firmware's plant; the
# shipped one has 14. Estimated before the eigen solve from the first mode (a 100 m beam at 5 kHz: ~3000 modes,
# an eigen solve of many minutes).
MAX_TRUTH_MODES = 200
_BETA1_L = 1.8751040687119611  # the clamped-free beam's first root of 1 + cos(bL) cosh(bL) = 0


def expected_modes(f1_hz: float, cutoff_hz: float) -> float:
    """About how many flexural modes of a clamped-free beam lie below ``cutoff_hz``.

    Euler-Bernoulli's f_n / f_1 = (beta_n L / beta_1 L)^2 with beta_n L ~ (2n - 1) pi / 2 (exact to 0.02 % from
    n = 3; shear and rotary inertia lower the high modes, so the count is rather more).

    Parameters
    ----------
    f1_hz : float
        The beam's first mode [Hz].
    cutoff_hz : float
        The cut-off [Hz].

    Returns
    -------
    float
        The estimated number of modes below ``cutoff_hz``; inf when ``f1_hz`` is not positive and finite.
    """
    if not (f1_hz > 0 and math.isfinite(f1_hz)):
        return math.inf
    return 0.5 * (2 * _BETA1_L / math.pi * math.sqrt(max(cutoff_hz, 0.0) / f1_hz) + 1.0)


def truth_model(case: Case, fe, design_modes: Modes, design_mm: ModalModel, cutoff_hz: float):
    """The modal model of every FE mode up to a cut-off, the design modes substituted bit for bit.

    The design modes are matched by frequency and shape; every other mode gets ``case.residual_damping``.

    Parameters
    ----------
    case : Case
        The case.
    fe : FEModel
        Its FE model.
    design_modes : Modes
        The design modes.
    design_mm : ModalModel
        The design modal model.
    cutoff_hz : float
        The cut-off [Hz], at least the highest design mode.

    Returns
    -------
    mm : ModalModel
        Every FE mode with f <= cutoff.
    design_index : numpy.ndarray
        Per mode, the design mode it is (0-based) or -1.

    Raises
    ------
    OptionError
        A cut-off below the highest design mode.
    """
    top = float(design_modes.frequencies_hz.max())
    if cutoff_hz < top:
        raise OptionError("--truth-cutoff", cutoff_hz,
                          f"must be >= the highest design mode ({top:.2f} Hz): the truth plant contains the design modes")
    f1 = float(design_modes.frequencies_hz.min())
    n_est = expected_modes(f1, cutoff_hz)
    if n_est > MAX_TRUTH_MODES:
        fc = f1 * ((2 * MAX_TRUTH_MODES - 1) / (2 * _BETA1_L / math.pi)) ** 2
        raise OptionError("--truth-cutoff", cutoff_hz, f"the truth plant would hold about {n_est:.0f} modes below "
                          f"it (first mode {f1:.3g} Hz), above the budget of {MAX_TRUTH_MODES} (the eigen solve and "
                          f"the firmware's fixed-size plant grow with them); at most about {fc:.3g} Hz here")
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



# The actuator reversal is stepped in Python over one period of mode 1 (about 10 us a step): a budget of
# 2e5 steps (about 2 s) covers f1 >= 0.05 Hz at 10 kHz; a slower first mode is refused, not stepped for hours.
MAX_REVERSAL_STEPS = 200_000


def _round_up_125(x: float) -> float:
    e = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0 ** e >= x * (1.0 - 1e-12):
            return float(m * 10.0 ** e)
    return float(10.0 ** (e + 1))



def sensor_range(truth: DiscretePlant, x0_truth: np.ndarray, cfg: StudyConfig, initial_force_n: float = 0.0) -> dict:
    """Y_MAX: ten times the largest sensor voltage of the open-loop scenarios and of a full actuator reversal.

    Rounded up to 1-2-5, all on the truth plant:

    * the initial field's sensor voltage at release (t = 0);
    * four standard deviations of the stationary open-loop sensor voltage under the white-noise force;
    * the peak of the sensor's response to the actuator reversing from -U_MAX to +U_MAX (a 2 U_MAX step from
      the static state at -U_MAX) over one period of mode 1: the largest step any controller can command.

    The margin of ten leaves room for the closed loops' own transients (a sign law pumping the residual modes)
    while a diverging loop or a broken sensor line still trips the range check.

    Parameters
    ----------
    truth : DiscretePlant
        The truth plant.
    x0_truth : numpy.ndarray
        The initial field on its modes, interleaved.
    cfg : StudyConfig
        The noise and the voltage limit.
    initial_force_n : float, optional
        The force holding the initial field [N].

    Returns
    -------
    dict
        The three voltages, the largest and ``y_max_v`` [V].
    """
    n = truth.rate_hz / truth.freq_hz[0]
    if not n <= MAX_REVERSAL_STEPS:
        raise OptionError("--rate", truth.rate_hz, f"the first mode ({truth.freq_hz[0]:.3g} Hz) is too slow for this "
                          f"sample rate: its period is {n:.3g} samples, above the budget of {MAX_REVERSAL_STEPS:g} "
                          f"(the sensor range's reversal response is stepped over one period); a fixed-rate "
                          f"controller needs f1 >= rate / {MAX_REVERSAL_STEPS:g}")
    n = int(math.ceil(n))
    y0 = abs(float(truth.C[0] @ x0_truth + truth.D[0, 1] * initial_force_n))
    hold = int(round(cfg.noise_hold * truth.rate_hz))
    try:
        X, _ = held_noise_state_covariance(truth.Ad, truth.Bd[:, 1:2], hold, np.array([[cfg.noise_variance]]))
    except FloatingPointError:
        # an undamped (or unstable) open loop has no stationary response to the white-noise force
        raise CaseError("modal.damping", [float(z) for z in truth.zeta[truth.design_index >= 0]],
                        "every mode needs a damping ratio > 0: the open loop's stationary response to the white "
                        "noise (which sets the sensor range) does not exist otherwise") from None
    s_open = float(np.sqrt(truth.C[0] @ X @ truth.C[0]))
    A, B = truth.blocks_A, truth.blocks_B[:, :, 0] * (2.0 * cfg.voltage_limit)
    q = np.zeros((truth.n_modes, 2))
    peak = 0.0
    du = truth.D[0, 0] * 2.0 * cfg.voltage_limit      # the feedthrough sees the step from the next sample on
    for k in range(n):
        peak = max(peak, abs(float(truth.C[0, 0::2] @ q[:, 0] + truth.C[0, 1::2] @ q[:, 1]) + (du if k else 0.0)))
        q = np.einsum("mij,mj->mi", A, q) + B
    worst = max(y0, 4.0 * s_open, peak)
    if not (math.isfinite(worst) and worst > 0):
        raise InputError(f"the sensor patch sees {worst:g} V in every open-loop scenario (initial field, white "
                         "noise, actuator reversal): no sensor range can be set; check its material (d31) and its "
                         "position")
    return {"initial_field_v": y0, "white_noise_open_4std_v": 4.0 * s_open, "reversal_peak_v": peak,
            "largest_v": worst, "y_max_v": _round_up_125(10.0 * worst)}
