"""Margins of a discrete loop at the actuator input: disk, gain interval, delay.

Margins: the loop is broken at the actuator input (between the controller's output and the plant's input, the
place where an amplifier's gain or a late sample perturbs it).  With the controller y -> u as K(z) and the plant
u -> y as P(z), the return ratio is L(z) = -K(z) P(z) (negative-feedback convention: the loop is 1 + L).

* disk margin alpha (balanced, skew 0; Seiler, Packard & Gahinet, IEEE CSM 2020): the largest alpha such that the
  loop stays stable for every complex gain f at the break in the disk whose real-axis diameter is
  [(2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha)]; alpha = 2 / max_w |S - T| with S = 1/(1 + L),
  T = L/(1 + L).  Its gain and phase equivalents: that interval and +-2 atan(alpha/2).  python-control 0.10.2's
  ``disk_margins`` computes the same on a given grid (checked in the tests); ours refines the peak.
* gain interval [k_lo, k_hi]: the real gains k at the break for which the loop stays stable (k = 1 nominal),
  from the loop's real-axis crossings k = -1/L(e^{jw}) (the phase crossovers, w = 0 and the Nyquist frequency).
* delay margin [samples]: the smallest extra delay d (continuous in d) that makes the loop marginal: at each
  gain crossover w_c (|L| = 1), the phase lag that takes L onto -1 divided by w_c T.

A margin is meaningful only for a stable loop; an unstable one has alpha = 0, an empty gain interval and a delay
margin of 0.

Two forms: :func:`loop_margins` (one loop, every margin above; the gate's) and :func:`batch_margins` (many
linear loops on one plant, the disk and delay margins only; the as-built Monte Carlo and the design sweep, which
close a handful of controllers around thousands of plants).  The single form refines the peak of |S - T| by
four rounds of 15-point local grids and a parabola's vertex, and the crossings (Im L = 0 and |L| = 1 together)
by regula falsi to rounding (:func:`_roots`), each step one evaluation of L for every candidate; it can take
the plant's response on its grid from a :class:`smartbeam.analysis.loops.PlantGrid` shared by the loops of
one plant (the gate's).  The batch form shares the plant's response on one
grid (the union of every loop's resonances) instead of evaluating it afresh per loop, and refines peaks and
crossings by three rounds of 64-point local grids (2/63 of the bracket per round) on all candidates at once;
tests/test_robustness.py pins it to :func:`loop_margins` (alpha to 1e-7, the delay margin to 1e-8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..discrete.contract import DiscreteController, DiscretePlant
from ..errors import InputError
from ..ids import LAW_LINEAR
from .loops import PlantGrid, _Response, closed_loop, controller_fr, grid, plant_fr


@dataclass(frozen=True)
class LoopMargins:
    """Margins at the actuator input (module docstring).  Frequencies in Hz; the delay margin in samples.

    Parameters
    ----------
    controller : str
        The controller's id.
    plant : str
        The plant's name (``"design"`` / ``"truth"``).
    delay_samples : int
        The computation delay in the loop [samples].
    stable : bool
        The loop is stable (the margins mean something only then).
    disk_alpha : float
        The disk margin alpha; 0 when unstable.
    disk_freq_hz : float
        Where max |S - T| is [Hz].
    gain_interval : tuple of float
        (k_lo, k_hi); (1, 1) when unstable.
    gain_freq_hz : tuple of float
        The frequencies of the crossings that bound it [Hz] (nan: none).
    delay_margin_samples : float
        The delay margin [samples]; inf: abs(L) < 1 everywhere.
    delay_freq_hz : float
        The gain crossover that sets it [Hz].
    disk_phase_deg : float, optional
        The disk's phase equivalent, +-2 atan(alpha/2) [deg].
    max_radius : float, optional
        The closed loop's largest pole radius.
    """

    controller: str
    plant: str
    delay_samples: int
    stable: bool
    disk_alpha: float
    disk_freq_hz: float
    gain_interval: tuple          # (k_lo, k_hi); (1, 1) when unstable
    gain_freq_hz: tuple           # frequencies of the crossings that bound it (nan: none)
    delay_margin_samples: float   # inf: |L| < 1 everywhere
    delay_freq_hz: float
    disk_phase_deg: float = 0.0   # +-2 atan(alpha/2)
    max_radius: float = 0.0

    @property
    def disk_gain_interval(self) -> tuple:
        """The disk's gain equivalent, [(2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha)]; (0, inf) for alpha >= 2."""
        a = self.disk_alpha
        if a >= 2.0:
            return (0.0, math.inf)
        return ((2.0 - a) / (2.0 + a), (2.0 + a) / (2.0 - a))

    def as_dict(self) -> dict:
        """JSON-ready form (the disk's gain interval included).

        Returns
        -------
        dict
            Every field; a non-finite number as None.
        """
        def f(x):
            return None if x is None or not math.isfinite(x) else float(x)

        return {"stable": self.stable, "disk_alpha": f(self.disk_alpha), "disk_freq_hz": f(self.disk_freq_hz),
                "disk_phase_deg": f(self.disk_phase_deg), "disk_gain_interval": [f(v) for v in self.disk_gain_interval],
                "gain_interval": [f(v) for v in self.gain_interval], "gain_freq_hz": [f(v) for v in self.gain_freq_hz],
                "delay_margin_samples": f(self.delay_margin_samples), "delay_freq_hz": f(self.delay_freq_hz),
                "delay_samples": self.delay_samples, "max_radius": f(self.max_radius)}



