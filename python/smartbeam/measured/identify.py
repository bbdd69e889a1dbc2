"""Modal identification of measured FRFs: poles by LSCF (``sdypy-ema``), a stabilisation diagram, residues and
residual terms by least squares on the rational form, refined by nonlinear least squares.

Each channel c of an :class:`~smartbeam.measured.frf.FRF` is fitted in the band by (s = j 2 pi f)::

    H_c(s) = sum_i (a_ci + b_ci s) / (s^2 + 2 zeta_i omega_i s + omega_i^2) + D_c
             + R_c (w_R^2 / (s^2 + w_R^2) - 1) + L_c / s

* ``a_ci`` is the modal constant of mode i [channel unit * (rad/s)^2]: the model's c_i (-b_i) for phi_s/phi_a and
  t_i f_i for w_tip/F (:mod:`smartbeam.model.modal`'s signs).  ``b_ci`` is the quadrature part a real, proportionally
  damped beam does not have: it takes up the phase of the sensor's high-pass, a delay, an amplifier.
* ``D_c`` is the residual (feedthrough) of the modes above the band, the model's static correction
  (:func:`smartbeam.model.statics.static_correction`); ``R_c`` an undamped pseudo-mode above the band (w_R fitted, shared
  by the channels, zero at s = 0) their dynamics across it: a mode just above the band is far from a constant
  plus s^2 there (the paper beam's fifth mode at 594 Hz is 1.3 times a 450 Hz band's top); ``L_c / s`` the
  low-frequency residual of a high-pass (a charge amplifier's s/(s + w_h) adds -w_h/s times the response).

The poles are LSCF's (Verboven 2002; sdypy-ema ``Model.get_poles('lscf')``), on a uniform grid (a non-uniform
measurement is interpolated for LSCF only), picked from the stabilisation diagram: a pole is *stable* at order n
when order n - 2 has one within ``F_TOL`` in frequency and ``Z_TOL`` in damping, and a mode is a cluster of
stable poles present in at least ``MIN_SHARE`` of the orders.  The residues of LSCF's poles by linear least
squares are the LSFD estimate; the refinement then fits the poles too, by variable projection (the linear
parameters eliminated, scipy ``least_squares`` on the poles), every line weighted by 1/|H| (relative error: the
noise of an H1 estimate scales with |H|).  ``Identification.fit`` gives the misfit of both, so that the refinement
is shown to pay its way.  Uncertainties are the Jacobian's (Golub & Pereyra: the projected Jacobian gives the
poles' covariance), scaled by the misfit.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .frf import FRF, MeasurementError, MeasurementWarning

F_TOL = 0.01
Z_TOL = 0.10
MIN_SHARE = 0.3
MAX_DAMPING = 0.2
ORDER_HIGH = 24  # LSCF's orders 2..2*ORDER_HIGH (n/2 modes at order n): four modes and their residuals need ~12


@dataclass(frozen=True)
class Mode:
    """One identified mode: frequency [Hz], damping ratio [-], their standard deviations, and per channel the
    modal constant ``a`` and quadrature ``b`` (module docstring) with the standard deviation of ``a``."""

    frequency_hz: float
    damping: float
    sigma_frequency_hz: float
    sigma_damping: float
    a: dict
    b: dict
    sigma_a: dict


@dataclass(frozen=True)
class Identification:
    """The identified modes (ascending), the residual terms per channel (``residuals[c] = {"D", "sigma_D", "R", "f_R_hz", "L"}``), the
    stabilisation diagram (``stabilisation``: rows of order, frequency [Hz], damping, stable flag), the fit's
    figures, and the band [Hz]."""

    modes: tuple
    residuals: dict
    stabilisation: np.ndarray
    fit: dict
    band: tuple
    channels: tuple

    def response(self, channel: str, f_hz) -> np.ndarray:
        """The identified rational form of ``channel`` at ``f_hz``."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        h = np.zeros(s.shape, complex)
        for m in self.modes:
            w = 2 * np.pi * m.frequency_hz
            h += (m.a[channel] + m.b[channel] * s) / (s * s + 2 * m.damping * w * s + w * w)
        r = self.residuals[channel]
        wr = 2 * np.pi * r["f_R_hz"]
        return h + r["D"] + r["R"] * (wr * wr / (s * s + wr * wr) - 1.0) + r["L"] / s

    def static(self, channel: str) -> float:
        """The identified static gain: the modes' a/omega^2 and the feedthrough D (the high-pass's L excluded)."""
        return float(sum(m.a[channel] / (2 * np.pi * m.frequency_hz) ** 2 for m in self.modes)
                     + self.residuals[channel]["D"])


