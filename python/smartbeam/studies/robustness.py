"""``smartbeam robustness``: Monte Carlo over as-built beams, every default controller closed around each.

    smartbeam robustness [--case FILE] [--samples N] [--seed S] [--out DIR] [--jobs J]

The controllers are designed once, on the *nominal* beam (``smartbeam.pipeline.discretise``, the defaults of
``smartbeam codegen``).  Each sample is a beam as it might come out of the workshop: the case with every layer's
modulus, density and thickness, each mode's damping ratio and each patch's position perturbed (below), validated
like a case file (``Case.with_changes``), rebuilt from the FE model (``smartbeam.model.build``), its own discrete
truth plant at the codegen rate and cut-off (``discretise.truth_plant``: statically corrected for the modes above
the cut-off), and every controller closed around that plant.  Per controller the command reports the fraction of
beams on which the loop is stable, the distribution of the disk margin alpha (balanced skew, loop broken at the
actuator input; an unstable loop counts as 0) against the gate alpha = 0.3, the delay margin, and the fraction of
beams that would pass codegen's gate at their own residual damping (stable, alpha >= 0.3, delay >= 2 samples; the
gate's sweep over residual damping is not repeated per beam: the damping scatter is that sweep here).  CAVF's
sign law is not linear: for it only the linear parts are checked (the controller's own recursion and the
open-loop plant, as codegen does), and it has no margins.  Unstable loops are listed with their worst pole and
the open-loop mode nearest to it.  Output: a table on the console; robustness.md, robustness.json (every draw and
every verdict) and robustness.png (fraction stable, the CDF of alpha) in ``--out``, each written atomically,
and if one fails the others are put back (smartbeam.fileio).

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
    ===========================  ==========================================  ====================================

    Each patch (actuator and sensor) is drawn on its own: they are separate plates bonded one at a time, and a
    relative offset is what breaks their collocation.  Normals are truncated at ``truncation`` = 3 standard
    deviations (inverse-CDF sampling, so one uniform number per quantity and no rejection loop), the lognormal
    at 3 standard deviations of its logarithm: every factor lies in [1 - 3 sd, 1 + 3 sd] (damping in
    [exp(-0.9), exp(0.9)] = [0.41, 2.46] x nominal, so the residual 0.5 % stays inside the gate's 0.1 .. 2 %),
    every offset in [-0.5, 0.5] mm (:meth:`Scatter.bounds`).  Not perturbed: the piezoelectric and dielectric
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

Seeds and parallel runs
    Sample i draws from ``numpy.random.SeedSequence(seed, spawn_key=(i,))``: its first child for the layers and
    the positions (a fixed number of draws), its second for the per-mode damping (a stream read from its start,
    so that a different number of truth modes does not shift any other draw).  A sample's result is a function of
    (case, seed, i) alone, so the run does not depend on ``--jobs`` or on the order the workers finish in.  The
    samples run in a ``concurrent.futures.ProcessPoolExecutor`` (``fork`` where the platform has it: the workers
    inherit the imported modules instead of importing scipy again, about 1 s each; ``spawn`` elsewhere), one
    task per sample, BLAS pinned to one thread per worker (threadpoolctl) so that J workers use J cores; results
    are placed by index.

Past one machine
    A sample needs only the payload (the case, the scatter, the options and the nominal controllers: tens of kB,
    picklable) and its index, and returns a small record; there is no communication between samples.  So the
    same function scales out as an embarrassingly parallel map: a batch array job (Slurm, Kubernetes Jobs) whose
    task k evaluates indices k, k + K, ... and writes its records, then one reduce step that orders them by index
    and writes the summary; or an executor with the ``concurrent.futures`` interface over a cluster (dask
    ``distributed.Client``, Ray, ``mpi4py.futures.MPIPoolExecutor``) passed to :func:`run` as ``executor``.
    Because the seeds are per index, the result is bit for bit the same on any partition (given the same library
    versions and one BLAS thread per worker); what does not scale is the nominal design (once, about 3 CPU
    seconds), which the workers receive rather than redo.  At about 0.13 CPU seconds per beam a single machine
    does 10^4 beams in minutes; past that the records (a few kB per beam) would go to files per task rather than
    through one process.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from ..analysis.gate import GATE_MIN_DELAY_SAMPLES, GATE_MIN_DISK_ALPHA
from ..blas import single_thread
from ..errors import CaseError, InputError, OptionError
from ..model.case import Case

GATE_ALPHA = GATE_MIN_DISK_ALPHA               # codegen's gate: disk margin alpha >= 0.3
GATE_DELAY_SAMPLES = GATE_MIN_DELAY_SAMPLES     # and a delay margin >= 2 samples
DEFAULT_SAMPLES = 200
DEFAULT_SEED = 1
DEFAULT_OUT = "smartbeam-robustness"
MAX_SAMPLES = 100_000
MAX_MC_ELEMENTS = 20_000    # the refined mesh: beyond this the FE solve, not the loop, dominates every sample
FILES = ("robustness.md", "robustness.json", "robustness.png")


class RobustnessError(OptionError):
    """A robustness option with a value that is not allowed (names the option): bad input to the CLI."""

    def __init__(self, option: str, value, allowed: str):
        super().__init__(option, value, allowed)
        self.args = (f"{option} {value}: {allowed}",)


# --------------------------------------------------------------------------------------------------------------
# The scatter and its draws
# --------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Scatter:
    """The as-built scatter (module docstring): relative standard deviations of the normal factors, the standard
    deviation of ln(zeta), the half-width of the uniform patch offset [m], the truncation [standard deviations]."""

    core_modulus: float = 0.02
    core_density: float = 0.01
    core_thickness: float = 0.02
    piezo_modulus: float = 0.05
    piezo_density: float = 0.02
    piezo_thickness: float = 0.03
    damping_log: float = 0.3
    position_m: float = 0.5e-3
    truncation: float = 3.0

    @classmethod
    def zero(cls) -> "Scatter":
        """No scatter at all: every sample is the nominal beam."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    RELATIVE = ("core_modulus", "core_density", "core_thickness", "piezo_modulus", "piezo_density",
                "piezo_thickness")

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
    u = np.random.default_rng(layers).random(3 + 4 * n_patches)
    c = scatter.truncation
    z = _truncated_normal(u, c)
    core = (1.0 + scatter.core_modulus * z[0], 1.0 + scatter.core_density * z[1], 1.0 + scatter.core_thickness * z[2])
    patches = []
    for k in range(n_patches):
        b = 3 + 4 * k
        patches.append((1.0 + scatter.piezo_modulus * z[b], 1.0 + scatter.piezo_density * z[b + 1],
                        1.0 + scatter.piezo_thickness * z[b + 2],
                        scatter.position_m * (2.0 * u[b + 3] - 1.0)))
    return Perturbation(index=index, core=tuple(float(v) for v in core),
                        patches=tuple(tuple(float(v) for v in p) for p in patches),
                        damping_seed=(damping.entropy, tuple(damping.spawn_key)))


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
    from ..model.materials import Isotropic, Piezo, check_positive_definite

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
    for p, (fc, fr, fth, off) in zip(case.patches, pert.patches):
        m = p.material
        mat = Piezo(name=m.name, cE=m.cE * fc, d=m.d, epsT=m.epsT, rho=m.rho * fr)
        try:
            check_positive_definite(mat)
        except ValueError as exc:
            raise InputError(f"sample {pert.index}: patch '{p.name}' perturbed: {exc}") from None
        d = snap_offset(case, p, off, n, scatter.position_m) if scatter.position_m > 0 else 0.0
        patches.append(replace(p, material=mat, thickness=p.thickness * fth, start=p.start + d))
    try:
        return case.with_changes(core_material=core, core_thickness=case.core_thickness * ft,
                                 patches=tuple(patches), elements=n)
    except CaseError as exc:
        raise InputError(f"sample {pert.index}: the perturbed beam is not a valid case: {exc}") from None


