"""The rig's truth plant: the FE modes up to a high cut-off, their static residual, and the rig's electronics
(actuator amplifier, sensor DC block, anti-alias filter), sampled by one exact zero-order hold.

The ``[rig]`` table of a case (all optional; the built-in case writes the defaults out)::

    [rig]
    amplifier_gain = 1.0        # V/V of the actuator amplifier (DAC volts -> patch volts)
    amplifier_hz = 2000.0       # first-order low-pass corner of the amplifier into the patch capacitance; 0: ideal
    highpass_hz = 0.5           # first-order DC-blocking high-pass of the sensor's charge amplifier / follower; 0: none
    antialias_hz = 2000.0       # 2nd-order Butterworth anti-alias low-pass before the ADC; 0: none
    truth_modes_hz = 50000.0    # every FE mode up to this frequency is in the truth plant (>= 5x Nyquist)
    adc_bits = 12               # converters of the rig (the report's quantisation figures); 0: ideal
    dac_bits = 12

The continuous augmented system (SI units; one sign convention, the modal one of smartbeam.model.statespace)::

    amplifier     a' = w_a (g u - a),                      phi_a = a     (w_a = 0: phi_a = g u)
    modes         eta_i'' + 2 z_i w_i eta_i' + w_i^2 eta_i = -b_i phi_a + f_i F
    raw sensor    r = sum c_i eta_i + D_sa phi_a + D_sF F     (D: the static residual of the modes above the cut-off)
    high-pass     h' = w_h (r - h),                        p = r - h     (= s/(s + w_h) r; w_h = 0: p = r)
    anti-alias    y'' + sqrt(2) w_f y' + w_f^2 y = w_f^2 p,  sensor sample = y   (w_f = 0: y = p)
    tip           w_tip = sum t_i eta_i + D_ta phi_a + D_tF F

u [V] is the controller's (DAC's) output, F [N] the tip force.  With the amplifier and the anti-alias filter
the sensor path is strictly proper: the static residual reaches the sample only through the filters' states,
so the sampled sensor has no feedthrough at all and the question where D acts (module smartbeam.discrete.plants)
does not arise for it.  The tip keeps D_tF F, which (as in smartbeam.discrete.plants) acts on the force held over
the previous interval.

Block form.  The augmented A is a cascade (amplifier -> modes in parallel -> high-pass -> anti-alias): block
triangular, its eigenvalues those of the blocks.  In the basis of its real invariant subspaces, each normalised
so that a block's own coordinates are the identity (:func:`cascade_basis`), A is block diagonal with every
block exactly its own continuous 2x2 (a mode's [eta, eta'], the anti-alias [y, y'], the amplifier and
high-pass states paired as one diagonal 2x2); the other subsystems' states become slaves folded into B and C.
The exact ZOH of each block is the exact ZOH of the whole (ZOH commutes with a similarity), so the plant is a
:class:`~smartbeam.discrete.contract.DiscretePlant` of 2x2 blocks and every existing check (smartbeam.analysis) and the
firmware's block plant take it unchanged.  ``tests/test_rig.py`` checks it against ``expm`` of the whole
augmented system.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..control.lti import zoh
from ..errors import CaseError
from ..model.case import Case
from ..model.modal import ModalModel
from .contract import DiscretePlant
from .plants import truth_model

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class Rig:
    """The rig's electronics (the ``[rig]`` table; module docstring).  Frequencies [Hz], 0 = absent."""

    amplifier_gain: float = 1.0
    amplifier_hz: float = 2000.0
    highpass_hz: float = 0.5
    antialias_hz: float = 2000.0
    truth_modes_hz: float = 50_000.0
    adc_bits: int = 12
    dac_bits: int = 12

    @classmethod
    def ideal(cls, truth_modes_hz: float = 50_000.0) -> "Rig":
        """No electronics: the truth plant of the modes and the static residual alone."""
        return cls(amplifier_hz=0.0, highpass_hz=0.0, antialias_hz=0.0, truth_modes_hz=truth_modes_hz,
                   adc_bits=0, dac_bits=0)


_RIG_FIELDS = {"amplifier_gain", "amplifier_hz", "highpass_hz", "antialias_hz", "truth_modes_hz", "adc_bits",
               "dac_bits"}


