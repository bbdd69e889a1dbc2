"""The as-built scatter of a beam: the table of distributions, one sample's draws, the perturbed case.

The scatter (class :class:`Scatter`; every draw is independent)
    ===========================  ==========================================  ====================================
    quantity                     distribution (defaults)                     why
    ===========================  ==========================================  ====================================
    core Young's modulus E       normal, 2 % sd                              wrought aluminium alloys: 69-72 GPa
    core density                 normal, 1 % sd                              alloy composition
    core thickness               normal, 2 % sd                              rolled 2 mm sheet, +-0.05 mm class
    patch stiffness cE (all      normal, 5 % sd, one factor on the whole     piezoceramic data sheets give their
    constants of the patch)      6x6 matrix (Poisson ratios kept)            elastic constants to +-5..10 %
    patch density                normal, 2 % sd                              sintering porosity
    patch thickness              normal, 3 % sd                              lapped 1 mm plates, +-0.03 mm class
    damping ratio of each        lognormal, median the nominal, sd of        damping is the least known number
    truth-plant mode             ln(zeta) 0.3 (x/÷ 1.35)                     of a structure (factor 2 spreads)
    each patch's position        uniform on +-0.5 mm, snapped to the         bonding by hand against a mark
                                 refined mesh (below)
    each patch's piezoelectric   normal, 5 % sd, one factor on its d31 =     data sheets give d31 to +-5..10 %;
    constant d31 (so e31)        d32 (issue 15; d33, d15 kept: PXE-5's k33   the largest loop-gain uncertainty
                                 is near 1, scaled it leaves the material)
    the rig's amplifier gain     normal, 10 % sd (issue 15; rig designs:     gain setting and calibration of
                                 on the rig truth's amplifier)               the HV amplifier
    ===========================  ==========================================  ====================================

    Each patch (actuator and sensor) is drawn on its own: they are separate plates bonded one at a time, and a
    relative offset is what breaks their collocation.  Normals are truncated at ``truncation`` = 3 standard
    deviations (inverse-CDF sampling, so one uniform number per quantity and no rejection loop), the lognormal
    at 3 standard deviations of its logarithm: every factor lies in [1 - 3 sd, 1 + 3 sd] (damping in
    [exp(-0.9), exp(0.9)] = [0.41, 2.46] x nominal, so the residual 0.5 % stays inside the gate's 0.1 .. 2 %),
    every offset in [-0.5, 0.5] mm (:meth:`Scatter.bounds`).  Not perturbed: the dielectric
    constants, the beam's length and width, the bond layers (not in the model), the sample rate.

Patch position and the mesh
    A case's mesh has equal elements with every patch edge on a node (2.5 mm on the built-in case, five times the
    tolerance).  When positions are perturbed every sample is built on the same refined mesh, the case's elements
    times the smallest integer m with h/m <= tolerance/2 (1600 elements, 0.25 mm on the built-in case, so the
    nominal nodes stay nodes), and each offset is snapped to its nearest node (the nearest one inside the band).
    Refining only the samples that moved would mix mesh error into the scatter, so the refined mesh is the
    run's, and the report gives the nominal beam on both meshes beside the samples.  With zero position scatter
    the case's own mesh is kept, and the zero perturbation reproduces the nominal verdicts exactly.  An offset
    that would move a patch off the beam is limited to the beam (a patch at the clamp can only move away from it).

Seeds
    Sample i draws from ``numpy.random.SeedSequence(seed, spawn_key=(i,))``: its first child for the layers and
    the positions (a fixed number of draws), its second for the per-mode damping (a stream read from its start,
    so that a different number of truth modes does not shift any other draw).  A sample is a function of
    (case, seed, i) alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ...errors import CaseError, InputError
from ...model.case import Case
from .settings import MAX_MC_ELEMENTS, RobustnessError


@dataclass(frozen=True)
class Scatter:
    """The as-built scatter (module docstring): relative standard deviations of the normal factors, the standard
    deviation of ln(zeta), the half-width of the uniform patch offset [m], the truncation [standard deviations]."""

    # quantity                   default    distribution (the table in the module docstring)
    core_modulus: float = 0.02   # 2 %      normal factor on the core's E
    core_density: float = 0.01   # 1 %      normal factor on the core's rho
    core_thickness: float = 0.02  # 2 %     normal factor on the core's thickness
    piezo_modulus: float = 0.05  # 5 %      normal factor on each patch's cE matrix
    piezo_density: float = 0.02  # 2 %      normal factor on each patch's rho
    piezo_thickness: float = 0.03  # 3 %    normal factor on each patch's thickness
    damping_log: float = 0.3     # 0.3      sd of ln(zeta) of each truth mode (lognormal)
    position_m: float = 0.5e-3   # 0.5 mm   half-width of each patch's uniform offset [m]
    truncation: float = 3.0      # 3 sd     every normal (and ln zeta) truncated here
    piezo_d: float = 0.05        # 5 %      issue 15: normal factor on each patch's d31 = d32 (so e31)
    amplifier_gain: float = 0.10  # 10 %    issue 15: normal factor on the rig's amplifier gain

    @classmethod
    def zero(cls) -> "Scatter":
        """No scatter at all: every sample is the nominal beam."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, piezo_d=0.0, amplifier_gain=0.0)

    RELATIVE = ("core_modulus", "core_density", "core_thickness", "piezo_modulus", "piezo_density",
                "piezo_thickness", "piezo_d", "amplifier_gain")

    def validate(self) -> "Scatter":
        c = self.truncation
        if not (isinstance(c, (int, float)) and math.isfinite(c) and c > 0):
            raise RobustnessError("truncation", c, "must be a finite number of standard deviations > 0")
        for name in self.RELATIVE:
            v = getattr(self, name)
            # A factor 1 - c sd must stay positive: a modulus or a thickness cannot change sign.
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v * c < 1.0):
                raise RobustnessError(name, v, f"must be a relative standard deviation in [0, 1/{c:g})")
        for name in ("damping_log", "position_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise RobustnessError(name, v, "must be a finite number >= 0")
        return self

    def bounds(self) -> dict:
        """The documented bounds of every draw: factor ranges [lo, hi] and the offset range [m]."""
        c = self.truncation
        out = {name: [1.0 - c * getattr(self, name), 1.0 + c * getattr(self, name)] for name in self.RELATIVE}
        out["damping_factor"] = [math.exp(-c * self.damping_log), math.exp(c * self.damping_log)]
        out["position_offset_m"] = [-self.position_m, self.position_m]
        return out


@dataclass(frozen=True)
class Perturbation:
    """The draws of one sample: factors on the core's (E, rho, t), per patch (case order) the factors on
    (cE, rho, t) and the offset [m] before snapping, and a damping factor per truth mode (``damping_factors(n)``)."""

    index: int
    core: tuple
    patches: tuple          # ((f_cE, f_rho, f_t, offset_m), ...)
    damping_seed: tuple     # (entropy, spawn_key) of the damping stream
    piezo_d: tuple = ()     # per patch (case order) the factor on its piezoelectric constant d31 = d32
    amplifier_gain: float = 1.0   # the factor on the rig's amplifier gain

    def damping_factors(self, n: int, scatter: Scatter) -> np.ndarray:
        """n lognormal damping factors, the first n of this sample's damping stream (prefix-stable in n)."""
        entropy, key = self.damping_seed
        u = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=key)).random(n)
        return np.exp(scatter.damping_log * _truncated_normal(u, scatter.truncation))