# A root's bracket is closed to _ROOT_TOL of max(theta, _ROOT_THETA) (a few units of the last place of theta, and
# 1e-18 rad near DC), or the root taken where the function is zero to rounding (within _ROOT_TOL of its scale).
_ROOT_TOL = 4.0 * np.finfo(float).eps
_ROOT_THETA = 1e-3


def _refine_max(fun, theta, values, top: int = 8, rounds: int = 4, points: int = 15):
    """The largest maximum of ``fun`` near the ``top`` largest local maxima on the grid.

    All candidates at once (``fun`` takes an array): between each maximum's grid neighbours, ``rounds`` local
    grids of ``points`` interior points, each keeping the neighbours of its best point (the bracket shrinks by
    2 / (points + 1) per round), then the vertex of the parabola through the best point and its neighbours.
    The largest of every value seen is returned.
    """
    v = np.asarray(values)
    local = np.flatnonzero(np.r_[True, v[1:-1] >= np.maximum(v[:-2], v[2:]), True])
    i = local[np.argsort(v[local])[::-1][:top]]
    lo = theta[np.maximum(i - 1, 0)].astype(float)
    hi = theta[np.minimum(i + 1, theta.size - 1)].astype(float)
    flo, fhi = v[np.maximum(i - 1, 0)], v[np.minimum(i + 1, theta.size - 1)]
    ts, vs = [theta[i]], [v[i]]
    rows = np.arange(i.size)
    s = np.linspace(0.0, 1.0, points + 2)
    for _ in range(rounds):
        t = lo[:, None] + (hi - lo)[:, None] * s[None, :]
        f = np.empty(t.shape)
        f[:, 0], f[:, -1] = flo, fhi
        f[:, 1:-1] = fun(t[:, 1:-1].ravel()).reshape(i.size, points)
        ts.append(t[:, 1:-1].ravel())
        vs.append(f[:, 1:-1].ravel())
        k = np.argmax(f, axis=1)
        a, b = np.maximum(k - 1, 0), np.minimum(k + 1, points + 1)
        lo, hi, flo, fhi = t[rows, a], t[rows, b], f[rows, a], f[rows, b]
        tk, fk = t[rows, k], f[rows, k]
    # the parabola's vertex through (lo, tk, hi) (equal spacing unless at an end of the bracket)
    den = flo - 2.0 * fk + fhi
    with np.errstate(divide="ignore", invalid="ignore"):
        tv = tk + 0.5 * (hi - tk) * (flo - fhi) / den
    ok = np.isfinite(tv) & (tv > lo) & (tv < hi) & (den < 0.0) & (k > 0) & (k < points + 1)
    if np.any(ok):
        ts.append(tv[ok])
        vs.append(fun(tv[ok]))
    t, v = np.concatenate(ts), np.concatenate(vs)
    k = int(np.argmax(v))
    return float(t[k]), float(v[k])