def rig_config(case: Case) -> Rig:
    """The validated ``[rig]`` table of ``case`` (defaults for absent fields); CaseError names a bad field."""
    raw = case.extra.get("rig", {})
    if not isinstance(raw, dict):
        raise CaseError("rig", raw, "must be a table ([rig])")
    for k in raw:
        if k not in _RIG_FIELDS:
            raise CaseError(f"rig.{k}", raw[k], f"unknown field; known: {', '.join(sorted(_RIG_FIELDS))}")
    d = Rig()
    vals: dict[str, Any] = {}  # float or int by field: the two loops below check and convert each one
    for k in ("amplifier_gain", "amplifier_hz", "highpass_hz", "antialias_hz", "truth_modes_hz"):
        v = raw.get(k, getattr(d, k))
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CaseError(f"rig.{k}", v, "must be a finite number")
        vals[k] = float(v)
    if not 0.01 <= vals["amplifier_gain"] <= 1e4:
        raise CaseError("rig.amplifier_gain", vals["amplifier_gain"], "must lie in [0.01, 1e4] V/V")
    for k, hi in (("amplifier_hz", 1e7), ("highpass_hz", 1e3), ("antialias_hz", 1e7)):
        if vals[k] != 0.0 and not 1e-3 <= vals[k] <= hi:
            raise CaseError(f"rig.{k}", vals[k], f"must be 0 (absent) or lie in [1e-3, {hi:g}] Hz")
    if not 1.0 <= vals["truth_modes_hz"] <= 1e7:
        raise CaseError("rig.truth_modes_hz", vals["truth_modes_hz"], "must lie in [1, 1e7] Hz")
    for k in ("adc_bits", "dac_bits"):
        v = raw.get(k, getattr(d, k))
        if isinstance(v, bool) or not isinstance(v, int) or not (v == 0 or 2 <= v <= 24):
            raise CaseError(f"rig.{k}", v, "must be 0 (ideal) or a whole number of bits in [2, 24]")
        vals[k] = int(v)
    return Rig(**vals)


