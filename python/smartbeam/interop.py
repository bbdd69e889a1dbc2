"""python-control systems of the package's models and controllers, with named signals.

One job: turn the package's plain arrays into ``control`` objects, so that a user can close, interconnect and
analyse them with python-control.  The conventions are the package's own, written once where they live:
signal order and signs in :mod:`smartbeam.model.statespace` (continuous model) and :mod:`smartbeam.control.designs`
(feedback signs), the discrete plant's interleaved state order in :mod:`smartbeam.pipeline`, the discrete
controllers' step in firmware/GENERATED_HEADERS.md.

Signal names (SI units), shared by every system so that ``control.interconnect`` connects them by name:

=========  =====  ==========================================================
``phi_a``  V      actuator voltage (a controller's output, a plant's input)
``F``      N      tip force, +z (a plant's disturbance input)
``phi_s``  V      sensor voltage (a plant's output, a controller's input)
``dphi_s`` V/s    its rate (continuous model only; CGVF's measurement)
``w_tip``  m      tip displacement, +z
=========  =====  ==========================================================
"""

from __future__ import annotations

import numpy as np

from .errors import InputError

SENSOR, RATE, TIP, ACTUATOR, FORCE = "phi_s", "dphi_s", "w_tip", "phi_a", "F"


def _control():
    import control

    return control


def modal_state_names(r: int, interleaved: bool) -> list:
    """Names of the modal states: ``eta<i>`` (modal coordinate) and ``deta<i>`` (its rate), i = 1..r.

    Parameters
    ----------
    r : int
        The number of modes.
    interleaved : bool
        True: [eta_1, deta_1, eta_2, ...] (the discrete plants); False: stacked [eta_1..eta_r, deta_1..deta_r]
        (the continuous model).

    Returns
    -------
    list of str
        2 r names in the state's order.
    """
    if interleaved:
        return [n for i in range(r) for n in (f"eta{i + 1}", f"deta{i + 1}")]
    return [f"eta{i + 1}" for i in range(r)] + [f"deta{i + 1}" for i in range(r)]


def statespace_to_control(ss, name: str = "smartbeam", full_state: bool = False):
    """The continuous modal model (paper Eqs. 9-11) as a ``control.StateSpace``.

    Parameters
    ----------
    ss : smartbeam.model.statespace.StateSpace
        The modal state space.
    name : str
        The system's name.
    full_state : bool
        Also output every state under its own name (for closing a full-state LQR).

    Returns
    -------
    control.StateSpace
        Continuous (``dt = 0``); inputs ``phi_a`` [V], ``F`` [N]; outputs ``phi_s`` [V], ``dphi_s`` [V/s],
        ``w_tip`` [m] (then the states when ``full_state``); states ``eta1..etar, deta1..detar`` (modal
        coordinates [m sqrt(kg)] and their rates [m sqrt(kg)/s]).
    """
    control = _control()
    r = ss.omega.size
    states = modal_state_names(r, interleaved=False)
    C, outputs = ss.C_all, [SENSOR, RATE, TIP]
    if full_state:
        C, outputs = np.vstack([C, np.eye(2 * r)]), outputs + states
    return control.ss(ss.A, ss.B, C, np.zeros((C.shape[0], 2)), inputs=[ACTUATOR, FORCE], outputs=outputs,
                      states=states, name=name)


def plant_to_control(plant):
    """A discrete plant (ZOH at its rate) as a discrete-time ``control.StateSpace``.

    Parameters
    ----------
    plant : smartbeam.discrete.contract.DiscretePlant
        The design or truth plant of a :class:`~smartbeam.pipeline.DiscreteSet`.

    Returns
    -------
    control.StateSpace
        ``dt`` = the sample period [s]; inputs ``phi_a`` [V], ``F`` [N] (held over the sample); outputs
        ``phi_s`` [V], ``w_tip`` [m]; states interleaved ``eta1, deta1, eta2, ...``, then, when the plant carries
        the static correction D, the inputs held over the previous interval ``phi_a_prev``, ``F_prev``: the
        sample is y_k = C x_k + D w_{k-1} (smartbeam.pipeline's sampling order; the system is
        :func:`smartbeam.analysis.loops.plant_matrices`, strictly proper).
    """
    from .analysis.loops import plant_matrices

    control = _control()
    A, B, C = plant_matrices(plant)
    states = modal_state_names(plant.n_modes, interleaved=True)
    if A.shape[0] > plant.nx:
        states += ["phi_a_prev", "F_prev"]
    return control.ss(A, B, C, np.zeros((2, 2)), dt=plant.ts_s, inputs=[ACTUATOR, FORCE],
                      outputs=[SENSOR, TIP], states=states, name=f"{plant.name}_plant")


