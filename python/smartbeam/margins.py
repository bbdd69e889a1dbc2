"""Judging a discrete loop: closed-loop stability, the margins at the actuator input, and the shipping gate.

Everything here takes a plant and a controller in the plain forms of :mod:`smartbeam.discretise`
(:class:`~smartbeam.discretise.DiscretePlant`, :class:`~smartbeam.discretise.DiscreteController`) and
judges their loop; nothing here designs or discretises.

The loop (sampling order of the plant, owned by :mod:`smartbeam.discretise`)::

    y_k = C x_k + D w_{k-1},  w = [u_applied, F]       (D acts on the inputs held over the previous interval)
    u_k = controller(y_k[0])                            (the contract's generic form, unsaturated)
    u_applied_k = u_{k-N}                               (N samples of computation delay, default 0)
    x_{k+1} = Ad x_k + Bd w_k

As one linear system the plant is augmented with the held input w_{k-1} (two states) and the N-sample delay
line (N states), see :func:`plant_matrices`.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .discretise import LAW_LINEAR, DiscreteController, DiscretePlant

# Residual damping ratios the gate sweeps (the case's value is checked on top): 0.1 % to 2 %.
GATE_DAMPING = (0.001, 0.0015, 0.002, 0.003, 0.005, 0.0075, 0.01, 0.015, 0.02)
GATE_MIN_DISK_ALPHA = 0.3
GATE_MIN_DELAY_SAMPLES = 2.0

_GRID_POINTS = 6000          # uniform grid over (0, pi]: the resonances get their own points (grid)
_RESONANCE_POINTS = 60       # per lightly damped pole, over +-8 half-power bandwidths


class StabilityError(ValueError):
    """Code generation refused: a discrete loop fails a check (unstable with the design plant, or below the
    gate with the truth plant).  ``checks`` holds the failed check objects."""

    def __init__(self, message: str, checks):
        self.checks = tuple(checks)
        super().__init__(message)


# --------------------------------------------------------------------------------------------------------------
# Linear loop matrices
# --------------------------------------------------------------------------------------------------------------

def controller_matrices(ctrl: DiscreteController):
    """(Ak, Bk, Ck, Dk) of the controller's linear map y -> u (law linear, unsaturated, on): from the contract's
    step, zc = F z + G y, u = H zc + J y, z+ = P zc + Q u + S y."""
    F, G, H, J = ctrl.F, ctrl.G[:, None], ctrl.H[None, :], ctrl.J.reshape(1, 1)
    P, Q, S = ctrl.P, ctrl.Q[:, None], ctrl.S[:, None]
    Dk = H @ G + J
    Ck = H @ F
    Ak = P @ F + Q @ Ck
    Bk = P @ G + S + Q @ Dk
    return Ak, Bk, Ck, Dk


def plant_matrices(plant: DiscretePlant, delay_samples: int = 0):
    """(A, B, C) of the plant as one strictly proper system from [u, F] (u the controller's output) to
    [sensor, tip]: state [x; w_{k-1} (2); delay line (N)], the feedthrough D acting on w_{k-1} (module
    docstring).  Without feedthrough and delay it is (Ad, Bd, C) itself."""
    n, N = plant.nx, int(delay_samples)
    Ad, Bd, C, D = plant.Ad, plant.Bd, plant.C, plant.D
    has_d = bool(np.any(D != 0.0))
    nw = 2 if has_d else 0
    m = n + nw + N
    A = np.zeros((m, m))
    B = np.zeros((m, 2))
    Cm = np.zeros((2, m))
    A[:n, :n] = Ad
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
    """(A, B_F, C_out) of the linear loop (no saturation, law linear) with state [plant; controller], the tip
    force as input and outputs rows tip [m], voltage [V] (the controller's output), sensor [V].  ``gain``
    multiplies the loop at the actuator input (a perturbation; complex for the disk-margin scan)."""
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


# --------------------------------------------------------------------------------------------------------------
# Stability
# --------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PoleReport:
    """A closed-loop pole outside (or on) the unit circle and the open-loop pole nearest to it."""

    pole: complex
    radius: float
    freq_hz: float          # |angle| / (2 pi T)
    nearest: str            # e.g. "truth mode 12 (3297.06 Hz, extensional/other)"
    nearest_freq_hz: float
    sigma: float = 0.0      # ln(radius) / T [1/s]: the growth rate

    def describe(self) -> str:
        return (f"closed-loop pole z = {self.pole.real:.6f}{self.pole.imag:+.6f}j, radius {self.radius:.6f} "
                f"(angle = {self.freq_hz:.1f} Hz, growth rate ln|z|/T = {self.sigma:+.4g} 1/s), "
                f"nearest open-loop pole: {self.nearest}")


@dataclass(frozen=True)
class StabilityCheck:
    controller: str
    plant: str               # "design" / "truth"
    what: str                # what was checked
    stable: bool
    max_radius: float
    unstable: tuple = ()     # PoleReport, worst first

    def verdict(self) -> str:
        if self.stable:
            return f"{self.controller} with the {self.plant} plant: stable ({self.what}; max pole radius {self.max_radius:.6f})"
        worst = self.unstable[0]
        more = f" (+{len(self.unstable) - 1} more poles outside)" if len(self.unstable) > 1 else ""
        return (f"{self.controller} with the {self.plant} plant: UNSTABLE ({self.what}): {worst.describe()}{more}")


def _nearest(lam: complex, plant: DiscretePlant, ctrl: DiscreteController | None):
    cands = []
    for i, p in enumerate(plant.open_loop_poles()):
        cands.append((p, plant.mode_label(i), float(plant.freq_hz[i])))
    if ctrl is not None:
        for p in ctrl.own_poles():
            f = abs(np.angle(p)) / (2 * np.pi * plant.ts_s)
            cands.append((p, f"{ctrl.id}'s own pole (z = {p.real:.4f}{p.imag:+.4f}j, {f:.1f} Hz)", f))
    q = complex(lam.real, abs(lam.imag))
    best = min(cands, key=lambda c: abs(q - complex(c[0].real, abs(c[0].imag))))
    return best[1], best[2]


def _report(lams, plant, ctrl) -> tuple:
    ts = plant.ts_s
    out = []
    for lam in sorted(lams, key=lambda l: -abs(l)):
        if lam.imag < -1e-12 * abs(lam):
            continue
        lab, f = _nearest(lam, plant, ctrl)
        out.append(PoleReport(pole=complex(lam), radius=float(abs(lam)),
                              freq_hz=float(abs(np.angle(lam)) / (2 * np.pi * ts)), nearest=lab, nearest_freq_hz=f,
                              sigma=float(np.log(abs(lam)) / ts)))
    return tuple(out)


def check(plant: DiscretePlant, ctrl: DiscreteController, delay_samples: int = 0) -> StabilityCheck:
    """Stability of ``ctrl`` with ``plant``: the closed loop for a linear law, the linear part for the sign law
    (the controller's own recursion P F and the open-loop plant: the sign law's voltage is a bounded input, so
    the loop's signals stay bounded; whether it pumps energy into the residual modes no linear check decides)."""
    if ctrl.law == LAW_LINEAR:
        lam = np.linalg.eigvals(closed_loop(plant, ctrl, delay_samples)[0])
        what = "closed loop, unsaturated" + (f", {delay_samples}-sample delay" if delay_samples else "")
    else:
        lam = np.concatenate([ctrl.own_poles(), np.concatenate([np.linalg.eigvals(b) for b in plant.blocks_A])])
        what = "sign law: linear parts only (controller's own recursion P F and the open-loop plant)"
    rad = np.abs(lam)
    bad = lam[rad >= 1.0]
    return StabilityCheck(controller=ctrl.id, plant=plant.name, what=what, stable=bool(bad.size == 0),
                          max_radius=float(rad.max()), unstable=_report(bad, plant, ctrl) if bad.size else ())


def is_stable(plant: DiscretePlant, ctrl: DiscreteController, delay_samples: int = 0, gain: complex = 1.0) -> bool:
    """Whether the linear loop (``gain`` at the actuator input) has every pole strictly inside the unit circle."""
    return bool(np.max(np.abs(np.linalg.eigvals(closed_loop(plant, ctrl, delay_samples, gain)[0]))) < 1.0)


# --------------------------------------------------------------------------------------------------------------
# Frequency responses and margins
# --------------------------------------------------------------------------------------------------------------

def plant_fr(plant: DiscretePlant, delay_samples: int = 0):
    """theta -> P(e^{j theta}) [V/V], the plant from the controller's output to the sensor (theta = w T): per
    mode its 2x2 block in closed form, the feedthrough on the held input (z^-1 D) and the delay z^-N.

    The sum over the modes is an einsum: numpy's complex ``@`` runs through OpenBLAS at about 15 ms for a
    384 x 14 product on this class of machine, a thousand times the einsum."""
    A, B = plant.blocks_A, plant.blocks_B
    c1, c2 = plant.C[0, 0::2], plant.C[0, 1::2]
    a11, a12, a21, a22 = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
    b1, b2 = B[:, 0, 0], B[:, 1, 0]
    d = float(plant.D[0, 0])
    N = int(delay_samples)

    def P(theta):
        z = np.exp(1j * np.asarray(theta, dtype=float))
        zc = z[:, None]
        det = (zc - a11) * (zc - a22) - a12 * a21
        num = c1 * ((zc - a22) * b1 + a12 * b2) + c2 * (a21 * b1 + (zc - a11) * b2)
        out = np.einsum("ij->i", num / det) + d / z
        return out * z ** (-N) if N else out

    return P


def controller_fr(ctrl: DiscreteController):
    """theta -> K(e^{j theta}) [V/V] of the controller's linear map y -> u (:func:`controller_matrices`).

    Through its balanced complex Schur form Ak = U T U^H: K = (Ck U)(zI - T)^-1 (U^H Bk) + Dk by back
    substitution vectorised over the frequencies.  Backward stable like a solve per point (these controllers'
    eigenvector matrices have condition numbers up to 1e10, so partial fractions are not), at n^2/2 array
    operations; balancing first (a permuted diagonal similarity, exact in binary) keeps the small entries of
    states that mix modal coordinates and volts over many decades."""
    import scipy.linalg as sla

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
        out = np.full(z.shape, d, dtype=complex)
        x = [None] * n
        for i in range(n - 1, -1, -1):
            acc = np.full(z.shape, b[i], dtype=complex)
            for j in range(i + 1, n):
                if T[i, j] != 0.0:
                    acc += T[i, j] * x[j]
            x[i] = acc / (z - T[i, i])
            out += c[i] * x[i]
        return out

    return K


class _Response:
    """The plant's and the controller's responses of one loop (:func:`plant_fr`, :func:`controller_fr`)."""

    def __init__(self, plant: DiscretePlant, ctrl: DiscreteController | None, delay_samples: int = 0):
        self.plant = plant_fr(plant, delay_samples)
        if ctrl is not None:
            self.controller = controller_fr(ctrl)

    def loop(self, theta) -> np.ndarray:
        return -self.controller(theta) * self.plant(theta)


def plant_response(plant: DiscretePlant, theta: np.ndarray, delay_samples: int = 0) -> np.ndarray:
    """P(e^{j theta}) from the controller's output u to the sensor [V/V], theta = w T in (0, pi]: per mode its
    2x2 block in closed form, the feedthrough on the held input (z^-1 D) and the delay z^-N."""
    return _Response(plant, None, delay_samples).plant(np.atleast_1d(theta))


def controller_response(ctrl: DiscreteController, theta: np.ndarray) -> np.ndarray:
    """K(e^{j theta}) of the controller's linear map y -> u [V/V]."""
    Ak, Bk, Ck, Dk = controller_matrices(ctrl)
    z = np.exp(1j * np.atleast_1d(np.asarray(theta, dtype=float)))
    n = Ak.shape[0]
    if n == 0:
        return np.full(z.shape, Dk[0, 0], dtype=complex)
    M = z[:, None, None] * np.eye(n)[None] - Ak[None]
    X = np.linalg.solve(M, np.broadcast_to(Bk.astype(complex), (z.size, n, 1)))
    return (Ck[None] @ X)[:, 0, 0] + Dk[0, 0]


def loop_response(plant: DiscretePlant, ctrl: DiscreteController, theta, delay_samples: int = 0) -> np.ndarray:
    """L(e^{j theta}) = -K P, the return ratio at the actuator input (module docstring)."""
    return _Response(plant, ctrl, delay_samples).loop(np.atleast_1d(theta))


def grid(plant: DiscretePlant, ctrls) -> np.ndarray:
    """theta in (0, pi] for the loops of ``plant`` with the controllers ``ctrls``: 0 Hz (as theta = 1e-9), a
    uniform grid, and points over +-8 half-power bandwidths of every lightly damped pole of the plant and of the
    controllers (a 0.1 %-damped mode's peak is 2e-3 of its frequency wide).  0 Hz is there because a loop whose
    |S - T| grows towards DC (low-frequency gain against the static coupling) has its peak below the uniform
    grid's first point."""
    pts = [np.array([1e-9]), np.linspace(math.pi / _GRID_POINTS, math.pi, _GRID_POINTS)]
    poles = list(plant.open_loop_poles())
    for c in ctrls:
        Ak = controller_matrices(c)[0]
        if Ak.size:
            poles += list(np.linalg.eigvals(Ak))
    span = np.linspace(-8.0, 8.0, _RESONANCE_POINTS)
    for p in poles:
        r, th = abs(p), abs(np.angle(p))
        if r < 0.5 or th <= 0.0:
            continue
        pts.append(th + max(-math.log(r), 1e-7) * span)     # half-power half-width in theta ~ -ln r
    g = np.concatenate(pts)
    return np.unique(g[(g > 0.0) & (g <= math.pi)])


@dataclass(frozen=True)
class LoopMargins:
    """Margins at the actuator input (module docstring).  Frequencies in Hz; the delay margin in samples."""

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
        a = self.disk_alpha
        if a >= 2.0:
            return (0.0, math.inf)
        return ((2.0 - a) / (2.0 + a), (2.0 + a) / (2.0 - a))

    def as_dict(self) -> dict:
        def f(x):
            return None if x is None or not math.isfinite(x) else float(x)

        return {"stable": self.stable, "disk_alpha": f(self.disk_alpha), "disk_freq_hz": f(self.disk_freq_hz),
                "disk_phase_deg": f(self.disk_phase_deg), "disk_gain_interval": [f(v) for v in self.disk_gain_interval],
                "gain_interval": [f(v) for v in self.gain_interval], "gain_freq_hz": [f(v) for v in self.gain_freq_hz],
                "delay_margin_samples": f(self.delay_margin_samples), "delay_freq_hz": f(self.delay_freq_hz),
                "delay_samples": self.delay_samples, "max_radius": f(self.max_radius)}


def _refine_max(fun, theta, values, top: int = 8, iters: int = 30):
    """The largest maximum of ``fun`` near the ``top`` largest local maxima on the grid: a golden-section search on
    all of them at once (``fun`` takes an array), between each maximum's grid neighbours."""
    v = np.asarray(values)
    local = np.flatnonzero(np.r_[True, v[1:-1] >= np.maximum(v[:-2], v[2:]), True])
    i = local[np.argsort(v[local])[::-1][:top]]
    lo = theta[np.maximum(i - 1, 0)].astype(float)
    hi = theta[np.minimum(i + 1, theta.size - 1)].astype(float)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = fun(a), fun(b)
    for _ in range(iters):
        left = fa > fb                      # the maximum is in [lo, b]
        hi = np.where(left, b, hi)
        lo = np.where(left, lo, a)
        b_new = np.where(left, a, lo + g * (hi - lo))
        a_new = np.where(left, hi - g * (hi - lo), b)
        fb_new = np.where(left, fa, np.nan)
        fa_new = np.where(left, np.nan, fb)
        need_a, need_b = np.isnan(fa_new), np.isnan(fb_new)
        ev = fun(np.where(need_a, a_new, b_new))
        fa = np.where(need_a, ev, fa_new)
        fb = np.where(need_b, ev, fb_new)
        a, b = a_new, b_new
    t = np.concatenate([theta[i], a, b])
    v = np.concatenate([values[i], fa, fb])
    k = int(np.argmax(v))
    return float(t[k]), float(v[k])


def _roots(fun, theta, values, iters: int = 40):
    """Every sign change of ``values`` on ``theta``, refined by bisection on ``fun`` (all brackets at once;
    40 halvings take a grid step of 5e-4 rad below 1e-15)."""
    s = np.sign(values)
    i = np.flatnonzero(s[:-1] * s[1:] < 0)
    if i.size == 0:
        return np.zeros(0)
    lo, hi = theta[i].astype(float), theta[i + 1].astype(float)
    flo = values[i]
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        fm = fun(mid)
        same = np.sign(fm) == np.sign(flo)
        lo = np.where(same, mid, lo)
        flo = np.where(same, fm, flo)
        hi = np.where(same, hi, mid)
    return 0.5 * (lo + hi)


def loop_margins(plant: DiscretePlant, ctrl: DiscreteController, delay_samples: int = 0) -> LoopMargins:
    """Disk margin, gain interval and delay margin of ``ctrl`` with ``plant`` broken at the actuator input
    (module docstring), with ``delay_samples`` of computation delay in the loop."""
    if ctrl.law != LAW_LINEAR:
        raise ValueError(f"{ctrl.id}: margins are defined for a linear law only (the sign law is not linear)")
    hz = 1.0 / (2.0 * math.pi * plant.ts_s)
    lam = np.linalg.eigvals(closed_loop(plant, ctrl, delay_samples)[0])
    rmax = float(np.max(np.abs(lam)))
    if not rmax < 1.0:
        return LoopMargins(ctrl.id, plant.name, int(delay_samples), False, 0.0, math.nan, (1.0, 1.0),
                           (math.nan, math.nan), 0.0, math.nan, 0.0, rmax)

    resp = _Response(plant, ctrl, delay_samples)

    def L(t):
        return resp.loop(np.atleast_1d(t))

    th = grid(plant, [ctrl])
    Lg = L(th)

    # disk margin: alpha = 2 / max |S - T| = 2 / max |(1 - L) / (1 + L)|
    def st(t):
        v = L(t)
        return np.abs((1.0 - v) / (1.0 + v))

    t_dm, peak = _refine_max(st, th, np.abs((1.0 - Lg) / (1.0 + Lg)))
    alpha = 2.0 / peak

    # gain interval: real-axis crossings (Im L = 0), plus theta -> 0 and theta = pi
    tc = np.concatenate([_roots(lambda t: L(t).imag, th, Lg.imag), [1e-9, math.pi]])
    Lc = L(tc).real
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
    tg = _roots(lambda t: np.abs(L(t)) - 1.0, th, np.abs(Lg) - 1.0)
    if tg.size:
        lag = (np.angle(L(tg)) - math.pi) % (2.0 * math.pi)
        d = lag / tg
        k = int(np.argmin(d))
        dmin, d_t = float(d[k]), float(tg[k])
    return LoopMargins(ctrl.id, plant.name, int(delay_samples), True, float(alpha), t_dm * hz, (lo, hi),
                       (lo_t * hz, hi_t * hz), float(dmin), d_t * hz,
                       float(math.degrees(2.0 * math.atan(alpha / 2.0))), rmax)


# --------------------------------------------------------------------------------------------------------------
# The gate
# --------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class GateSpec:
    """What a linear controller must meet on the truth plant to ship (issue 7's defaults)."""

    min_disk_alpha: float = GATE_MIN_DISK_ALPHA
    min_delay_samples: float = GATE_MIN_DELAY_SAMPLES
    damping: tuple = GATE_DAMPING


@dataclass(frozen=True)
class GateResult:
    controller: str
    passed: bool
    margins: LoopMargins | None          # at the case's residual damping (None for the sign law)
    damping_sweep: tuple = ()            # ((zeta, stable, max_radius), ...)
    failures: tuple = ()                 # one sentence per failed requirement
    spec: GateSpec = field(default_factory=GateSpec)

    def summary(self) -> str:
        if self.margins is None:
            return f"{self.controller}: sign law, linear parts checked only"
        m = self.margins
        if not m.stable:
            return f"{self.controller}: UNSTABLE with the truth plant"
        return (f"{self.controller}: disk alpha {m.disk_alpha:.3f} ({m.disk_gain_interval[0]:.3f}..."
                f"{m.disk_gain_interval[1]:.3f}, +-{m.disk_phase_deg:.1f} deg) at {m.disk_freq_hz:.1f} Hz, gain "
                f"interval {m.gain_interval[0]:.3f}...{m.gain_interval[1]:.3g}, delay margin "
                f"{m.delay_margin_samples:.2f} samples at {m.delay_freq_hz:.1f} Hz, stable for residual damping "
                f"{min(z for z, _, _ in self.damping_sweep):g}...{max(z for z, _, _ in self.damping_sweep):g}: "
                f"{'yes' if all(s for _, s, _ in self.damping_sweep) else 'NO'}")


def gate(truth_at, ctrl: DiscreteController, case_damping: float, spec: GateSpec = GateSpec(),
         delay_samples: int = 0) -> GateResult:
    """Judge ``ctrl`` against ``spec``.  ``truth_at(zeta)`` returns the truth plant with residual damping zeta
    (the design modes keep theirs).  The sign law (CAVF) passes on its linear parts' stability alone."""
    if ctrl.law != LAW_LINEAR:
        chk = check(truth_at(case_damping), ctrl)
        fails = () if chk.stable else (f"its linear parts are unstable: {chk.unstable[0].describe()}",)
        return GateResult(ctrl.id, chk.stable, None, ((case_damping, chk.stable, chk.max_radius),), fails, spec)
    m = loop_margins(truth_at(case_damping), ctrl, delay_samples)
    fails = []
    if not m.stable:
        chk = check(truth_at(case_damping), ctrl, delay_samples)
        fails.append(f"unstable with the truth plant at residual damping {case_damping:g}: {chk.unstable[0].describe()}")
    else:
        if m.disk_alpha < spec.min_disk_alpha:
            fails.append(f"disk margin alpha = {m.disk_alpha:.3f} < {spec.min_disk_alpha:g} (short by "
                         f"{spec.min_disk_alpha - m.disk_alpha:.3f}) at {m.disk_freq_hz:.1f} Hz")
        if m.delay_margin_samples < spec.min_delay_samples:
            fails.append(f"delay margin {m.delay_margin_samples:.2f} samples < {spec.min_delay_samples:g} (short by "
                         f"{spec.min_delay_samples - m.delay_margin_samples:.2f}) at the gain crossover "
                         f"{m.delay_freq_hz:.1f} Hz")
    sweep = []
    for z in spec.damping:
        A = closed_loop(truth_at(z), ctrl, delay_samples)[0]
        r = float(np.max(np.abs(np.linalg.eigvals(A))))
        sweep.append((float(z), r < 1.0, r))
    bad = [(z, r) for z, s, r in sweep if not s]
    if bad:
        fails.append("unstable at residual damping " + ", ".join(f"{z:g} (pole radius {r:.6f})" for z, r in bad))
    return GateResult(ctrl.id, not fails, m, tuple(sweep), tuple(fails), spec)