# --------------------------------------------------------------------------------------------------------------
# One beam
# --------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Payload:
    """What every sample needs (picklable, sent once per task): the nominal case, the scatter, the seed, the
    discretisation options and the nominal controllers (id -> DiscreteController)."""

    case: Case
    scatter: Scatter
    seed: int
    opts: object
    controllers: dict


def perturbed_truth_plant(bm, opts, factors=None):
    """The discrete truth plant of ``bm`` (smartbeam.discrete.plants.truth_plant: every FE mode up to ``opts``' cut-off,
    statically corrected, at its rate) with each mode's damping ratio multiplied by ``factors(n_modes)`` (None:
    the case's ratios).  The same steps as ``truth_plant(bm, opts, damping=zeta * factors)``, with one modal
    solve instead of two: the number of truth modes, and so the length of ``damping``, is known only after the
    solve (tests/test_robustness.py checks the two plants are the same arrays)."""
    from ..discrete.plants import discrete_plant, truth_model
    from ..model.statics import static_correction

    opts = opts.validate()
    tmm, index = truth_model(bm.case, bm.fe, bm.modes, bm.modal, opts.truth_cutoff_hz)
    if factors is not None:
        tmm = replace(tmm, zeta=np.asarray(tmm.zeta, dtype=float) * factors(tmm.n_modes))
    return discrete_plant(tmm, opts.rate_hz, "truth", design_index=index, D=static_correction(bm.fe, tmm))