def _truncated_normal(u, c: float):
    """Inverse CDF of the standard normal truncated to [-c, c], at uniforms u in [0, 1)."""
    from scipy.special import ndtr, ndtri

    lo = ndtr(-c)
    x = ndtri(lo + np.asarray(u, dtype=float) * (1.0 - 2.0 * lo))
    return np.clip(x, -c, c)      # the inverse CDF at the ends rounds to within an ulp of c; keep the bound exact


def draw(scatter: Scatter, seed: int, index: int, n_patches: int) -> Perturbation:
    """The draws of sample ``index`` of a run seeded with ``seed`` (module docstring: Seeds)."""
    ss = np.random.SeedSequence(seed, spawn_key=(index,))
    layers, damping = ss.spawn(2)
    # the issue-15 draws (piezo constant, amplifier gain) after the others: a longer draw keeps the earlier ones
    u = np.random.default_rng(layers).random(3 + 5 * n_patches + 1)
    c = scatter.truncation
    z = _truncated_normal(u, c)
    core = (1.0 + scatter.core_modulus * z[0], 1.0 + scatter.core_density * z[1], 1.0 + scatter.core_thickness * z[2])
    patches = []
    for k in range(n_patches):
        b = 3 + 4 * k
        patches.append((1.0 + scatter.piezo_modulus * z[b], 1.0 + scatter.piezo_density * z[b + 1],
                        1.0 + scatter.piezo_thickness * z[b + 2],
                        scatter.position_m * (2.0 * u[b + 3] - 1.0)))
    b = 3 + 4 * n_patches
    piezo_d = tuple(float(1.0 + scatter.piezo_d * z[b + k]) for k in range(n_patches))
    return Perturbation(index=index, core=tuple(float(v) for v in core),
                        patches=tuple(tuple(float(v) for v in p) for p in patches),
                        damping_seed=(damping.entropy, tuple(damping.spawn_key)), piezo_d=piezo_d,
                        amplifier_gain=float(1.0 + scatter.amplifier_gain * z[b + n_patches]))


