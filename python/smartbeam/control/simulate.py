"""Time simulation of the closed loops of smartbeam.control.closedloop.

Linear loops are simulated exactly: the force is piecewise constant (held over ``hold`` steps of ``dt``), so the
zero-order-hold discretisation of the closed loop is exact at every step.  The recursion runs once per hold
interval on the lifted system (x_{b+1} = Phi^m x_b + Gamma_m F_b, outputs of the m sub-steps from x_b and F_b)
and over all records at once; a Python loop per fine step would cost ten times more for the same numbers.

Switched loops (CAVF's sign law, saturation) are sampled-data loops at the fine step dt: the law is evaluated
from the state at t_k and its voltage held over [t_k, t_k+1), the plant (and any filter or estimator) integrated
exactly over the step.  That is the paper's fixed-step reading of a sign law; its error is of order dt in the
switching instants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .closedloop import LinearLoop, SwitchedLoop
from .lti import held_noise_output_covariance, held_noise_state_covariance, zoh


# Steps per lifted block of an unforced record (simulate_linear): 50 sub-step maps of an (n, n) loop are a few
# kB, and a 3 s record at 0.1 ms takes 600 Python iterations instead of 30 000.
FREE_BLOCK = 50


@dataclass(frozen=True)
class Records:
    """Time records of S runs.

    Parameters
    ----------
    t : numpy.ndarray
        (n_steps,) time [s].
    tip : numpy.ndarray
        (S, n_steps) tip displacement [m].
    voltage : numpy.ndarray
        (S, n_steps) actuator voltage [V].
    sensor : numpy.ndarray
        (S, n_steps) sensor voltage [V].
    force : numpy.ndarray
        (S, n_steps) tip force [N].
    """

    t: np.ndarray
    tip: np.ndarray
    voltage: np.ndarray
    sensor: np.ndarray
    force: np.ndarray


def step_window(t_on: float, t_off: float, dt: float) -> tuple[int, int]:
    """The steps [start, stop) of a switching window [t_on, t_off): the one rounding of a window to steps.

    A step k is on when t_on <= k dt < t_off, less a 1e-9 step of slack so that a time on the grid
    (t_on = k dt up to rounding) counts as that step.

    Parameters
    ----------
    t_on : float
        The window's start [s].
    t_off : float
        The window's end [s]; inf for none.
    dt : float
        The step [s].

    Returns
    -------
    start : int
        The first step on.
    stop : int
        The first step off again; -1 for none (t_off not finite).
    """
    start = int(math.ceil(t_on / dt - 1e-9))
    stop = -1 if not math.isfinite(t_off) else int(math.ceil(t_off / dt - 1e-9))
    return start, stop


def simulate_linear(loop: LinearLoop, dt: float, n_steps: int, x0=None, force=None, hold: int = 1,
                    sensor_noise=None) -> Records:
    """Run a linear loop exactly (module docstring), the force held constant over blocks of ``hold`` steps.

    Parameters
    ----------
    loop : LinearLoop
        The loop.
    dt : float
        The step [s].
    n_steps : int
        The number of steps.
    x0 : numpy.ndarray, optional
        The initial state (n,) or one per run (S, n); default rest.
    force : numpy.ndarray, optional
        (S, n_steps) the tip force [N]; default zero, one run.
    hold : int, optional
        The force (and the sensor noise) is constant over blocks of this many steps; n_steps a multiple of it.
    sensor_noise : numpy.ndarray, optional
        (S, n_steps) the sensor noise [V], held alike.

    Returns
    -------
    Records
        The records.

    Raises
    ------
    InputError
        n_steps not a multiple of the hold.
    """
    n = loop.A.shape[0]
    free = force is None and sensor_noise is None and hold == 1
    if force is None:
        force = np.zeros((1 if x0 is None or np.ndim(x0) == 1 else np.shape(x0)[0], n_steps))
    force = np.atleast_2d(force)
    if free:
        # No input: the lifted recursion is exact with any block length; FREE_BLOCK steps per Python iteration
        # (a record padded to whole blocks, then cut) instead of one.
        n_out = n_steps
        hold = FREE_BLOCK
        n_steps = -(-n_out // hold) * hold
        force = np.zeros((force.shape[0], n_steps))
    S = force.shape[0]
    if n_steps % hold:
        raise InputError(f"n_steps = {n_steps} is not a multiple of the hold = {hold} steps")
    nb = n_steps // hold
    v = np.zeros_like(force) if sensor_noise is None else np.atleast_2d(sensor_noise)
    if np.any(force.reshape(S, nb, hold) != force.reshape(S, nb, hold)[:, :, :1]) or (
            np.any(v.reshape(S, nb, hold) != v.reshape(S, nb, hold)[:, :, :1])):
        raise InputError("force and sensor noise must be constant over each hold interval")
    Fb = force[:, ::hold]
    Vb = v[:, ::hold]
    Phi, Gam = zoh(loop.A, np.hstack([loop.B_F, loop.B_v]), dt)
    # Lift: the state after j sub-steps from the block start, j = 0..hold-1, and over the whole block.
    Pj = np.empty((hold, n, n))
    Gj = np.empty((hold, n, 2))
    P, G = np.eye(n), np.zeros((n, 2))
    for j in range(hold):
        Pj[j], Gj[j] = P, G
        P, G = Phi @ P, Phi @ G + Gam
    Pm, Gm = P, G
    X = np.empty((nb, n, S))
    x = np.zeros((n, S)) if x0 is None else np.array(np.atleast_2d(x0).T if np.ndim(x0) == 1 else np.asarray(x0).T,
                                                     dtype=float).reshape(n, -1) * np.ones((1, S))
    Wb = np.stack([Fb, Vb], axis=1)  # (S, 2, nb)
    GW = np.einsum("nk,skb->bns", Gm, Wb)
    for b in range(nb):
        X[b] = x
        x = Pm @ x + GW[b]
    O = np.einsum("pn,jnm->jpm", loop.C_out, Pj)               # (hold, 3, n)
    Psi = np.einsum("pn,jnk->jpk", loop.C_out, Gj)             # (hold, 3, 2)
    Y = np.einsum("jpn,bns->sbjp", O, X) + np.einsum("jpk,skb->sbjp", Psi, Wb)
    Y = Y.reshape(S, n_steps, 3)
    Y[:, :, 1] += loop.D_v[1, 0] * v
    if free:
        Y, force, n_steps = Y[:, :n_out], force[:, :n_out], n_out
    t = np.arange(n_steps) * dt
    return Records(t=t, tip=Y[:, :, 0], voltage=Y[:, :, 1], sensor=Y[:, :, 2], force=force)


def simulate_switched(loop: SwitchedLoop, dt: float, n_steps: int, x0=None, force=None,
                      sensor_noise=None, compiled: bool = True) -> Records:
    """Run a sampled-data loop (module docstring); arrays as in :func:`simulate_linear`.

    A sign law on a modal (block-diagonal) plant without sensor noise is switched by the compiled firmware loop
    (:func:`_compiled_sign_law`) and its outputs computed from the voltages it applied (:func:`lifted_response`)
    unless ``compiled`` is False; everything else, and that case without the compiled module, by the numpy
    step loop below.  The two give the same voltages and outputs to rounding (tests/test_simulate.py).

    Parameters
    ----------
    loop : SwitchedLoop
        The loop.
    dt : float
        The step [s].
    n_steps : int
        The number of steps.
    x0 : numpy.ndarray, optional
        The initial state (n,) or one per run (S, n); default rest.
    force : numpy.ndarray, optional
        (S, n_steps) the tip force [N]; default zero, one run.
    sensor_noise : numpy.ndarray, optional
        (S, n_steps) the sensor noise [V].
    compiled : bool, optional
        Let the compiled firmware loop switch a sign law where it can (above).

    Returns
    -------
    Records
        The records; the voltage is the law's (clipped, switched) output.
    """
    n = loop.A.shape[0]
    if force is None:
        force = np.zeros((1, n_steps))
    force = np.atleast_2d(force)
    S = force.shape[0]
    v = np.zeros_like(force) if sensor_noise is None else np.atleast_2d(sensor_noise)
    Phi, Gam = zoh(loop.A, np.hstack([loop.B_u, loop.B_F, loop.B_v]), dt)
    Gu, GF, Gv = Gam[:, 0:1], Gam[:, 1:2], Gam[:, 2:3]
    x = np.zeros((n, S))
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float)
        x[: x0.shape[-1]] = (x0[:, None] if x0.ndim == 1 else x0.T)
    if compiled and loop.law == "sign" and not np.any(v):
        u = _compiled_sign_law(loop, Phi, Gam[:, :2], x, force, n_steps, dt)
        if u is not None:
            Y = lifted_response(Phi, Gam[:, :2], loop.C_out[:2], x, np.stack([u, force], axis=-1))
            return Records(t=np.arange(n_steps) * dt, tip=Y[:, :, 0], voltage=u, sensor=Y[:, :, 1], force=force)
    tip = np.empty((S, n_steps))
    sens = np.empty((S, n_steps))
    u_rec = np.empty((S, n_steps))
    k_on, k_off = step_window(loop.t_on, loop.t_off, dt)
    if not math.isfinite(loop.t_off):
        k_off = n_steps
    lim = loop.limit
    # One product per step gives the outputs, the law's signal and the free state update (rows of M); the
    # force and sensor-noise terms are formed for a chunk of steps at once.  The per-step Python overhead, not
    # the arithmetic, is the cost of this loop.
    M = np.vstack([loop.C_out[:2], loop.C_law[:1], Phi])
    sign = loop.law == "sign"
    noisy = loop.D_lv != 0.0 and np.any(v != 0.0)
    has_v = np.any(v != 0.0)
    chunk = 2000
    for c0 in range(0, n_steps, chunk):
        c1 = min(n_steps, c0 + chunk)
        W = GF[None] * force[:, c0:c1].T[:, None, :]                  # (steps, n, S)
        if has_v:
            W = W + Gv[None, :, :] * v[:, c0:c1].T[:, None, :]
        dv = loop.D_lv * v[:, c0:c1].T if noisy else np.zeros((c1 - c0, 1))
        for k in range(c0, c1):
            y = M @ x
            s = y[2] + dv[k - c0] if noisy else y[2]
            if sign:
                u = loop.amplitude * np.sign(s) if k_on <= k < k_off else np.zeros(S)
            else:
                u = np.clip(s, -lim, lim)
            tip[:, k], sens[:, k], u_rec[:, k] = y[0], y[1], u
            x = y[3:] + Gu * u + W[k - c0]
    return Records(t=np.arange(n_steps) * dt, tip=tip, voltage=u_rec, sensor=sens, force=force)


def stationary_covariance(loop: LinearLoop, dt: float, hold: int, force_variance: float,
                          sensor_variance: float = 0.0) -> np.ndarray:
    """Exact stationary covariance of (tip, voltage, sensor) of a linear loop driven by held white noise.

    Averaged over the ``hold`` sub-steps of an interval.

    Parameters
    ----------
    loop : LinearLoop
        The loop.
    dt : float
        The step [s].
    hold : int
        The steps each noise sample is held.
    force_variance : float
        The tip force's variance per held sample [N^2].
    sensor_variance : float, optional
        The sensor noise's variance per held sample [V^2].

    Returns
    -------
    numpy.ndarray
        (3, 3) covariance of tip [m], voltage [V], sensor [V].
    """
    Phi, Gam = zoh(loop.A, np.hstack([loop.B_F, loop.B_v]), dt)
    W = np.diag([force_variance, sensor_variance])
    X, subs = held_noise_state_covariance(Phi, Gam, hold, W)
    # The voltage's direct term in the sensor noise v is held with it.
    D = np.hstack([np.zeros((3, 1)), loop.D_v])
    return held_noise_output_covariance(X, subs, loop.C_out, D, W)


def _compiled_sign_law(loop: SwitchedLoop, Phi, Gam, x, force, n_steps: int, dt: float):
    """The voltages (S, n_steps) of the sign law u_k = amplitude sign(C_law x_k) in its on-window, switched by the
    firmware's own loop (smartbeam._firmware.user_closed_loop, ~30 ns a step against ~7 us for a numpy step):
    the plant's ZOH (Phi, Gam[:, (u, F)]) as the firmware's per-mode blocks, the law's signal C_law x as the
    "sensor" the controller reads, the controller the identity J = 1 (no state) under the sign law.  None when
    the compiled module is missing, the loop is not block-diagonal in the modal (eta_i, eta_i') pairs, or a
    record faults (a non-finite state): the caller then runs the numpy loop."""
    from ..compiled import firmware

    fw = firmware()
    if fw is None:
        return None
    n = Phi.shape[0]
    r = n // 2
    if n != 2 * r or r < 1 or r > 16:
        return None
    perm = np.ravel(np.column_stack([np.arange(r), np.arange(r) + r]))   # [eta_1, eta_1', eta_2, ...]
    P = Phi[np.ix_(perm, perm)]
    if np.any(P[np.kron(np.eye(r), np.ones((2, 2))) == 0.0]):
        return None
    blocks_A = np.stack([P[2 * i:2 * i + 2, 2 * i:2 * i + 2] for i in range(r)])
    G = Gam[perm]
    blocks_B = np.stack([G[2 * i:2 * i + 2] for i in range(r)])
    C = np.vstack([loop.C_law[:1], loop.C_out[:1]])[:, perm]
    k_on, k_off = step_window(loop.t_on, loop.t_off, dt)
    zero = np.zeros(1)
    ctrl = fw.user_controller(np.zeros((1, 1)), zero, zero, 1.0, np.zeros((1, 1)), zero, zero, u_max_v=loop.amplitude,
                              y_max_v=np.inf, rate_hz=1.0 / dt, law=1, amplitude_v=loop.amplitude,
                              on_start_step=k_on, on_stop_step=max(k_off, k_on) if k_off >= 0 else -1)
    plant = fw.user_plant(blocks_A, blocks_B, C, rate_hz=1.0 / dt)
    u = np.empty((x.shape[1], n_steps))
    for s_ in range(x.shape[1]):
        ctrl.reset()
        plant.reset(np.ascontiguousarray(x[perm, s_]))
        _, _, _, u[s_], fault = fw.user_closed_loop(ctrl, plant, n_steps, forces=np.ascontiguousarray(force[s_]))
        if np.any(fault):
            return None
    return u


def lifted_response(Phi: np.ndarray, Gam: np.ndarray, C: np.ndarray, x0: np.ndarray, W: np.ndarray,
                    block: int = FREE_BLOCK) -> np.ndarray:
    """Outputs y_k = C x_k of x_{k+1} = Phi x_k + Gam w_k with inputs that change every step.

    The recursion runs once per block of ``block`` steps::

        x_{(b+1)B} = Phi^B x_bB + sum_i Phi^(B-1-i) Gam w_{bB+i},
        y_{bB+j}  = C Phi^j x_bB + sum_{i<j} C Phi^(j-1-i) Gam w_{bB+i},

    the in-block sums as one matrix product over all blocks and records.

    Parameters
    ----------
    Phi : numpy.ndarray
        (n, n) the one-step state matrix.
    Gam : numpy.ndarray
        (n, m) the one-step input matrix.
    C : numpy.ndarray
        (p, n) the output matrix.
    x0 : numpy.ndarray
        (n, S) the initial states of the S records.
    W : numpy.ndarray
        (S, N, m) the inputs.
    block : int, optional
        B, the steps per block.

    Returns
    -------
    numpy.ndarray
        (S, N, p) the outputs.
    """
    n, m = Gam.shape
    p = C.shape[0]
    S, N, _ = W.shape
    B = block
    nb = -(-N // B)
    Wp = np.zeros((S, nb * B, m))
    Wp[:, :N] = W
    Wr = Wp.reshape(S, nb, B, m)
    Pj = np.empty((B + 1, n, n))
    Pj[0] = np.eye(n)
    for j in range(B):
        Pj[j + 1] = Phi @ Pj[j]
    K = np.einsum("inm,mk->ink", Pj[B - 1::-1], Gam)             # Phi^(B-1-i) Gam, i = 0..B-1
    Wf = Wr.reshape(S * nb, B * m)
    D = (Wf @ K.transpose(0, 2, 1).reshape(B * m, n)).reshape(S, nb, n).transpose(1, 2, 0)
    X = np.empty((nb, n, S))
    x = np.array(x0, dtype=float)
    for b in range(nb):
        X[b] = x
        x = Pj[B] @ x + D[b]
    O = np.einsum("pn,jnm->jpm", C, Pj[:B])                      # C Phi^j
    CG = np.einsum("jpn,nk->jpk", O, Gam)                          # C Phi^j Gam
    T = np.zeros((B, B, p, m))                                     # T[j, i] = C Phi^(j-1-i) Gam, i < j
    for j in range(1, B):
        T[j, :j] = CG[j - 1::-1]
    Y = (O.reshape(B * p, n) @ X).reshape(nb, B, p, S).transpose(3, 0, 1, 2)
    Y = Y + (Wf @ T.transpose(1, 3, 0, 2).reshape(B * m, B * p)).reshape(S, nb, B, p)
    return Y.reshape(S, nb * B, p)[:, :N]