def close_loops(plant, controllers: dict) -> dict:
    """id -> verdict record of every controller closed around ``plant``.  A linear law (:func:`loop_margins`):
    ``stable``, ``max_radius`` (the largest closed-loop pole radius), ``disk_alpha`` (balanced, at the actuator
    input; 0 for an unstable loop), ``disk_freq_hz``, ``delay_margin_samples`` (0 for an unstable loop, JSON null
    for infinite: no gain crossover).  The sign law: ``stable`` of its linear parts only
    (``linear_parts_only``), no margins."""
    from ..ids import LAW_SIGN

    linear = {cid: c for cid, c in controllers.items() if c.law != LAW_SIGN}
    lin = loop_margins(plant, linear)
    out = {}
    for cid, ctrl in controllers.items():
        if ctrl.law == LAW_SIGN:
            chk = _check(plant, ctrl)
            out[cid] = {"stable": bool(chk.stable), "max_radius": float(chk.max_radius), "linear_parts_only": True}
        else:
            out[cid] = lin[cid]
    return out


def _check(plant, ctrl):
    from ..analysis.stability import check

    return check(plant, ctrl)


def _finite(v):
    return float(v) if v is not None and math.isfinite(v) else None


# The margins of a beam.  The definitions and the responses are smartbeam.analysis.margins' (plant_fr, controller_fr,
# grid; module docstring there): L = -K P at the actuator input, alpha = 2 / max |(1 - L)/(1 + L)|, the delay
# margin the phase lag to -1 over theta at each gain crossover, the plant's feedthrough on the held input.  What
# differs is the bookkeeping for many loops on one plant: a beam's six linear loops share one plant response on
# one grid (margins.loop_margins evaluates the plant afresh per loop), and peaks and crossings are refined by
# three rounds of 64-point local grids (2/63 of the bracket per round) on all candidates at once.
# tests/test_robustness.py pins these margins to margins.loop_margins.
_REFINE_POINTS = 64
_REFINE_ROUNDS = 3
_REFINE_TOP = 6             # local maxima of |S - T| refined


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


def loop_margins(plant, controllers: dict) -> dict:
    """id -> {stable, max_radius, disk_alpha, disk_freq_hz, delay_margin_samples} of every *linear* controller
    around ``plant`` (the plant's response computed once; see the comment above)."""
    from ..analysis.loops import closed_loop, controller_fr, grid, plant_fr

    ctrls = dict(controllers)
    theta = grid(plant, ctrls.values())
    Pf = plant_fr(plant)
    P = Pf(theta)
    hz = plant.rate_hz / (2.0 * math.pi)
    out = {}
    for cid, ctrl in ctrls.items():
        rmax = float(np.max(np.abs(np.linalg.eigvals(closed_loop(plant, ctrl)[0]))))
        if not rmax < 1.0:
            worst = _check(plant, ctrl).unstable[0]     # which pole, near which mode: the report's diagnosis
            out[cid] = {"stable": False, "max_radius": rmax, "disk_alpha": 0.0, "disk_freq_hz": None,
                        "delay_margin_samples": 0.0, "unstable_pole_hz": float(worst.freq_hz),
                        "nearest_open_loop_pole": worst.nearest}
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

        def f(t):
            v = L(t)
            return np.abs((1.0 - v) / (1.0 + v))

        lo, hi = _refine(f, lo, hi, lambda t, v: np.clip(np.argmax(v, axis=1) - 1, 0, _REFINE_POINTS - 2))
        tt = np.concatenate([theta[cand], lo, hi])
        vv = np.concatenate([st[cand], f(lo), f(hi)])
        k = int(np.argmax(vv))
        rec = {"stable": True, "max_radius": rmax, "disk_alpha": float(2.0 / vv[k]),
               "disk_freq_hz": float(tt[k] * hz), "delay_margin_samples": None}
        # gain crossovers |L| = 1: the phase lag that takes L onto -1, in samples (lag / theta)
        g = np.abs(Lg) - 1.0
        i = np.flatnonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)
        if i.size:
            gm = lambda t: np.abs(L(t)) - 1.0   # noqa: E731

            def first_change(t, v):
                s = np.sign(v)
                ch = s[:, :-1] * s[:, 1:] <= 0
                return np.argmax(ch, axis=1)

            lo, hi = _refine(gm, theta[i], theta[i + 1], first_change)
            glo, ghi = gm(lo), gm(hi)
            w = np.where(ghi != glo, glo / (glo - ghi), 0.5)
            tg = lo + w * (hi - lo)
            lag = (np.angle(L(tg)) - math.pi) % (2.0 * math.pi)
            rec["delay_margin_samples"] = float(np.min(lag / tg))
        out[cid] = rec
    return out