def _uniform(frf: FRF):
    f = frf.f_hz
    df = np.diff(f)
    if np.ptp(df) <= 1e-6 * np.mean(df):
        return f, np.vstack([frf.channels[c] for c in frf.channels])
    fu = np.linspace(f[0], f[-1], f.size)
    rows = [np.interp(fu, f, h.real) + 1j * np.interp(fu, f, h.imag) for h in frf.channels.values()]
    return fu, np.vstack(rows)


def lscf_poles(frf: FRF, order_high: int = ORDER_HIGH) -> list:
    """LSCF's poles [rad/s, complex] at each order 2, 4, .., 2 * order_high (sdypy-ema), each channel scaled to
    unit median magnitude so that no channel's unit dominates."""
    f, H = _uniform(frf)
    H = H / np.median(np.abs(H), axis=1, keepdims=True)
    with warnings.catch_warnings():
        # sdypy-ema's own log/sqrt warnings on the poles it rejects, and tqdm's at import: not the user's.
        warnings.simplefilter("ignore")
        from sdypy.EMA import Model

        m = Model(frf=H, freq=f, lower=float(f[0]), upper=float(f[-1]), pol_order_high=order_high,
                  frf_form="receptance")
        m.get_poles(method="lscf", show_progress=False)
    return [np.asarray(p) for p in m.all_poles]


def stabilisation(all_poles: list, band: tuple) -> np.ndarray:
    """Rows (order, f [Hz], zeta, stable) of the physical poles (upper half-plane, 0 < zeta < MAX_DAMPING, in the
    band) at each order; stable as in the module docstring."""
    rows, prev = [], None
    for k, p in enumerate(all_poles):
        order = 2 * (k + 1)
        p = p[np.isfinite(p) & (p.imag > 0)]
        f = np.abs(p) / (2 * np.pi)
        z = -p.real / np.abs(p)
        ok = (z > 0) & (z < MAX_DAMPING) & (f >= band[0]) & (f <= band[1])
        f, z = f[ok], z[ok]
        for fi, zi in zip(f, z):
            st = False
            if prev is not None and prev[0].size:
                j = int(np.argmin(np.abs(prev[0] - fi)))
                st = abs(prev[0][j] - fi) < F_TOL * fi and abs(prev[1][j] - zi) < Z_TOL * zi
            rows.append((order, fi, zi, 1.0 if st else 0.0))
        prev = (f, z)
    return np.array(rows, dtype=float).reshape(-1, 4)


def pick_modes(stab: np.ndarray, n_orders: int) -> list:
    """(f [Hz], zeta) of each mode: a cluster of stable poles within F_TOL in at least MIN_SHARE of the orders,
    taken at its highest order."""
    st = stab[stab[:, 3] > 0]
    if st.size == 0:
        return []
    st = st[np.argsort(st[:, 1])]
    groups, cur = [], [st[0]]
    for row in st[1:]:
        if row[1] - cur[-1][1] < 0.5 * F_TOL * row[1]:
            cur.append(row)
        else:
            groups.append(np.array(cur))
            cur = [row]
    groups.append(np.array(cur))
    out = []
    for g in groups:
        if np.unique(g[:, 0]).size >= max(3, MIN_SHARE * n_orders):
            top = g[g[:, 0] == g[:, 0].max()]
            out.append((float(np.median(top[:, 1])), float(np.median(top[:, 2]))))
    return out


def _basis(s, w, z, wr):
    """Columns of one channel's design matrix: (1, s)/den_i per mode, then 1, the upper pseudo-mode
    1/(s^2 + wr^2) - 1/wr^2 (zero at s = 0: D stays the static residual), 1/s."""
    cols = []
    for wi, zi in zip(w, z):
        den = s * s + 2 * zi * wi * s + wi * wi
        cols += [1.0 / den, s / den]
    cols += [np.ones_like(s), wr * wr / (s * s + wr * wr) - 1.0, 1.0 / s]
    return np.column_stack(cols)


def _linear(frf: FRF, w, z, wr, want_cov=False):
    """The residual vector (weighted, re and im stacked) of the linear least squares at poles (w, z), and the
    linear parameters (per channel) with their covariance (unit weights; scaled by the caller)."""
    s = 2j * np.pi * frf.f_hz
    res, params = [], {}
    for c, h in frf.channels.items():
        wt = 1.0 / np.abs(h)
        A = _basis(s, w, z, wr) * wt[:, None]
        Ar = np.vstack([A.real, A.imag])
        y = np.concatenate([(h * wt).real, (h * wt).imag])
        scale = np.linalg.norm(Ar, axis=0)
        scale[scale == 0] = 1.0
        x, *_ = np.linalg.lstsq(Ar / scale, y, rcond=None)
        r = Ar / scale @ x - y
        x = x / scale
        cov = None
        if want_cov:
            An = Ar / scale
            cov = np.linalg.pinv(An.T @ An) / np.outer(scale, scale)
        params[c] = (x, cov)
        res.append(r)
    return np.concatenate(res), params