# --------------------------------------------------------------------------------------------------------------
# The continuous augmented system
# --------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Augmented:
    """The continuous augmented system x' = A x + B [u, F], [y_sensor, w_tip] = C x + D [u, F].

    ``blocks``: per subsystem (kind, label, index array into x, design mode index or -1), in the state order
    [amplifier?, mode 1 (eta, eta'), ..., mode n, high-pass?, anti-alias (y, y')?]."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    blocks: tuple


def augmented(mm: ModalModel, D_static: np.ndarray, rig: Rig, design_index=None) -> Augmented:
    """The continuous augmented system of the modal model ``mm`` with its static residual ``D_static`` (2x2,
    rows sensor, tip; columns phi_a, F) and the electronics of ``rig`` (module docstring)."""
    n = mm.n_modes
    wa = 2.0 * math.pi * rig.amplifier_hz
    wh = 2.0 * math.pi * rig.highpass_hz
    wf = 2.0 * math.pi * rig.antialias_hz
    g = float(rig.amplifier_gain)
    di = np.arange(n) if design_index is None else np.asarray(design_index, dtype=int)
    blocks = []
    i = 0
    ia = None
    if wa > 0:
        ia = i
        blocks.append(("amplifier", f"amplifier ({rig.amplifier_hz:g} Hz low-pass)", np.array([i]), -1))
        i += 1
    im = i + 2 * np.arange(n)
    for k in range(n):
        blocks.append((mm.kinds[k], f"mode {k + 1}", np.array([im[k], im[k] + 1]), int(di[k])))
    i += 2 * n
    ih = None
    if wh > 0:
        ih = i
        blocks.append(("highpass", f"sensor high-pass ({rig.highpass_hz:g} Hz)", np.array([i]), -1))
        i += 1
    iff = None
    if wf > 0:
        iff = i
        blocks.append(("antialias", f"anti-alias filter ({rig.antialias_hz:g} Hz Butterworth)",
                       np.array([i, i + 1]), -1))
        i += 2
    N = i
    A = np.zeros((N, N))
    B = np.zeros((N, 2))
    # phi_a = pa_x @ x + pa_u * u
    pa_x = np.zeros(N)
    pa_u = 0.0
    if ia is not None:
        A[ia, ia] = -wa
        B[ia, 0] = wa * g
        pa_x[ia] = 1.0
    else:
        pa_u = g
    for k in range(n):
        e, ed = im[k], im[k] + 1
        A[e, ed] = 1.0
        A[ed, e] = -mm.omega[k] ** 2
        A[ed, ed] = -2.0 * mm.zeta[k] * mm.omega[k]
        A[ed] += -mm.b_act[k] * pa_x
        B[ed, 0] += -mm.b_act[k] * pa_u
        B[ed, 1] += mm.f_tip[k]
    # raw sensor r = r_x x + r_u u + r_F F; tip likewise
    r_x = np.zeros(N)
    r_x[im] = mm.c_sens
    r_x += D_static[0, 0] * pa_x
    r_u, r_F = D_static[0, 0] * pa_u, D_static[0, 1]
    t_x = np.zeros(N)
    t_x[im] = mm.t_tip
    t_x += D_static[1, 0] * pa_x
    t_u, t_F = D_static[1, 0] * pa_u, D_static[1, 1]
    # p = r - h
    p_x, p_u, p_F = r_x.copy(), r_u, r_F
    if ih is not None:
        A[ih] += wh * r_x
        A[ih, ih] -= wh
        B[ih, 0] += wh * r_u
        B[ih, 1] += wh * r_F
        p_x[ih] -= 1.0
    if iff is not None:
        A[iff, iff + 1] = 1.0
        A[iff + 1] += wf * wf * p_x
        A[iff + 1, iff] -= wf * wf
        A[iff + 1, iff + 1] -= SQRT2 * wf
        B[iff + 1, 0] += wf * wf * p_u
        B[iff + 1, 1] += wf * wf * p_F
        y_x, y_u, y_F = np.zeros(N), 0.0, 0.0
        y_x[iff] = 1.0
    else:
        y_x, y_u, y_F = p_x, p_u, p_F
    C = np.vstack([y_x, t_x])
    D = np.array([[y_u, y_F], [t_u, t_F]])
    return Augmented(A=A, B=B, C=C, D=D, blocks=tuple(blocks))


def cascade_basis(aug: Augmented):
    """(columns, groups, own): real basis of the invariant subspaces of the cascade ``aug.A``, each block's own coordinates
    the identity (module docstring), per group of T's columns (2 each) the block(s) it holds, and per group
    the augmented state index each column is the identity on (-1: a dead twin).  The real
    one-state blocks (amplifier, high-pass) are paired two by two; an odd one out gets a dead twin (a second
    column equal to zero in B and C, the same pole).

    For a block with own indices I and eigenpair (lam, w) of A[I, I], the eigenvector's other components solve
    (lam I - A_OO) v_O = A_OI w (exactly zero upstream)."""
    A = aug.A
    N = A.shape[0]
    cols: list[np.ndarray] = []
    groups: list[tuple[Any, ...]] = []         # (block,) or (block, block) or (block, None): a dead twin
    owns: list[np.ndarray] = []
    singles: list[tuple[np.ndarray, Any]] = []  # (eigenvector, block) of the one-state blocks
    stage = {"amplifier": 0, "highpass": 2, "antialias": 3}        # the modes are stage 1, in parallel
    st = np.empty(N, dtype=int)
    for b in aug.blocks:
        st[b[2]] = stage.get(b[0], 1)
    for b in aug.blocks:
        I = b[2]
        # the eigenvector lives on the block and downstream of it: exactly zero elsewhere (upstream, and the
        # other modes, which are in parallel), so only the downstream rows are solved for
        O = np.flatnonzero(st > stage.get(b[0], 1))
        if I.size == 1:
            lam = A[I[0], I[0]]
            v = np.zeros(N)
            v[I[0]] = 1.0
            v[O] = np.linalg.solve(lam * np.eye(O.size) - A[np.ix_(O, O)], A[O, I[0]])
            singles.append((v, b))
            continue
        Ai = A[np.ix_(I, I)]
        lams, ws = np.linalg.eig(Ai)
        k = int(np.argmax(lams.imag))
        lam, w = lams[k], ws[:, k]
        if abs(lam.imag) <= 0.0:
            raise ValueError(f"{b[1]}: an overdamped 2x2 block (real poles) is not supported in the cascade basis")
        v = np.zeros(N, dtype=complex)
        v[I] = w
        v[O] = np.linalg.solve(lam * np.eye(O.size) - A[np.ix_(O, O)].astype(complex), A[np.ix_(O, I)] @ w)
        Wc = np.column_stack([v.real, v.imag])
        M = Wc[I]
        W = Wc @ np.linalg.inv(M)
        W[I] = np.eye(2)
        cols.append(W)
        groups.append((b,))
        owns.append(I.copy())
    for j in range(0, len(singles), 2):
        pair = singles[j:j + 2]
        if len(pair) == 2:
            cols.append(np.column_stack([pair[0][0], pair[1][0]]))
            groups.append((pair[0][1], pair[1][1]))
            owns.append(np.array([pair[0][1][2][0], pair[1][1][2][0]]))
        else:
            cols.append(np.column_stack([pair[0][0], np.zeros(N)]))
            groups.append((pair[0][1], None))
            owns.append(np.array([pair[0][1][2][0], -1]))
    return cols, groups, owns


@dataclass(frozen=True)
class RigTruth:
    """What the rig truth plant is built from: the truth modal model (design modes substituted bit for bit),
    its static residual, the design index per mode, the rig; :meth:`plant` samples it."""

    mm: ModalModel
    D_static: np.ndarray
    design_index: np.ndarray
    rig: Rig
    rate_hz: float
    zeta_case: float

    def augmented(self, residual_damping: float | None = None, freq_scale: float = 1.0,
                  amplifier_gain: float | None = None) -> Augmented:
        """The continuous augmented system with the non-design modes at ``residual_damping`` (None: as built),
        every natural frequency times ``freq_scale`` (the static residual kept: it is the stiff modes'), the
        amplifier gain replaced by ``amplifier_gain``."""
        mm = self.mm
        if residual_damping is not None:
            z = np.where(self.design_index >= 0, mm.zeta, float(residual_damping))
            mm = replace(mm, zeta=z)
        if freq_scale != 1.0:
            mm = replace(mm, omega=mm.omega * float(freq_scale))
        rig = self.rig if amplifier_gain is None else replace(self.rig, amplifier_gain=float(amplifier_gain))
        return augmented(mm, self.D_static, rig, self.design_index)

    def plant(self, residual_damping: float | None = None, freq_scale: float = 1.0,
              amplifier_gain: float | None = None, name: str = "rig truth") -> DiscretePlant:
        return sample(self.augmented(residual_damping, freq_scale, amplifier_gain), self.rate_hz, name)

    def initial_state(self, x0_modal: np.ndarray, f0: float) -> np.ndarray:
        """The continuous augmented state of the initial field: the modes at their static shape ``x0_modal``
        (interleaved [eta, eta'], rates zero), the amplifier at 0 V, the high-pass at rest on the static sensor
        voltage (it has blocked it: the sample reads 0 V), the anti-alias filter at 0."""
        aug = self.augmented()
        x = np.zeros(aug.A.shape[0])
        for b in aug.blocks:
            if b[0] in ("flexural", "other", "extensional"):
                k = int(b[1].split()[1]) - 1
                x[b[2]] = x0_modal[2 * k:2 * k + 2]
        for b in aug.blocks:
            if b[0] == "highpass":
                r = float(self.mm.c_sens @ x0_modal[0::2]) + self.D_static[0, 1] * f0
                x[b[2][0]] = r
        return x

    def initial_block_state(self, x0_modal: np.ndarray, f0: float) -> np.ndarray:
        """:meth:`initial_state` in the block plant's coordinates (x_aug = T x_blocks), by forward substitution
        in the cascade's order: T is the identity on every block's own coordinates and couples a block only to
        those upstream of it, so a mode's block state is its [eta, eta'] exactly (released at rest: eta' = 0, not
        a rounding of it)."""
        x = self.initial_state(x0_modal, f0)
        cols, _, owns = cascade_basis(self.augmented())
        T = np.column_stack(cols)
        own = np.concatenate(owns)
        xb = np.zeros(T.shape[1])
        col_of = {int(o): c for c, o in enumerate(own) if o >= 0}
        for i in range(T.shape[0]):          # the augmented state's order is the cascade's
            c = col_of[i]
            up = [k for k in range(T.shape[1]) if k != c and T[i, k] != 0.0]
            assert all(own[k] < i for k in up), "the cascade basis couples a block to one downstream of it"
            xb[c] = x[i] - sum(T[i, k] * xb[k] for k in up)
        return xb


def sample(aug: Augmented, rate_hz: float, name: str = "rig truth") -> DiscretePlant:
    """The exact ZOH at ``rate_hz`` of the augmented system, in the cascade basis (module docstring), as a
    block :class:`DiscretePlant`; the basis is kept in ``plant.basis`` semantics by :func:`to_blocks`."""
    return to_blocks(aug, rate_hz, name)[0]


def to_blocks(aug: Augmented, rate_hz: float, name: str = "rig truth"):
    """(DiscretePlant, T) with T the cascade basis (x_aug = T x_blocks)."""
    ts = 1.0 / rate_hz
    cols, groups, _ = cascade_basis(aug)
    T = np.column_stack(cols)
    Ti = np.linalg.inv(T)
    Ab = Ti @ aug.A @ T
    Bb = Ti @ aug.B
    Cb = aug.C @ T
    nb = len(cols)
    bA = np.empty((nb, 2, 2))
    bB = np.empty((nb, 2, 2))
    freq, zeta, omega, kinds, di = [], [], [], [], []
    for j, grp in enumerate(groups):
        s = slice(2 * j, 2 * j + 2)
        Aj = Ab[s, s].copy()
        Bj = Bb[s].copy()
        if grp[-1] is None:      # a dead twin: the same pole, no input, no output
            Aj = np.diag([Aj[0, 0], Aj[0, 0]])
            Bj[1] = 0.0
            Cb[:, 2 * j + 1] = 0.0
        elif len(grp) == 2:
            Aj = np.diag(np.diag(Aj))
        bA[j], bB[j] = zoh(Aj, Bj, ts)
        b = grp[0]
        if len(grp) == 1:
            ev = np.linalg.eigvals(Aj)
            w = float(abs(ev[0]))
            z = float(-ev[0].real / w)
            kinds.append(b[0])
            di.append(b[3])
        else:
            l1 = -Aj[0, 0]
            l2 = -Aj[1, 1]
            w = math.sqrt(l1 * l2)
            z = (l1 + l2) / (2.0 * w)
            kinds.append("+".join(g[0] for g in grp if g is not None))
            di.append(-1)
        freq.append(w / (2.0 * math.pi))
        zeta.append(z)
        omega.append(w)
    D = aug.D.copy()
    plant = DiscretePlant(name=name, rate_hz=float(rate_hz), blocks_A=bA, blocks_B=bB, C=Cb, D=D,
                          freq_hz=np.array(freq), zeta=np.array(zeta), kinds=tuple(kinds),
                          design_index=np.array(di, dtype=int), omega=np.array(omega))
    return plant, T


def rig_truth(bm, rate_hz: float, rig: Rig | None = None) -> RigTruth:
    """The rig truth of the BeamModel ``bm`` (every FE mode up to ``rig.truth_modes_hz``, the design modes
    substituted bit for bit, the static residual of the rest) at ``rate_hz``; ``rig`` None: the case's."""
    from ..model.statics import static_correction

    rig = rig_config(bm.case) if rig is None else rig
    tmm, index = truth_model(bm.case, bm.fe, bm.modes, bm.modal, rig.truth_modes_hz)
    return RigTruth(mm=tmm, D_static=static_correction(bm.fe, tmm), design_index=index, rig=rig,
                    rate_hz=float(rate_hz), zeta_case=float(bm.case.residual_damping))


# --------------------------------------------------------------------------------------------------------------
# The electronics' transfer functions (for the design models and the tests)
# --------------------------------------------------------------------------------------------------------------

def electronics_tf(rig: Rig):
    """(actuator, sensor) continuous transfer functions of the electronics as python-control TransferFunctions:
    amplifier g w_a/(s + w_a); sensor chain s/(s + w_h) * w_f^2/(s^2 + sqrt(2) w_f s + w_f^2)."""
    import control

    s = control.tf("s")
    wa = 2.0 * math.pi * rig.amplifier_hz
    wh = 2.0 * math.pi * rig.highpass_hz
    wf = 2.0 * math.pi * rig.antialias_hz
    act = rig.amplifier_gain * (wa / (s + wa) if wa > 0 else control.tf([1.0], [1.0]))
    sen = control.tf([1.0], [1.0])
    if wh > 0:
        sen = sen * s / (s + wh)
    if wf > 0:
        sen = sen * wf * wf / (s * s + SQRT2 * wf * s + wf * wf)
    return act, sen