def evaluate(payload: Payload, index: int) -> dict:
    """Sample ``index``: draw, build the beam, its truth plant, close every controller.  index = -1 is the
    nominal beam on the run's mesh (no draw)."""
    case, sc = payload.case, payload.scatter
    if index < 0:
        pcase = case.with_changes(elements=mc_elements(case, sc))
        pert = None
    else:
        pert = draw(sc, payload.seed, index, len(case.patches))
        pcase = apply(case, pert, sc)
    from ..model.build import build

    bm = build(pcase)
    drawn = []

    def factors(n):
        f = np.ones(n) if pert is None or sc.damping_log == 0.0 else pert.damping_factors(n, sc)
        drawn.append(f)
        return f

    plant = perturbed_truth_plant(bm, payload.opts, factors)
    drawn_factors = drawn[0]
    rec = {"index": index, "elements": pcase.elements, "truth_modes": int(plant.n_modes),
           "f1_hz": float(plant.freq_hz[0]), "loops": close_loops(plant, payload.controllers)}
    if pert is not None:
        rec["draw"] = {"core": {"E": pert.core[0], "rho": pert.core[1], "thickness": pert.core[2]},
                       "patches": {p.name: {"cE": d[0], "rho": d[1], "thickness": d[2],
                                            "offset_m": q.start - p.start, "offset_drawn_m": d[3]}
                                   for p, q, d in zip(case.patches, pcase.patches, pert.patches)},
                       "damping": drawn_factors.tolist()}
    return rec


def _pin_blas() -> None:
    """Worker initializer: one BLAS thread per worker process (J workers on J cores, not J x BLAS threads)."""
    single_thread()


# --------------------------------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RunResult:
    settings: dict
    nominal: dict           # "design_mesh": the nominal beam's verdicts as codegen sees them; "run_mesh"
    samples: list           # per-sample records, by index
    summary: dict           # id -> statistics
    elapsed_s: float
    jobs: int


def _mp_context():
    import multiprocessing as mp

    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def run_samples(payload: Payload, indices, jobs: int, progress=None, executor=None) -> list:
    """Evaluate ``indices`` with ``jobs`` processes (1: in this process), or on ``executor`` (any
    concurrent.futures.Executor, e.g. a cluster's; its workers should pin BLAS as :func:`_pin_blas` does);
    records in the order of ``indices``."""
    indices = list(indices)
    label = " (the nominal beam and the samples)" if -1 in indices else ""
    out: list[dict | None] = [None] * len(indices)
    done = 0
    t0 = time.perf_counter()
    last = [t0]

    def tick():
        nonlocal done
        done += 1
        now = time.perf_counter()
        if progress is not None and (now - last[0] >= 2.0 or done == len(indices)):
            last[0] = now
            rate = done / max(now - t0, 1e-9)
            left = (len(indices) - done) / rate
            progress(f"beams {done}/{len(indices)}{label} ({rate:.1f}/s, about {left:.0f} s left)")

    if jobs == 1 and executor is None:
        with single_thread():
            for k, i in enumerate(indices):
                out[k] = evaluate(payload, i)
                tick()
        return out
    own = executor is None
    ex = ProcessPoolExecutor(max_workers=jobs, mp_context=_mp_context(), initializer=_pin_blas) if own else executor
    futs = {ex.submit(evaluate, payload, i): k for k, i in enumerate(indices)}
    try:
        for fut in as_completed(futs):
            out[futs[fut]] = fut.result()
            tick()
    except BaseException:
        for f in futs:
            f.cancel()
        raise
    finally:
        if own:
            ex.shutdown(wait=True, cancel_futures=True)
    return out


