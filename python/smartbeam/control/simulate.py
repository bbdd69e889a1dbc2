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

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .closedloop import LinearLoop, SwitchedLoop
from .lti import held_noise_output_covariance, held_noise_state_covariance, zoh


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
    if force is None:
        force = np.zeros((1 if x0 is None or np.ndim(x0) == 1 else np.shape(x0)[0], n_steps))
    force = np.atleast_2d(force)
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
    t = np.arange(n_steps) * dt
    return Records(t=t, tip=Y[:, :, 0], voltage=Y[:, :, 1], sensor=Y[:, :, 2], force=force)


def simulate_switched(loop: SwitchedLoop, dt: float, n_steps: int, x0=None, force=None,
                      sensor_noise=None) -> Records:
    """Run a sampled-data loop (module docstring); arrays as in :func:`simulate_linear`.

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
    Cl = loop.C_law[0]
    tip = np.empty((S, n_steps))
    sens = np.empty((S, n_steps))
    u_rec = np.empty((S, n_steps))
    k_on = int(np.ceil(loop.t_on / dt - 1e-9))
    k_off = n_steps if not np.isfinite(loop.t_off) else int(np.ceil(loop.t_off / dt - 1e-9))
    lim = loop.limit
    for k in range(n_steps):
        y = loop.C_out @ x
        tip[:, k], sens[:, k] = y[0], y[1]
        s = Cl @ x + loop.D_lv * v[:, k]
        if loop.law == "sign":
            u = loop.amplitude * np.sign(s) if k_on <= k < k_off else np.zeros(S)
        else:
            u = np.clip(s, -lim, lim)
        u_rec[:, k] = u
        x = Phi @ x + Gu * u + GF * force[:, k] + Gv * v[:, k]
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