def _roots(fun, lo, hi, flo, fhi, iters: int = 80):
    """The root of ``fun`` in each bracket [lo, hi] (flo, fhi of opposite signs), all brackets at once.

    Regula falsi with the Anderson-Bjorck weight (superlinear on a simple root: the end kept twice has its value
    scaled); a bisection step where the secant point falls outside the bracket or the last four steps did not
    halve it (rounding-level values, where the secant stalls); and Brent's end game: a secant step below the
    tolerance is taken as the tolerance towards the other end, so that the bracket closes.  Stops when the
    bracket is ``_ROOT_TOL`` of max(theta, ``_ROOT_THETA``) wide, or where the value is within ``_ROOT_TOL`` of
    its scale, the larger of the function's own (returned with it) and the bracket's end values (zero to
    rounding: further steps would follow the rounding, as near DC, where L of a DC-blocked loop tends to 0 and
    its imaginary part is rounding over the first grid step).  ``fun(t, rows)`` returns the value and its
    scale at t (one point per bracket of ``rows``).
    """
    a, b = np.asarray(lo, dtype=float).copy(), np.asarray(hi, dtype=float).copy()
    fa, fb = np.asarray(flo, dtype=float).copy(), np.asarray(fhi, dtype=float).copy()
    span = np.maximum(np.abs(fa), np.abs(fb))
    w_check = np.abs(b - a)                     # the bracket's width at the last check (every fourth step)
    n = 0

    def tol_at(t):
        return _ROOT_TOL * np.maximum(np.abs(t), _ROOT_THETA)

    act = np.flatnonzero(np.abs(b - a) > tol_at(b))
    for _ in range(iters):
        if act.size == 0:
            break
        aa, bb, ga, gb = a[act], b[act], fa[act], fb[act]
        tol = tol_at(bb)
        step = gb * (bb - aa) / (gb - ga)
        c = np.where(np.abs(step) < tol, bb + np.copysign(tol, aa - bb), bb - step)
        inside = (c > np.minimum(aa, bb)) & (c < np.maximum(aa, bb))
        n += 1
        if n % 4 == 0:
            slow = np.abs(bb - aa) > 0.5 * w_check[act]
            w_check[act] = np.abs(bb - aa)
            inside &= ~slow
        c = np.where(inside, c, 0.5 * (aa + bb))
        fc, scale = fun(c, act)
        flip = np.sign(fc) != np.sign(gb)       # the root is between b and c: b becomes the other end
        m = np.where(flip, 1.0, 1.0 - fc / gb)
        m = np.where(m > 0.0, m, 0.5)
        a[act] = np.where(flip, bb, aa)
        fa[act] = np.where(flip, gb, ga * m)
        b[act], fb[act] = c, fc
        done = ((np.abs(fc) <= _ROOT_TOL * np.maximum(scale, span[act]))
                | (np.abs(c - a[act]) <= tol_at(c) * (1.0 + 1e-9)))
        act = act[~done]
    return np.where(np.abs(fb) <= np.abs(fa), b, a)