def nominal_set(case=None, opts=None):
    """The nominal beam, its study configuration and its discrete set (the default controllers, codegen's)."""
    from ..control.studyconfig import study_config
    from ..discrete.contract import Options
    from ..model.build import build
    from ..pipeline import discretise

    bm = build(case)
    cfg = study_config(bm.case)
    return bm, discretise(bm, cfg, opts or Options())


def run(case=None, samples: int = DEFAULT_SAMPLES, seed: int = DEFAULT_SEED, jobs: int | None = None,
        scatter: Scatter = Scatter(), progress=None, nominal=None, executor=None) -> RunResult:
    """The Monte Carlo run: ``samples`` perturbed beams of ``case`` (a Case, a path or None for the built-in one).
    ``nominal`` = (bm, DiscreteSet) skips the nominal design (tests reuse it); ``executor``: run the samples there
    instead of on a local process pool (module docstring: Past one machine)."""
    samples, seed, jobs = check_arguments(samples, seed, jobs)
    scatter = scatter.validate()
    t0 = time.perf_counter()
    with single_thread():
        bm, dset = nominal if nominal is not None else nominal_set(case)
    if progress:
        progress(f"nominal design: {len(dset.controllers)} controllers at {dset.options.rate_hz:g} Hz, truth plant "
                 f"{dset.truth.n_modes} modes up to {dset.options.truth_cutoff_hz:g} Hz")
    mc_elements(bm.case, scatter)   # a bad position tolerance is refused before any work
    payload = Payload(case=bm.case, scatter=scatter, seed=seed, opts=dset.options, controllers=dset.controllers)
    if progress:
        progress(f"{samples} beams on {jobs} process{'es' if jobs > 1 else ''}, "
                 f"{mc_elements(bm.case, scatter)}-element mesh")
    recs = run_samples(payload, [-1, *range(samples)], jobs, progress, executor)
    ref, recs = recs[0], recs[1:]
    with single_thread():
        design_mesh = close_loops(dset.truth, dset.controllers)    # the nominal truth plant, codegen's
    settings = {"case": bm.case.name, "case_source": bm.case.source, "samples": samples, "seed": seed,
                "scatter": asdict(scatter), "bounds": scatter.bounds(), "case_elements": bm.case.elements,
                "length_m": bm.case.length, "run_elements": mc_elements(bm.case, scatter),
                "options": dset.options.as_dict(),
                "gate": {"disk_alpha": GATE_ALPHA, "delay_margin_samples": GATE_DELAY_SAMPLES},
                "margins": "disk and delay margins at the actuator input (smartbeam.studies.robustness.loop_margins)"}
    nominal_rec = {"design_mesh": design_mesh, "run_mesh": ref["loops"]}
    return RunResult(settings=settings, nominal=nominal_rec, samples=recs, summary=summarise(recs, dset.controllers),
                     elapsed_s=time.perf_counter() - t0, jobs=jobs)


def summarise(recs: list, controllers: dict) -> dict:
    """id -> fraction stable (with a 95 % Wilson interval), and for the linear laws the disk-margin quantiles
    (an unstable loop counts as alpha = 0) and the fraction that meets the gate."""
    from ..ids import LAW_SIGN

    n = len(recs)
    out = {}
    for cid, ctrl in controllers.items():
        stable = np.array([r["loops"][cid]["stable"] for r in recs], dtype=bool)
        k = int(stable.sum())
        s = {"name": ctrl.name, "scenario": ctrl.scenario, "law": "sign" if ctrl.law == LAW_SIGN else "linear",
             "stable": k, "samples": n, "fraction_stable": k / n, "fraction_stable_95ci": list(_wilson(k, n))}
        alphas = [r["loops"][cid].get("disk_alpha") for r in recs]
        if ctrl.law != LAW_SIGN and all(a is not None for a in alphas):
            a = np.asarray(alphas, dtype=float)
            s["disk_alpha"] = {"min": float(a.min()), "p05": _quantile(a, 0.05), "median": _quantile(a, 0.5),
                               "max": float(a.max())}
            s["fraction_alpha_ge_gate"] = float(np.mean(a >= GATE_ALPHA))
            # A stable loop without a gain crossover has an infinite delay margin (null in the records).
            d = np.array([math.inf if r["loops"][cid]["delay_margin_samples"] is None else
                          r["loops"][cid]["delay_margin_samples"] for r in recs], dtype=float)
            s["delay_margin_samples"] = {"min": _finite(d.min()), "p05": _finite(_quantile(d, 0.05)),
                                         "median": _finite(_quantile(d, 0.5))}
            s["fraction_meets_gate"] = float(np.mean(stable & (a >= GATE_ALPHA) & (d >= GATE_DELAY_SAMPLES)))
        out[cid] = s
    return out