def plant_state(plant, x0=None, held_force_n: float = 0.0, held_voltage_v: float = 0.0) -> np.ndarray:
    """The state of :func:`plant_to_control`'s system for a modal state and the held input.

    When the plant carries the static correction (D != 0) the system's state ends with the held input
    w_{-1} = [held_voltage_v, held_force_n] that the first sample sees (the initial field: 0 V and
    ``DiscreteSet.initial_force_n``).

    Parameters
    ----------
    plant : smartbeam.discrete.contract.DiscretePlant
        The plant.
    x0 : array_like, optional
        The modal state (interleaved, ``plant.nx``); default rest.
    held_force_n : float, optional
        The held tip force [N].
    held_voltage_v : float, optional
        The held actuator voltage [V].

    Returns
    -------
    numpy.ndarray
        ``x0``, with the held input appended when the plant has a feedthrough.
    """
    x = np.zeros(plant.nx) if x0 is None else np.asarray(x0, dtype=float)
    if np.any(plant.D != 0.0):
        return np.concatenate([x, [float(held_voltage_v), float(held_force_n)]])
    return x.copy()


def controller_to_control(ctrl, nonlinear: bool | None = None):
    """A discrete controller of the generated headers as a python-control system.

    Parameters
    ----------
    ctrl : smartbeam.discrete.contract.DiscreteController
        One controller of a :class:`~smartbeam.pipeline.DiscreteSet` (``dset.controllers[id]``).
    nonlinear : bool or None
        False: the linear time-invariant part (a ``control.StateSpace``): the linear law with no saturation and
        the law always on; only for a controller with the linear law.  True: the contract's whole step as a
        discrete ``control.NonlinearIOSystem`` (on/off window, linear or sign law, saturation at
        ``U_MAX_V``, the *applied* voltage fed to the update, the ``Z0`` start on the first sample); the input
        fault checks are left out (a simulation has no broken sensor).  None (default): False for the linear
        law, True for the sign law (CAVF).

    Returns
    -------
    control.StateSpace or control.NonlinearIOSystem
        ``dt`` = the sample period [s]; input ``phi_s`` [V]; output ``phi_a`` [V]; states ``z1..z<nz>``;
        named after the controller id.  For the LTI system, start it from ``X0 = Z0 * y_0`` to reproduce the
        firmware's first sample (zero for the estimators; CGVF's differentiator starts at rest on y_0).
    """
    from .analysis.loops import controller_matrices
    from .ids import LAW_LINEAR

    control = _control()
    if nonlinear is None:
        nonlinear = ctrl.law != LAW_LINEAR
    states = [f"z{i + 1}" for i in range(ctrl.nz)]
    if not nonlinear:
        if ctrl.law != LAW_LINEAR:
            raise InputError(f"{ctrl.id}: the sign law has no linear time-invariant form; use nonlinear=True")
        A, B, C, D = controller_matrices(ctrl)
        return control.ss(A, B, C, D, dt=ctrl.ts_s, inputs=[SENSOR], outputs=[ACTUATOR], states=states,
                          name=ctrl.id)

    from .discrete.reference import ReferenceController

    ref = ReferenceController(ctrl)  # the contract's step, one implementation (its pure parts)
    ts = ctrl.ts_s

    def law(t, x, u):
        """(zc, y, u_sat) of the step at time t = k ts from the state x and the sensor sample u[0]."""
        k = int(round(t / ts))
        y = float(u[0])
        z = ref.Z0 * y if k == 0 else np.asarray(x, dtype=float)
        zc, w = ref.law_output(k, z, y)
        return zc, y, min(max(w, -ref.u_max), ref.u_max)

    def update(t, x, u, params):
        zc, y, u_sat = law(t, x, u)
        return ref.next_state(zc, u_sat, y)

    def output(t, x, u, params):
        return np.array([law(t, x, u)[2]])

    return control.nlsys(update, output, inputs=[SENSOR], outputs=[ACTUATOR], states=states, dt=ts,
                         name=ctrl.id)