def identify(frf: FRF, order_high: int = ORDER_HIGH, refine: bool = True) -> Identification:
    """Identify the modes of ``frf`` in its band (module docstring).

    Raises MeasurementError when no mode stabilises; warns when a channel is dominated by its residual terms."""
    band = (float(frf.f_hz[0]), float(frf.f_hz[-1]))
    poles = lscf_poles(frf, order_high)
    stab = stabilisation(poles, band)
    picked = pick_modes(stab, len(poles))
    if not picked:
        raise MeasurementError(f"{frf.source}: no mode stabilises in the band {band[0]:g}-{band[1]:g} Hz "
                               "(the stabilisation diagram has no stable cluster): is there a resonance in it?")
    w0 = np.array([2 * np.pi * f for f, _ in picked])
    z0 = np.array([z for _, z in picked])
    wr0 = 2 * np.pi * band[1] * 1.5
    r0, _ = _linear(frf, w0, z0, wr0)
    m = r0.size
    n_lin = sum(2 * w0.size + 3 for _ in frf.channels)
    rms_lsfd = float(np.sqrt(np.mean(r0 ** 2) * 2))
    fit = {"method": "LSCF poles (sdypy-ema) + LSFD residues", "source": frf.source, "lines": int(frf.n_lines),
           "channels": list(frf.channels), "rms_relative_misfit_lsfd": rms_lsfd}

    k = w0.size

    def fun(x):
        return _linear(frf, np.exp(x[:k]), x[k:2 * k], np.exp(x[-1]))[0]

    x0 = np.concatenate([np.log(w0), z0, [np.log(wr0)]])
    if refine:
        lo = np.concatenate([np.log(w0) - 0.05, np.zeros_like(z0), [np.log(2 * np.pi * band[1] * 1.05)]])
        hi = np.concatenate([np.log(w0) + 0.05, np.full_like(z0, MAX_DAMPING), [np.log(2 * np.pi * band[1] * 20)]])
        sol = least_squares(fun, np.clip(x0, lo + 1e-12, hi - 1e-12), bounds=(lo, hi), x_scale="jac",
                            method="trf", xtol=1e-12, ftol=1e-12)
        x, J = sol.x, np.asarray(sol.jac)  # dense: no jac_sparsity given (scipy-stubs types it as possibly sparse)
        fit["method"] = "LSCF poles (sdypy-ema) + LSFD residues, poles refined by variable projection (scipy)"
    else:
        x = x0
        eps = 1e-7
        J = np.column_stack([(fun(x0 + eps * e) - r0) / eps for e in np.eye(x0.size)])
    r, lin = _linear(frf, np.exp(x[:k]), x[k:2 * k], np.exp(x[-1]), want_cov=True)
    dof = max(m - n_lin - x.size, 1)
    s2 = float(r @ r) / dof
    fit["rms_relative_misfit"] = float(np.sqrt(np.mean(r ** 2) * 2))
    fit["noise_estimate_relative"] = float(np.sqrt(2 * s2))
    cov_nl = np.linalg.pinv(J.T @ J) * s2
    w, z, wr = np.exp(x[:k]), x[k:2 * k], float(np.exp(x[-1]))
    order = np.argsort(w)
    modes = []
    for i in order:
        a = {c: float(lin[c][0][2 * i]) for c in frf.channels}
        b = {c: float(lin[c][0][2 * i + 1]) for c in frf.channels}
        sa = {c: float(np.sqrt(max(lin[c][1][2 * i, 2 * i] * s2, 0.0))) for c in frf.channels}
        modes.append(Mode(frequency_hz=float(w[i] / (2 * np.pi)), damping=float(z[i]),
                          sigma_frequency_hz=float(np.sqrt(max(cov_nl[i, i], 0.0)) * w[i] / (2 * np.pi)),
                          sigma_damping=float(np.sqrt(max(cov_nl[k + i, k + i], 0.0))), a=a, b=b, sigma_a=sa))
    residuals = {}
    for c in frf.channels:
        p, cv = lin[c]
        n = 2 * k
        residuals[c] = {"D": float(p[n]), "R": float(p[n + 1]), "f_R_hz": wr / (2 * np.pi), "L": float(p[n + 2]),
                        "sigma_D": float(np.sqrt(max(cv[n, n] * s2, 0.0)))}
    if len(modes) == 1:
        warnings.warn(MeasurementWarning(f"{frf.source}: one mode only in {band[0]:g}-{band[1]:g} Hz: the update "
                                         "fits by one frequency, its modal constants and the feedthroughs, and "
                                         "holds what they cannot determine (the notes say which)"), stacklevel=2)
    return Identification(modes=tuple(modes), residuals=residuals, stabilisation=stab, fit=fit, band=band,
                          channels=tuple(frf.channels))