def _quantile(x, q: float) -> float:
    """The empirical q-quantile (a value that occurred: no interpolation, which infinite margins would spoil)."""
    return float(np.quantile(np.asarray(x, dtype=float), q, method="inverted_cdf"))


def _wilson(k: int, n: int, z: float = 1.959963984540054):
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


# --------------------------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------------------------

def _row(res: RunResult, cid: str) -> list:
    """The cells of one controller's summary: stable, nominal, alpha min / p5 / median, fraction alpha >= gate,
    delay margin p5, fraction meeting the gate."""
    s = res.summary[cid]
    cells = [f"{s['stable']}/{s['samples']} ({100 * s['fraction_stable']:.1f} %)",
             " / ".join(_nom(res.nominal[k][cid]) for k in ("design_mesh", "run_mesh"))]
    if s["law"] == "sign":
        return cells + ["-"] * 6       # the sign law: linear parts only, no margins (said under the table)
    d, dm = s["disk_alpha"], s["delay_margin_samples"]
    return cells + [f"{d['min']:.3f}", f"{d['p05']:.3f}", f"{d['median']:.3f}",
                    f"{100 * s['fraction_alpha_ge_gate']:.1f} %",
                    "inf" if dm["p05"] is None else f"{dm['p05']:.2f}", f"{100 * s['fraction_meets_gate']:.1f} %"]


_HEADS = ("stable", "nominal (case / run mesh)", "alpha min", "p5", "median", f"alpha>={GATE_ALPHA:g}",
          "delay p5", "gate")


def table_lines(res: RunResult) -> list:
    """The summary table (plain text, one controller per line)."""
    rows = [[cid, *_row(res, cid)] for cid in res.summary]
    heads = ["controller", *_HEADS]
    w = [max(len(str(r[i])) for r in [heads, *rows]) for i in range(len(heads))]
    fmt = lambda r: "  ".join(str(c).ljust(w[i]) if i < 3 else str(c).rjust(w[i])  # noqa: E731
                              for i, c in enumerate(r)).rstrip()
    return [fmt(heads), *[fmt(r) for r in rows],
            f"(disk margin alpha balanced, at the actuator input, an unstable loop counted as 0; delay margin in "
            f"samples; gate: stable, alpha >= {GATE_ALPHA:g} and delay >= {GATE_DELAY_SAMPLES:g} samples; CAVF: its sign "
            f"law is not linear, only its linear parts are checked, no margins)"]