def loop_margins(plant: DiscretePlant, ctrl: DiscreteController, delay_samples: int = 0,
                 plant_grid: PlantGrid | None = None) -> LoopMargins:
    """Disk margin, gain interval and delay margin of a loop broken at the actuator input (module docstring).

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    ctrl : DiscreteController
        The controller; a linear law.
    delay_samples : int, optional
        The computation delay in the loop [samples].
    plant_grid : PlantGrid, optional
        The plant's response on its grid, shared by several controllers (no delay only); the margins are those
        without it to rounding.

    Returns
    -------
    LoopMargins
        The margins; alpha = 0, an empty gain interval and a delay margin of 0 for an unstable loop.

    Raises
    ------
    InputError
        A sign law (not linear).
    """
    if ctrl.law != LAW_LINEAR:
        raise InputError(f"{ctrl.id}: margins are defined for a linear law only (the sign law is not linear)")
    if plant_grid is not None and (plant_grid.plant is not plant or delay_samples):
        raise InputError(f"{ctrl.id}: plant_grid is another plant's, or given with a delay (it has none)")
    hz = 1.0 / (2.0 * math.pi * plant.ts_s)
    lam = np.linalg.eigvals(closed_loop(plant, ctrl, delay_samples)[0])
    rmax = float(np.max(np.abs(lam)))
    if not rmax < 1.0:
        return LoopMargins(ctrl.id, plant.name, int(delay_samples), False, 0.0, math.nan, (1.0, 1.0),
                           (math.nan, math.nan), 0.0, math.nan, 0.0, rmax)

    resp = _Response(plant, ctrl, delay_samples)

    def L(t):
        return resp.loop(np.atleast_1d(t))

    if plant_grid is None:
        th = grid(plant, [ctrl])
        Lg = L(th)
    else:
        th, Pg = plant_grid.on_grid(ctrl)
        Lg = resp.loop(th, Pg)

    # disk margin: alpha = 2 / max |S - T| = 2 / max |(1 - L) / (1 + L)|
    def st(t):
        v = L(t)
        return np.abs((1.0 - v) / (1.0 + v))

    t_dm, peak = _refine_max(st, th, np.abs((1.0 - Lg) / (1.0 + Lg)))
    alpha = 2.0 / peak

    # gain interval: real-axis crossings (Im L = 0); delay margin: gain crossovers (|L| = 1).  Both sets of
    # brackets refined together (one evaluation of L per step for all of them).
    def sign_changes(v):
        s = np.sign(v)
        return np.flatnonzero(s[:-1] * s[1:] < 0)

    g_mag = np.abs(Lg) - 1.0
    i_im, i_mag = sign_changes(Lg.imag), sign_changes(g_mag)
    idx = np.concatenate([i_im, i_mag])
    is_im = np.arange(idx.size) < i_im.size
    flo = np.concatenate([Lg.imag[i_im], g_mag[i_mag]])
    fhi = np.concatenate([Lg.imag[i_im + 1], g_mag[i_mag + 1]])

    def f_cross(t, rows):
        v = L(t)
        r = np.abs(v)
        return np.where(is_im[rows], v.imag, r - 1.0), r

    roots = _roots(f_cross, th[idx], th[idx + 1], flo, fhi)
    tc = np.concatenate([roots[is_im], [1e-9, math.pi]])
    tg = roots[~is_im]
    Lr = L(np.concatenate([tc, tg]))
    Lc = Lr[:tc.size].real
    lo, lo_t, hi, hi_t = 0.0, math.nan, math.inf, math.nan
    for t, v in zip(tc, Lc):
        if v == 0.0:
            continue
        k = -1.0 / v
        if 0.0 <= k < 1.0 and k > lo:
            lo, lo_t = k, float(t)
        elif k > 1.0 and k < hi:
            hi, hi_t = k, float(t)

    # delay margin: at each gain crossover, the phase lag that takes L onto -1, over theta
    dmin, d_t = math.inf, math.nan
    if tg.size:
        lag = (np.angle(Lr[tc.size:]) - math.pi) % (2.0 * math.pi)
        d = lag / tg
        k = int(np.argmin(d))
        dmin, d_t = float(d[k]), float(tg[k])
    return LoopMargins(ctrl.id, plant.name, int(delay_samples), True, float(alpha), t_dm * hz, (lo, hi),
                       (lo_t * hz, hi_t * hz), float(dmin), d_t * hz,
                       float(math.degrees(2.0 * math.atan(alpha / 2.0))), rmax)


# The batch form (module docstring): rounds of local grids on all candidate brackets at once.
_REFINE_POINTS = 64
_REFINE_ROUNDS = 3
_REFINE_TOP = 6             # local maxima of |S - T| refined


@dataclass(frozen=True)
class BatchMargins:
    """The disk and delay margins of one linear loop from :func:`batch_margins`.

    Parameters
    ----------
    stable : bool
        The loop is stable.
    max_radius : float
        The closed loop's largest pole radius.
    disk_alpha : float
        The disk margin alpha; 0 for an unstable loop.
    disk_freq_hz : float
        Where it is [Hz]; nan for an unstable loop.
    delay_margin_samples : float
        The delay margin [samples]; 0 for an unstable loop, inf without a gain crossover (abs(L) < 1
        everywhere).
    """

    stable: bool
    max_radius: float
    disk_alpha: float
    disk_freq_hz: float
    delay_margin_samples: float