def mc_elements(case: Case, scatter: Scatter) -> int:
    """The mesh of the run: the case's, or refined so that a node lies every position_m / 2 at most."""
    if scatter.position_m == 0.0:
        return case.elements
    h = case.length / case.elements
    m = max(1, math.ceil(h / (scatter.position_m / 2.0) - 1e-9))
    n = case.elements * m
    if n > MAX_MC_ELEMENTS:
        raise RobustnessError("position_m", scatter.position_m, f"needs a {n}-element mesh (more than "
                              f"{MAX_MC_ELEMENTS}) to place the patches; use a larger position tolerance")
    return n


def snap_offset(case: Case, patch, offset: float, elements: int, half_width: float) -> float:
    """``offset`` [m] moved to the nearest node of the ``elements`` mesh inside the band [-half_width, half_width]
    and inside the beam (the patch's nominal edges are nodes of that mesh)."""
    h = case.length / elements
    tol = 1e-9 * h
    lo = max(-half_width, -patch.start)             # not past the clamp
    hi = min(half_width, case.length - patch.end)   # nor past the tip
    k = round(min(max(offset, lo), hi) / h)
    if k * h > hi + tol:
        k -= 1
    if k * h < lo - tol:
        k += 1
    return k * h


def apply(case: Case, pert: Perturbation, scatter: Scatter) -> Case:
    """The perturbed case (validated by ``Case.with_changes``; a perturbed material by its positive definiteness)."""
    from ...model.materials import Isotropic, Piezo, check_positive_definite

    if len(pert.patches) != len(case.patches):
        raise InputError(f"{len(pert.patches)} patch perturbations for {len(case.patches)} patches")
    n = mc_elements(case, scatter)
    fE, frho, ft = pert.core
    core = case.core_material
    if not isinstance(core, Isotropic):
        raise CaseError("beam.core.material", getattr(core, "name", core), "the robustness run perturbs an "
                        "isotropic core (E, rho)")
    core = replace(core, E=core.E * fE, rho=core.rho * frho)
    patches = []
    fds = pert.piezo_d or (1.0,) * len(case.patches)
    for p, (fc, fr, fth, off), fd in zip(case.patches, pert.patches, fds):
        m = p.material
        d = np.array(m.d, dtype=float)
        d[2, 0:2] *= fd          # d31 = d32, the constants the beam's bending uses (so e31 = d31/s11)
        mat = Piezo(name=m.name, cE=m.cE * fc, d=d, epsT=m.epsT, rho=m.rho * fr)
        try:
            check_positive_definite(mat)
        except ValueError as exc:
            raise InputError(f"sample {pert.index}: patch '{p.name}' perturbed: {exc}") from None
        dx = snap_offset(case, p, off, n, scatter.position_m) if scatter.position_m > 0 else 0.0
        patches.append(replace(p, material=mat, thickness=p.thickness * fth, start=p.start + dx))
    try:
        return case.with_changes(core_material=core, core_thickness=case.core_thickness * ft,
                                 patches=tuple(patches), elements=n)
    except CaseError as exc:
        raise InputError(f"sample {pert.index}: the perturbed beam is not a valid case: {exc}") from None