def markdown(res: RunResult) -> str:
    st = res.settings
    sc = st["scatter"]
    b = st["bounds"]
    out = [f"# As-built scatter: {st['samples']} perturbed beams", "",
           f"Case: {st['case']} ({st['case_source']}). Seed {st['seed']}; controllers designed once on the nominal "
           f"beam ({st['options']['rate_hz']:g} Hz, truth plant up to {st['options']['truth_cutoff_hz']:g} Hz, "
           f"Kalman {st['options']['kalman_form']} form), each closed around every perturbed beam's own truth plant "
           f"(statically corrected; the loop broken at the actuator input). Mesh of the run: {st['run_elements']} "
           f"elements (the case's {st['case_elements']}, refined so that the patches can move in steps of "
           f"{1e3 * st['length_m'] / st['run_elements']:.3g} mm).", "",
           "| controller | stable (95 % interval) | nominal (case mesh / run mesh) | disk alpha min | p5 | median | "
           f"alpha >= {GATE_ALPHA:g} | delay margin p5 [samples] | gate (stable, alpha >= {GATE_ALPHA:g}, delay >= "
           f"{GATE_DELAY_SAMPLES:g}) |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for cid, s in res.summary.items():
        cells = _row(res, cid)
        lo, hi = s["fraction_stable_95ci"]
        cells[0] += f" ({100 * lo:.1f}-{100 * hi:.1f} %)"
        out.append("| " + " | ".join([cid, *cells]) + " |")
    out += ["", "An unstable loop counts as disk margin alpha = 0. CAVF's sign law is not linear: its row checks "
            "only the linear parts (the controller's own recursion and the open-loop plant), as codegen does.", "",
            *_unstable_lines(res),
            "## Scatter", "",
            "| quantity | distribution | bounds |", "| --- | --- | --- |",
            *[f"| {label} | normal, {100 * sc[key]:g} % sd, truncated at {sc['truncation']:g} sd | "
              f"x [{b[key][0]:.3f}, {b[key][1]:.3f}] |"
              for label, key in (("core Young's modulus E", "core_modulus"), ("core density", "core_density"),
                                 ("core thickness", "core_thickness"),
                                 ("each patch's stiffness cE (one factor on the matrix)", "piezo_modulus"),
                                 ("each patch's density", "piezo_density"),
                                 ("each patch's thickness", "piezo_thickness"))],
            f"| each truth mode's damping ratio | lognormal, median nominal, sd of ln {sc['damping_log']:g}, truncated "
            f"at {sc['truncation']:g} sd | "
            f"x [{b['damping_factor'][0]:.3f}, {b['damping_factor'][1]:.3f}] |",
            f"| each patch's position | uniform +-{1e3 * sc['position_m']:g} mm, snapped to the run's mesh | "
            f"[{1e3 * b['position_offset_m'][0]:g}, {1e3 * b['position_offset_m'][1]:g}] mm |", "",
            f"Every draw and every verdict is in robustness.json; the distributions in robustness.png. "
            f"Run: {res.elapsed_s:.1f} s on {res.jobs} process{'es' if res.jobs > 1 else ''}.", ""]
    return "\n".join(out)


def _unstable_lines(res: RunResult, limit: int = 30) -> list:
    """A section listing the unstable loops (sample, controller, the worst pole's frequency and nearest mode)."""
    bad = [(r["index"], cid, v) for r in res.samples for cid, v in r["loops"].items()
           if not v["stable"] and "unstable_pole_hz" in v]
    if not bad:
        return []
    out = ["## Unstable loops", "", "| sample | controller | largest pole radius | its angle [Hz] | nearest open-loop "
           "pole |", "| --- | --- | --- | --- | --- |"]
    out += [f"| {i} | {cid} | {v['max_radius']:.6f} | {v['unstable_pole_hz']:.1f} | {v['nearest_open_loop_pole']} |"
            for i, cid, v in bad[:limit]]
    if len(bad) > limit:
        out.append(f"| ... | {len(bad) - limit} more in robustness.json | | | |")
    return out + [""]


def _nom(rec: dict) -> str:
    txt = "stable" if rec["stable"] else "UNSTABLE"
    if rec.get("disk_alpha") is not None:
        txt += f", alpha {rec['disk_alpha']:.3f}"
    return txt


def result_json(res: RunResult) -> str:
    data = {"settings": res.settings, "nominal": res.nominal, "summary": res.summary, "samples": res.samples,
            "run": {"elapsed_s": res.elapsed_s, "jobs": res.jobs}}
    return json.dumps(data, indent=1, allow_nan=False) + "\n"


def plot_png(res: RunResult) -> bytes:
    """Left: the fraction stable per controller (95 % intervals); right: the empirical CDF of the disk margin of
    every linear controller, the gate alpha = 0.3 marked."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = list(res.summary)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.8))
    frac = np.array([res.summary[c]["fraction_stable"] for c in ids])
    ci = np.array([res.summary[c]["fraction_stable_95ci"] for c in ids])
    y = np.arange(len(ids))
    ax1.barh(y, 100 * frac, xerr=100 * np.abs(ci.T - frac), color=["C0" if res.summary[c]["law"] == "linear"
                                                                     else "C7" for c in ids], capsize=3)
    ax1.set_yticks(y, [c + (" (linear parts)" if res.summary[c]["law"] == "sign" else "") for c in ids])
    ax1.invert_yaxis()
    ax1.set_xlim(0, 100)
    ax1.set_xlabel("beams with a stable loop [%]")
    ax1.set_title(f"{res.settings['samples']} as-built beams")
    ax1.grid(alpha=0.3, axis="x")
    # colour per design, line style per scenario (CGVF's two scenarios are the same controller: the dashed line
    # lies on the solid one)
    names = list(dict.fromkeys(res.summary[c]["name"] for c in ids))
    for cid in ids:
        if res.summary[cid]["law"] != "linear":
            continue
        a = np.sort(np.array([r["loops"][cid]["disk_alpha"] for r in res.samples], dtype=float))
        ax2.step(a, np.arange(1, a.size + 1) / a.size * 100, where="post", label=cid,
                 color=f"C{names.index(res.summary[cid]['name'])}",
                 ls="-" if res.summary[cid]["scenario"] == "initial" else "--")
    ax2.axvline(GATE_ALPHA, color="k", ls=":", lw=1.5, label=f"gate alpha = {GATE_ALPHA:g}")
    ax2.set_xlabel("disk margin alpha (balanced; unstable = 0)")
    ax2.set_ylabel("beams with a margin <= alpha [%]")
    ax2.set_title("disk margin at the actuator input")
    ax2.set_ylim(0, 100)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def check_out(out) -> Path:
    """``--out``, refused before any work when it is a file or cannot be written (nothing is created here: the
    folder is made when the results are written)."""
    import tempfile

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RobustnessError("--out", str(out), "is a file, not a folder")
    if out.is_dir():
        try:
            fd, probe = tempfile.mkstemp(dir=out, prefix=".probe.")
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            raise RobustnessError("--out", str(out), f"cannot be written ({exc.strerror or exc})") from None
        return out
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise RobustnessError("--out", str(out), f"cannot be created ({parent} is not a writable folder)")
    return out


def write(res: RunResult, out) -> list:
    """Write robustness.md, .json, .png into ``out``: every file atomically, and if one write fails the ones
    already replaced in this call are put back, so the folder holds either the old set or the new one."""
    from ..fileio import atomic_write_bytes

    out = Path(out)
    files = {"robustness.json": result_json(res).encode("utf-8"), "robustness.md": markdown(res).encode("utf-8"),
             "robustness.png": plot_png(res)}
    old = {name: ((out / name).read_bytes() if (out / name).exists() else None) for name in files}
    written = []
    try:
        for name, data in files.items():
            atomic_write_bytes(out / name, data)
            written.append(name)
    except BaseException:
        for name in written:
            try:
                before = old[name]
                if before is None:
                    (out / name).unlink()
                else:
                    atomic_write_bytes(out / name, before)
            except OSError:
                pass
        raise
    return [out / n for n in files]


# --------------------------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------------------------

def default_jobs() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _int_arg(option: str, value, minimum: int, maximum: int | None = None) -> int:
    if isinstance(value, bool):
        raise RobustnessError(option, value, f"must be an integer >= {minimum}")
    try:
        v = int(value) if isinstance(value, (int, np.integer)) else int(str(value).strip(), 10)
    except ValueError:
        raise RobustnessError(option, value, f"must be an integer >= {minimum}") from None
    if v < minimum or (maximum is not None and v > maximum):
        rng = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise RobustnessError(option, value, f"must be an integer {rng}")
    return v


def check_arguments(samples, seed, jobs):
    """(samples, seed, jobs) as integers, or a RobustnessError naming the option."""
    samples = _int_arg("--samples", samples, 1, MAX_SAMPLES)
    seed = _int_arg("--seed", seed, 0, 2 ** 63 - 1)
    jobs = default_jobs() if jobs is None else _int_arg("--jobs", jobs, 1, 256)
    return samples, seed, jobs


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "robustness", help="Monte Carlo over as-built beams: every default controller on perturbed beams",
        description="Perturb the beam (moduli, densities and thicknesses of every layer, each mode's damping, the "
                    "patch positions), rebuild it from the FE model and close every default controller, designed "
                    "on the nominal beam, around its truth plant; fraction stable and disk margins per controller.")
    p.add_argument("--case", metavar="FILE", help="case file (TOML); default: the built-in case (the paper's beam)")
    # Integers are parsed here, not by argparse, so that a bad value is the command's one-line error.
    p.add_argument("--samples", metavar="N", default=DEFAULT_SAMPLES, help=f"perturbed beams (default {DEFAULT_SAMPLES})")
    p.add_argument("--seed", metavar="S", default=DEFAULT_SEED, help=f"seed of the draws (default {DEFAULT_SEED})")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT, help=f"output folder (default ./{DEFAULT_OUT})")
    p.add_argument("--jobs", metavar="J", default=None, help="worker processes (default: the cores available)")
    p.set_defaults(func=cmd_robustness)
    return p


def cmd_robustness(args) -> int:
    from .study import Progress

    samples, seed, jobs = check_arguments(args.samples, args.seed, args.jobs)
    out = check_out(args.out)
    res = run(args.case, samples, seed, jobs, progress=Progress(sys.stderr))
    paths = write(res, out)       # first: the results are kept even if the console goes away
    for line in table_lines(res):
        print(line)
    print(f"written: {', '.join(str(p) for p in paths)} ({res.elapsed_s:.1f} s, {jobs} process"
          f"{'es' if jobs > 1 else ''})")
    return 0