def _refine(fun, lo, hi, pick):
    """Shrink the brackets [lo, hi] (arrays) by rounds of local grids: ``pick(t, v)`` returns, per bracket row of
    the (brackets, points) grid t and values v, the index of the sub-interval [t_i, t_(i+1)] to keep."""
    for _ in range(_REFINE_ROUNDS):
        t = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, _REFINE_POINTS)[None, :]
        v = fun(t.ravel()).reshape(t.shape)
        i = pick(t, v)
        rows = np.arange(t.shape[0])
        lo, hi = t[rows, i], t[rows, np.minimum(i + 1, _REFINE_POINTS - 1)]
    return lo, hi


def _first_change(t, v):
    s = np.sign(v)
    ch = s[:, :-1] * s[:, 1:] <= 0
    return np.argmax(ch, axis=1)


def batch_margins(plant: DiscretePlant, controllers: dict) -> dict:
    """The margins of several controllers closed around one plant at the actuator input, no computation delay.

    The module docstring has the batch form.

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    controllers : dict
        Id -> DiscreteController, each with the linear law.

    Returns
    -------
    dict
        Id -> :class:`BatchMargins`.

    Raises
    ------
    InputError
        A controller with the sign law.
    """
    ctrls = dict(controllers)
    bad = [cid for cid, c in ctrls.items() if c.law != LAW_LINEAR]
    if bad:
        raise InputError(f"{', '.join(bad)}: margins are defined for a linear law only (the sign law is not linear)")
    theta = grid(plant, ctrls.values())
    Pf = plant_fr(plant)
    P = Pf(theta)
    hz = plant.rate_hz / (2.0 * math.pi)
    out = {}
    for cid, ctrl in ctrls.items():
        rmax = float(np.max(np.abs(np.linalg.eigvals(closed_loop(plant, ctrl)[0]))))
        if not rmax < 1.0:
            out[cid] = BatchMargins(False, rmax, 0.0, math.nan, 0.0)
            continue

        K = controller_fr(ctrl)

        def L(t, K=K):
            return -K(t) * Pf(t)

        Lg = -K(theta) * P
        st = np.abs((1.0 - Lg) / (1.0 + Lg))
        # the largest local maxima of |S - T| on the grid, each refined between its neighbours
        interior = np.r_[True, st[1:-1] >= np.maximum(st[:-2], st[2:]), True]
        cand = np.flatnonzero(interior)
        cand = cand[np.argsort(st[cand])[::-1][:_REFINE_TOP]]
        lo = theta[np.maximum(cand - 1, 0)]
        hi = theta[np.minimum(cand + 1, theta.size - 1)]

        def f(t, L=L):
            v = L(t)
            return np.abs((1.0 - v) / (1.0 + v))

        lo, hi = _refine(f, lo, hi, lambda t, v: np.clip(np.argmax(v, axis=1) - 1, 0, _REFINE_POINTS - 2))
        tt = np.concatenate([theta[cand], lo, hi])
        vv = np.concatenate([st[cand], f(lo), f(hi)])
        k = int(np.argmax(vv))
        alpha, f_disk, delay = float(2.0 / vv[k]), float(tt[k] * hz), math.inf
        # gain crossovers |L| = 1: the phase lag that takes L onto -1, in samples (lag / theta)
        g = np.abs(Lg) - 1.0
        i = np.flatnonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)
        if i.size:
            def gm(t, L=L):
                return np.abs(L(t)) - 1.0

            lo, hi = _refine(gm, theta[i], theta[i + 1], _first_change)
            glo, ghi = gm(lo), gm(hi)
            w = np.where(ghi != glo, glo / (glo - ghi), 0.5)
            tg = lo + w * (hi - lo)
            lag = (np.angle(L(tg)) - math.pi) % (2.0 * math.pi)
            delay = float(np.min(lag / tg))
        out[cid] = BatchMargins(True, rmax, alpha, f_disk, delay)
    return out