def linear_controller_to_control(ctrl, ss=None):
    """A continuous linear design (CGVF, LQR, LQG of :mod:`smartbeam.control.designs`) as a ``control.StateSpace``.

    Parameters
    ----------
    ctrl : smartbeam.control.designs.LinearController
        The design: x_c' = A_c x_c + B_c z, u = C_c x_c + D_c z with the measurement z = C_z x.
    ss : smartbeam.model.statespace.StateSpace, optional
        Not needed for the names; accepted so that the call reads the same for every design.

    Returns
    -------
    control.StateSpace
        Continuous; output ``phi_a`` [V]; inputs named after the measurement: ``phi_s`` [V] (LQG),
        ``phi_s, dphi_s`` [V, V/s] (CGVF) or the modal states ``eta<i>, deta<i>`` (full-state LQR: close it
        with ``StateSpace.to_control(full_state=True)``); states ``xc1..``.
    """
    control = _control()
    rows = ctrl.C_z.shape[0]
    if rows == 1:
        inputs = [SENSOR]
    elif np.array_equal(ctrl.C_z, np.eye(rows)):   # full-state feedback (LQR): z = x
        inputs = modal_state_names(rows // 2, interleaved=False)
    else:                                          # CGVF: z = [phi_s, phi_s']
        inputs = [SENSOR, RATE]
    states = [f"xc{i + 1}" for i in range(ctrl.n_states)]
    return control.ss(ctrl.A_c, ctrl.B_c, ctrl.C_c, ctrl.D_c, inputs=inputs, outputs=[ACTUATOR], states=states,
                      name=ctrl.name)


def cavf_to_control(design, ss=None):
    """The continuous CAVF design (paper Eq. 14) as a python-control ``NonlinearIOSystem``.

    Parameters
    ----------
    design : smartbeam.control.designs.CAVFDesign
        The design: u = A sign(-s v) for t in [t_on, t_off), else 0, with v the first mode's velocity signal.
    ss : smartbeam.model.statespace.StateSpace, optional
        Not needed; accepted so that the call reads the same for every design.

    Returns
    -------
    control.NonlinearIOSystem
        Continuous; output ``phi_a`` [V].  The ideal filter (the paper's perfect modal filter, v = c_1 eta_1')
        is static, with the modal states ``eta<i>, deta<i>`` as inputs (close it with
        ``StateSpace.to_control(full_state=True)``); the band-pass filter has two states ``xf1, xf2`` and the
        input ``dphi_s`` [V/s].  The law is the study's (:func:`smartbeam.control.closedloop.cavf_loop`).
    """
    control = _control()
    amp, t_on, t_off, s = float(design.amplitude), float(design.t_on), float(design.t_off), float(design.sign)

    def law(t, v):
        return amp * float(np.sign(-s * v)) if t_on <= t < t_off else 0.0

    if design.filter == "ideal":
        Cv = np.asarray(design.C_v, dtype=float)[0]
        inputs = modal_state_names(Cv.size // 2, interleaved=False)
        return control.nlsys(None, lambda t, x, u, params: np.array([law(t, float(Cv @ u))]), inputs=inputs,
                             outputs=[ACTUATOR], name=design.name)
    Af, Bf, Cf = (np.asarray(a, dtype=float) for a in design.bandpass)
    return control.nlsys(lambda t, x, u, params: Af @ x + Bf[:, 0] * float(u[0]),
                         lambda t, x, u, params: np.array([law(t, float(Cf[0] @ x))]),
                         inputs=[RATE], outputs=[ACTUATOR], states=["xf1", "xf2"], name=design.name)


def closed_loop(plant, ctrl, nonlinear: bool | None = None):
    """A discrete controller closed around a discrete plant in python-control (connected by signal name).

    Parameters
    ----------
    plant : smartbeam.discrete.contract.DiscretePlant
        The design or truth plant.
    ctrl : smartbeam.discrete.contract.DiscreteController
        The controller (same sample rate).
    nonlinear : bool or None
        As :func:`controller_to_control`.

    Returns
    -------
    control.InterconnectedSystem or control.StateSpace
        Input ``F`` [N] (tip force); outputs ``w_tip`` [m], ``phi_a`` [V] (applied), ``phi_s`` [V]; states the
        plant's (with the held inputs when it carries the static correction) then the controller's.  The loop
        of the contract: y_k = C x_k + D w_{k-1}, u_k from y_k, x_{k+1} = Ad x_k + Bd [u_k, F_k].
    """
    control = _control()
    if abs(plant.rate_hz - ctrl.rate_hz) > 1e-9 * plant.rate_hz:
        raise InputError(f"{ctrl.id} runs at {ctrl.rate_hz:g} Hz, the plant at {plant.rate_hz:g} Hz")
    return control.interconnect([plant_to_control(plant), controller_to_control(ctrl, nonlinear)],
                                inplist=[FORCE], outlist=[TIP, ACTUATOR, SENSOR], inputs=[FORCE],
                                outputs=[TIP, ACTUATOR, SENSOR], name=f"{ctrl.id}_loop")
