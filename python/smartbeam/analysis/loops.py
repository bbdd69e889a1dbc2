"""Loop algebra of a discrete plant and controller: their matrices, the closed loop, frequency responses.

The loop (sampling order of the plant, owned by :mod:`smartbeam.discrete.plants`)::

    y_k = C x_k + D w_{k-1},  w = [u_applied, F]       (D acts on the inputs held over the previous interval)
    u_k = controller(y_k[0])                            (the contract's generic form, unsaturated)
    u_applied_k = u_{k-N}                               (N samples of computation delay, default 0)
    x_{k+1} = Ad x_k + Bd w_k

As one linear system the plant is augmented with the held input w_{k-1} (two states) and the N-sample delay
line (N states), see :func:`plant_matrices`.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from ..control.lti import held_noise_output_covariance, held_noise_state_covariance
from ..discrete.contract import DiscreteController, DiscretePlant


def stationary_std(plant: DiscretePlant, ctrl: DiscreteController, hold: int, force_variance: float):
    """Stationary std of (tip, voltage, sensor) of the linear discrete loop driven by a held tip force.

    Averaged over the steps of a hold interval.

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    ctrl : DiscreteController
        The controller (its law taken as linear, unsaturated, on).
    hold : int
        The steps each force sample is held.
    force_variance : float
        The variance per held sample [N^2].

    Returns
    -------
    numpy.ndarray
        (3,) tip [m], voltage [V], sensor [V].
    """
    A, B, C = closed_loop(plant, ctrl)
    W = np.array([[force_variance]])
    X, subs = held_noise_state_covariance(A, B, hold, W)
    Y = held_noise_output_covariance(X, subs, C, np.zeros((C.shape[0], 1)), W)
    return np.sqrt(np.diag(Y))


_GRID_POINTS = 6000          # uniform grid over (0, pi]: the resonances get their own points (grid)



_RESONANCE_POINTS = 60       # per lightly damped pole, over +-8 half-power bandwidths



def controller_matrices(ctrl: DiscreteController):
    """The state-space matrices of the controller's linear map y -> u (law linear, unsaturated, on).

    From the contract's step, zc = F z + G y, u = H zc + J y, z+ = P zc + Q u + S y.

    Parameters
    ----------
    ctrl : DiscreteController
        The controller.

    Returns
    -------
    Ak : numpy.ndarray
        (nz, nz) P F + Q Ck.
    Bk : numpy.ndarray
        (nz, 1) P G + S + Q Dk.
    Ck : numpy.ndarray
        (1, nz) H F.
    Dk : numpy.ndarray
        (1, 1) H G + J.
    """
    F, G, H, J = ctrl.F, ctrl.G[:, None], ctrl.H[None, :], ctrl.J.reshape(1, 1)
    P, Q, S = ctrl.P, ctrl.Q[:, None], ctrl.S[:, None]
    Dk = H @ G + J
    Ck = H @ F
    Ak = P @ F + Q @ Ck
    Bk = P @ G + S + Q @ Dk
    return Ak, Bk, Ck, Dk



def plant_matrices(plant: DiscretePlant, delay_samples: int = 0):
    """The plant as one strictly proper system from [u, F] (u the controller's output) to [sensor, tip].

    State [x; w_{k-1} (2); delay line (N)], the feedthrough D acting on w_{k-1} (module docstring).  Without
    feedthrough and delay it is (Ad, Bd, C) itself.

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    delay_samples : int, optional
        N, the computation delay [samples].

    Returns
    -------
    A : numpy.ndarray
        (m, m) the state matrix.
    B : numpy.ndarray
        (m, 2) columns u [V], F [N].
    C : numpy.ndarray
        (2, m) rows sensor [V], tip [m].
    """
    n, N = plant.nx, int(delay_samples)
    Bd, C, D = plant.Bd, plant.C, plant.D
    has_d = bool(np.any(D != 0.0))
    nw = 2 if has_d else 0
    m = n + nw + N
    A = np.zeros((m, m))
    B = np.zeros((m, 2))
    Cm = np.zeros((2, m))
    A[:n, :n] = plant.Ad
    Cm[:, :n] = C
    if N == 0:
        A_u = None
        B[:n, 0] = Bd[:, 0]
    else:
        # delay line d_1..d_N: d_1+ = u, d_j+ = d_{j-1}; the applied voltage is d_N
        lo = n + nw
        B[lo, 0] = 1.0
        for j in range(1, N):
            A[lo + j, lo + j - 1] = 1.0
        A_u = lo + N - 1
        A[:n, A_u] = Bd[:, 0]
    B[:n, 1] = Bd[:, 1]
    if has_d:
        # w_{k-1}+ = w_k = [u_applied_k, F_k]
        if A_u is None:
            B[n, 0] = 1.0
        else:
            A[n, A_u] = 1.0
        B[n + 1, 1] = 1.0
        Cm[:, n:n + 2] = D
    return A, B, Cm



def closed_loop(plant: DiscretePlant, ctrl: DiscreteController, delay_samples: int = 0, gain: complex = 1.0):
    """The linear loop (no saturation, law linear) with state [plant; controller] and the tip force as input.

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    ctrl : DiscreteController
        The controller (its law taken as linear, unsaturated, on).
    delay_samples : int, optional
        N, the computation delay [samples].
    gain : complex, optional
        Multiplies the loop at the actuator input (a perturbation; complex for the disk-margin scan).

    Returns
    -------
    A : numpy.ndarray
        The closed loop's state matrix.
    B_F : numpy.ndarray
        The tip force's input.
    C_out : numpy.ndarray
        Rows tip [m], voltage [V] (the controller's output), sensor [V].
    """
    Ap, Bp, Cp = plant_matrices(plant, delay_samples)
    Ak, Bk, Ck, Dk = controller_matrices(ctrl)
    cy = Cp[0:1]
    bu = Bp[:, 0:1] * gain
    A = np.block([[Ap + bu @ Dk @ cy, bu @ Ck], [Bk @ cy, Ak]])
    nz = Ak.shape[0]
    B_F = np.vstack([Bp[:, 1:2], np.zeros((nz, 1))])
    C_out = np.vstack([np.hstack([Cp[1:2], np.zeros((1, nz))]), np.hstack([Dk @ cy, Ck]),
                       np.hstack([cy, np.zeros((1, nz))])])
    return A, B_F, C_out



def plant_fr(plant: DiscretePlant, delay_samples: int = 0):
    """The plant's frequency response from the controller's output to the sensor, as a function of theta = w T.

    Per mode its 2x2 block in closed form, the feedthrough on the held input (z^-1 D) and the delay z^-N:
    c (zI - A_i)^-1 b with det = (z - a11)(z - a22) - a12 a21, in real arithmetic on blocks of
    ``_CHUNK`` frequencies (the temporaries stay in cache; numpy's complex division and 450 000-element
    temporaries made this the gate's largest cost).  z - a_ii is taken as (z - 1) + (1 - a_ii) with
    z - 1 = -2 sin^2(theta/2) + j sin theta: cos theta rounds to 1 below theta = 1e-8, and the theta^2 / 2 it
    drops counts near DC, where Re P is a cancellation (with the DC-blocking high-pass, block terms of 2.6e-2
    leave 2.5e-13 at theta = 1e-9).  The complex form was 5e-10 off there; this one is within 1e-11 of an
    extended-precision evaluation on the whole grid (tests/test_rig_gate.py).

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    delay_samples : int, optional
        N, the computation delay [samples].

    Returns
    -------
    callable
        theta (array) -> P(e^{j theta}) [V/V], complex.
    """
    A, B = plant.blocks_A, plant.blocks_B
    c1, c2 = plant.C[0, 0::2], plant.C[0, 1::2]
    a11, a12, a21, a22 = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
    b1, b2 = B[:, 0, 0], B[:, 1, 0]
    g1, g2, q = 1.0 - a11, 1.0 - a22, a12 * a21
    # numerator c1 ((z - a22) b1 + a12 b2) + c2 (a21 b1 + (z - a11) b2) = Re: nv v + nu u + n0, Im: ni sin theta
    nv, nu, n0, ni = c1 * b1, c2 * b2, c1 * a12 * b2 + c2 * a21 * b1, c1 * b1 + c2 * b2
    d = float(plant.D[0, 0])
    N = int(delay_samples)

    def P(theta):
        t = np.asarray(theta, dtype=float)
        z = np.exp(1j * t)
        h = np.sin(0.5 * t)
        er_all, ei_all = -2.0 * h * h, np.sin(t)          # z - 1
        out = np.empty(t.shape, dtype=complex)
        for k in range(0, t.size, _CHUNK):
            er, ei = er_all[k:k + _CHUNK, None], ei_all[k:k + _CHUNK, None]
            u, v = er + g1, er + g2                       # Re(z - a11), Re(z - a22); Im of both: ei
            dr = u * v - ei * ei - q
            di = ei * (u + v)
            nr = nv * v + nu * u + n0
            nim = ni * ei
            w = 1.0 / (dr * dr + di * di)
            out.real[k:k + _CHUNK] = np.einsum("ij->i", (nr * dr + nim * di) * w)
            out.imag[k:k + _CHUNK] = np.einsum("ij->i", (nim * dr - nr * di) * w)
        out += d / z
        return out * z ** (-N) if N else out

    return P


_CHUNK = 1024                # frequencies per block of plant_fr's arithmetic



def controller_fr(ctrl: DiscreteController):
    """The frequency response of the controller's linear map y -> u (:func:`controller_matrices`).

    Through its balanced complex Schur form Ak = U T U^H: K = (Ck U)(zI - T)^-1 (U^H Bk) + Dk by back
    substitution vectorised over the frequencies (a row of T at a time).  Backward stable like a solve per point (these controllers'
    eigenvector matrices have condition numbers up to 1e10, so partial fractions are not), at n^2/2 array
    operations; balancing first (a permuted diagonal similarity, exact in binary) keeps the small entries of
    states that mix modal coordinates and volts over many decades.

    Parameters
    ----------
    ctrl : DiscreteController
        The controller.

    Returns
    -------
    callable
        theta (array) -> K(e^{j theta}) [V/V], complex.
    """

    Ak, Bk, Ck, Dk = controller_matrices(ctrl)
    d = float(Dk[0, 0])
    n = Ak.shape[0]
    if n == 0:
        return lambda theta: np.full(np.shape(theta), d, dtype=complex)
    Ab, Tb = sla.matrix_balance(Ak, permute=True)
    T, U = sla.schur(Ab, output="complex")
    b = U.conj().T @ np.linalg.solve(Tb, Bk[:, 0]).astype(complex)
    c = (Ck[0] @ Tb).astype(complex) @ U

    def K(theta):
        z = np.exp(1j * np.asarray(theta, dtype=float))
        zf = z.reshape(-1)
        # row i of the back substitution: x_i = (b_i + T[i, i+1:] x[i+1:]) / (z - T_ii), a row's sum one product
        # over every frequency (an operation per entry of T was the gate's largest Python overhead)
        x = np.empty((n, zf.size), dtype=complex)
        x[n - 1] = b[n - 1] / (zf - T[n - 1, n - 1])
        for i in range(n - 2, -1, -1):
            x[i] = (b[i] + T[i, i + 1:] @ x[i + 1:]) / (zf - T[i, i])
        return (d + c @ x).reshape(z.shape)

    return K



class _Response:
    """The plant's and the controller's responses of one loop (:func:`plant_fr`, :func:`controller_fr`)."""

    def __init__(self, plant: DiscretePlant, ctrl: DiscreteController | None, delay_samples: int = 0):
        self.plant = plant_fr(plant, delay_samples)
        if ctrl is not None:
            self.controller = controller_fr(ctrl)

    def loop(self, theta, plant_values=None) -> np.ndarray:
        """L = -K P at ``theta``; ``plant_values``: P there already (a :class:`PlantGrid`'s)."""
        return -self.controller(theta) * (self.plant(theta) if plant_values is None else plant_values)



def plant_response(plant: DiscretePlant, theta: np.ndarray, delay_samples: int = 0) -> np.ndarray:
    """P(e^{j theta}) from the controller's output u to the sensor [V/V] (:func:`plant_fr`).

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    theta : numpy.ndarray
        w T in (0, pi].
    delay_samples : int, optional
        N, the computation delay [samples].

    Returns
    -------
    numpy.ndarray
        Complex, one per theta.
    """
    return _Response(plant, None, delay_samples).plant(np.atleast_1d(theta))



def controller_response(ctrl: DiscreteController, theta: np.ndarray) -> np.ndarray:
    """K(e^{j theta}) of the controller's linear map y -> u [V/V], by a solve per frequency.

    Parameters
    ----------
    ctrl : DiscreteController
        The controller.
    theta : numpy.ndarray
        w T in (0, pi].

    Returns
    -------
    numpy.ndarray
        Complex, one per theta.
    """
    Ak, Bk, Ck, Dk = controller_matrices(ctrl)
    z = np.exp(1j * np.atleast_1d(np.asarray(theta, dtype=float)))
    n = Ak.shape[0]
    if n == 0:
        return np.full(z.shape, Dk[0, 0], dtype=complex)
    M = z[:, None, None] * np.eye(n)[None] - Ak[None]
    X = np.linalg.solve(M, np.broadcast_to(Bk.astype(complex), (z.size, n, 1)))
    return (Ck[None] @ X)[:, 0, 0] + Dk[0, 0]



def loop_response(plant: DiscretePlant, ctrl: DiscreteController, theta, delay_samples: int = 0) -> np.ndarray:
    """L(e^{j theta}) = -K P, the return ratio at the actuator input (module docstring).

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    ctrl : DiscreteController
        The controller (its law taken as linear, unsaturated, on).
    theta : numpy.ndarray
        w T in (0, pi].
    delay_samples : int, optional
        N, the computation delay [samples].

    Returns
    -------
    numpy.ndarray
        Complex, one per theta.
    """
    return _Response(plant, ctrl, delay_samples).loop(np.atleast_1d(theta))



def _plant_points(plant: DiscretePlant) -> list:
    """The plant's part of :func:`grid`: 0 Hz, the uniform grid, the points around the plant's poles."""
    pts = [np.array([1e-9]), np.linspace(math.pi / _GRID_POINTS, math.pi, _GRID_POINTS)]
    return pts + _pole_points(plant.open_loop_poles())


def _controller_points(ctrls) -> list:
    """The controllers' part of :func:`grid`: the points around their poles."""
    poles: list = []
    for c in ctrls:
        Ak = controller_matrices(c)[0]
        if Ak.size:
            poles += list(np.linalg.eigvals(Ak))
    return _pole_points(poles)


def _pole_points(poles) -> list:
    span = np.linspace(-8.0, 8.0, _RESONANCE_POINTS)
    pts = []
    for p in poles:
        r, th = abs(p), abs(np.angle(p))
        if r < 0.5 or th <= 0.0:
            continue
        pts.append(th + max(-math.log(r), 1e-7) * span)     # half-power half-width in theta ~ -ln r
    return pts


def _valid(g: np.ndarray) -> np.ndarray:
    return np.unique(g[(g > 0.0) & (g <= math.pi)])


def grid(plant: DiscretePlant, ctrls) -> np.ndarray:
    """The frequency grid, theta in (0, pi], for the loops of a plant with some controllers.

    0 Hz (as theta = 1e-9), a uniform grid, and points over +-8 half-power bandwidths of every lightly damped
    pole of the plant and of the controllers (a 0.1 %-damped mode's peak is 2e-3 of its frequency wide).  0 Hz
    is there because a loop whose |S - T| grows towards DC (low-frequency gain against the static coupling) has
    its peak below the uniform grid's first point.

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    ctrls : iterable of DiscreteController
        The controllers.

    Returns
    -------
    numpy.ndarray
        Sorted, unique.
    """
    return _valid(np.concatenate(_plant_points(plant) + _controller_points(ctrls)))


class PlantGrid:
    """A plant's response P on the plant's part of :func:`grid`, made once for every loop around the plant.

    :func:`plant_fr` without delay.  The gate judges six controllers, and pick() their candidates, on the same
    nine plants, and P on its ~8000 points was most of a loop's margins.

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    """

    def __init__(self, plant: DiscretePlant):
        self.plant = plant
        self.response = plant_fr(plant)
        self.theta = _valid(np.concatenate(_plant_points(plant)))
        self.values = self.response(self.theta)

    def on_grid(self, ctrl: DiscreteController):
        """``grid(plant, [ctrl])`` and P there.

        The controller's points not already on the plant's grid are evaluated and merged in order.

        Parameters
        ----------
        ctrl : DiscreteController
            The controller.

        Returns
        -------
        theta : numpy.ndarray
            The grid, equal to ``grid(plant, [ctrl])``.
        values : numpy.ndarray
            P(e^{j theta}), complex.
        """
        pts = _controller_points([ctrl])
        if not pts:
            return self.theta, self.values
        extra = _valid(np.concatenate(pts))
        extra = extra[~np.isin(extra, self.theta)]
        theta = np.concatenate([self.theta, extra])
        order = np.argsort(theta, kind="stable")
        return theta[order], np.concatenate([self.values, self.response(extra)])[order]
