"""Model updating: the case's uncertain parameters fitted to the identified modes, and the updated case file.

Parameters (absolute values, bounded):

    core_E           the core's Young's modulus [Pa]                      (0.5 .. 2) x the case's
    coupling_scale   each patch's factor on e31, e15 (case.Patch)         0.5 .. 2
    tip_mass         a point mass on the tip [kg] (case.Case)             0 .. 20 % of the beam's mass
    damping          each identified mode's ratio: the identified one (the FE model has no damping to fit)

Data (each identified mode paired with the nearest model mode): the natural frequencies, the modal constants
``a`` of every channel (:mod:`smartbeam.measured.identify`; the model's c_i (-b_i), t_i f_i, c_i f_i) and each
channel's feedthrough D (the model's static correction of the modes it keeps).  Residuals are relative, each over
its standard deviation: the identification's, with a floor for what the FE model cannot be expected to match
(``FLOORS``: 0.1 % in frequency, 1 % in a modal constant, 3 % in a feedthrough).  scipy ``least_squares``
(trust-region reflective, bounds) on the FE model built by :func:`smartbeam.model.build.build` for each trial; the
parameters' standard deviations from the Jacobian, (J^T J)^-1 scaled by the reduced chi^2 when it exceeds 1.

What the data decide:
* phi_s/phi_a alone gives (nearly) the product of the two patches' couplings; the sensor's own scale is separable
  only through its small open-circuit stiffening, or by a phi_s/F channel.  When its standard deviation exceeds
  ``MAX_SIGMA`` (relative) it is held at the case's value and the product is the actuator's: said in ``notes``.
* The tip mass is fitted only when adding it lowers chi^2 by more than ``TIP_MASS_DCHI2`` and it exceeds three
  standard deviations (the data ask for it); a bond's loss of coupling shows as a coupling scale below 1.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from ..model.build import build
from ..model.case import Case, CaseError
from ..model.materials import Isotropic, Piezo
from ..model.statics import fe_static_gains, static_correction
from .identify import Identification

FLOORS = {"frequency": 1e-3, "constant": 1e-2, "feedthrough": 3e-2}
MAX_SIGMA = 0.02
TIP_MASS_DCHI2 = 9.0
_OUT = {"phi_s/phi_a": (0, 0), "w_tip/F": (1, 1), "phi_s/F": (0, 1)}


@dataclass(frozen=True)
class Parameter:
    name: str
    value: float
    sigma: float
    original: float
    unit: str
    status: str  # "fitted", "held", "identified"


@dataclass(frozen=True)
class Update:
    """The updated case, its parameters, the residual per mode, the fit's figures and notes."""

    case: Case
    parameters: tuple
    per_mode: tuple
    fit: dict
    notes: tuple
    pairs: tuple


def isotropic_core(case: Case) -> Isotropic:
    """The case's core material, which the update fits by its Young's modulus: it must be isotropic.

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    Isotropic
        The core's material.

    Raises
    ------
    CaseError
        A piezoelectric core (``beam.core.material``).
    """
    core = case.core_material
    if not isinstance(core, Isotropic):
        raise CaseError("beam.core.material", core.name, "the model update fits an isotropic core's E: this core "
                        "is piezoelectric")
    return core


def _beam_mass(case: Case) -> float:
    m = case.length * case.width * case.core_thickness * case.core_material.rho
    return m + sum(p.length * case.width * p.thickness * p.material.rho for p in case.patches)


def _apply(case: Case, names, x) -> Case:
    v = dict(zip(names, x))
    core: Isotropic | Piezo = case.core_material
    if "core_E" in v:
        core = replace(isotropic_core(case), E=float(v["core_E"]))
    patches = tuple(replace(p, coupling_scale=float(v.get(f"coupling_scale.{p.name}", p.coupling_scale)))
                    for p in case.patches)
    return case.with_changes(core_material=core, patches=patches, tip_mass=float(v.get("tip_mass", case.tip_mass)))


def _model_targets(case: Case, n_model: int, channels):
    bm = build(case.with_changes(modes=n_model, damping=tuple(case.damping) + (case.residual_damping,) *
                                 max(0, n_model - len(case.damping))))
    mm = bm.modal
    const = {"phi_s/phi_a": mm.c_sens * -mm.b_act, "w_tip/F": mm.t_tip * mm.f_tip, "phi_s/F": mm.c_sens * mm.f_tip}
    return bm, mm.frequencies_hz, {c: const[c] for c in channels}


class _Problem:
    def __init__(self, case: Case, idn: Identification):
        self.case, self.idn = case, idn
        self.channels = idn.channels
        bm = build(case)
        f_model = bm.modal.frequencies_hz
        n_model = case.modes
        while f_model[-1] < 1.2 * max(m.frequency_hz for m in idn.modes) and n_model < 40:
            n_model += 2
            f_model = _model_targets(case, n_model, ())[1]
        self.n_model = n_model
        pairs = []
        for m in idn.modes:
            j = int(np.argmin(np.abs(np.log(f_model / m.frequency_hz))))
            if j in pairs:
                raise CaseError("<case>", case.name, f"two identified modes ({m.frequency_hz:.2f} Hz and another) "
                                f"pair with model mode {j + 1} ({f_model[j]:.2f} Hz): the case does not describe "
                                "the measured beam")
            pairs.append(j)
        self.pairs = tuple(pairs)
        self.kept = max(pairs) + 1  # model modes kept when comparing feedthroughs: those up to the last paired
        _, _, const = _model_targets(case, n_model, self.channels)
        for ch in self.channels:
            agree = [np.sign(m.a[ch]) == np.sign(const[ch][j]) for m, j in zip(idn.modes, pairs)]
            if sum(agree) < len(agree) / 2:
                from .frf import MeasurementError

                raise MeasurementError(f"{idn.fit.get('source', 'the measurement')}: channel {ch}: its modal "
                                       f"constants have the opposite sign to the case model's in "
                                       f"{len(agree) - sum(agree)} of {len(agree)} modes: a reversed cable, "
                                       "electrode or poling? (signs: smartbeam.model.assembly, +z up, phi = upper "
                                       "minus lower electrode)")

    def predict(self, c: Case):
        bm, f, const = _model_targets(c, self.n_model, self.channels)
        idx = list(self.pairs)
        kept = replace(bm.modal, omega=bm.modal.omega[:self.kept], zeta=bm.modal.zeta[:self.kept],
                       b_act=bm.modal.b_act[:self.kept], f_tip=bm.modal.f_tip[:self.kept],
                       c_sens=bm.modal.c_sens[:self.kept], t_tip=bm.modal.t_tip[:self.kept],
                       shapes=bm.modal.shapes[:, :self.kept], kinds=bm.modal.kinds[:self.kept])
        D = static_correction(bm.fe, kept)
        return f[idx], {ch: v[idx] for ch, v in const.items()}, {ch: D[_OUT[ch]] for ch in self.channels}, bm

    def residual(self, c: Case) -> np.ndarray:
        f, const, D, _ = self.predict(c)
        r = []
        for i, m in enumerate(self.idn.modes):
            sf = math.hypot(m.sigma_frequency_hz / m.frequency_hz, FLOORS["frequency"])
            r.append(math.log(f[i] / m.frequency_hz) / sf)
        for ch in self.channels:
            for i, m in enumerate(self.idn.modes):
                a = m.a[ch]
                sa = math.hypot(m.sigma_a[ch] / abs(a), FLOORS["constant"])
                r.append((const[ch][i] - a) / abs(a) / sa)
            d = self.idn.residuals[ch]
            if ch == "w_tip/F":
                continue  # the tip's feedthrough is a few 1e-4 of its static compliance: noise, not data
            sd = math.hypot(d["sigma_D"] / abs(d["D"]), FLOORS["feedthrough"])
            r.append((D[ch] - d["D"]) / abs(d["D"]) / sd)
        return np.array(r)


def _fit(prob: _Problem, names, x0, lo, hi):
    scale = np.maximum(np.abs(x0), 1e-3 * (hi - lo))

    def fun(u):
        return prob.residual(_apply(prob.case, names, u * scale))

    u0 = x0 / scale
    sol = least_squares(fun, u0, bounds=(lo / scale, hi / scale), method="trf",
                        diff_step=1e-6,  # type: ignore[arg-type]  # a scalar is documented; scipy-stubs wants an array
                        xtol=1e-8,
                        ftol=1e-8, gtol=1e-8)
    r = sol.fun
    dof = max(r.size - len(names), 1)
    chi2 = float(r @ r)
    jac = np.asarray(sol.jac)  # dense: no jac_sparsity given (scipy-stubs types it as possibly sparse)
    cov = np.linalg.pinv(jac.T @ jac) * max(1.0, chi2 / dof)
    sig = np.sqrt(np.maximum(np.diag(cov), 0.0)) * scale
    sd = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    corr = cov / np.outer(sd, sd)
    return sol.x * scale, sig, chi2, corr, int(sol.nfev), r, sol.jac


def update(case: Case, idn: Identification, tip_mass: str = "auto", progress=None) -> Update:
    """Fit ``case`` to ``idn`` (module docstring).  ``tip_mass``: "auto" (when the data ask for it), "fit" or
    "no"."""
    prob = _Problem(case, idn)
    notes = []
    act, sens = case.patch("actuator"), case.patch("sensor")
    names = ["core_E"]
    # Which channel sees which patch: the actuator's coupling only phi_s/phi_a, the sensor's phi_s/phi_a and
    # phi_s/F; w_tip/F neither (but for the sensor's open-circuit stiffening, far too small to fit it by).
    if "phi_s/phi_a" in idn.channels:
        names.append(f"coupling_scale.{act.name}")
    else:
        notes.append("no phi_s/phi_a channel: the actuator's coupling scale held at the case's value")
    if "phi_s/phi_a" in idn.channels or "phi_s/F" in idn.channels:
        names.append(f"coupling_scale.{sens.name}")
    else:
        notes.append("no sensor channel: the sensor's coupling scale held at the case's value")
    start = {"core_E": isotropic_core(case).E, f"coupling_scale.{act.name}": act.coupling_scale,
             f"coupling_scale.{sens.name}": sens.coupling_scale, "tip_mass": case.tip_mass}
    bound = {"core_E": (0.5 * isotropic_core(case).E, 2.0 * isotropic_core(case).E),
             f"coupling_scale.{act.name}": (0.5, 2.0), f"coupling_scale.{sens.name}": (0.5, 2.0),
             "tip_mass": (0.0, case.tip_mass + 0.2 * _beam_mass(case))}
    n_data = len(prob.residual(case))

    def run(nm, x_from=None):
        x0 = np.array([(x_from or {}).get(n, start[n]) for n in nm])
        lo = np.array([bound[n][0] for n in nm])
        hi = np.array([bound[n][1] for n in nm])
        return _fit(prob, nm, np.clip(x0, lo, hi), lo, hi)

    # The Jacobian at the case's values (relative steps): for the identifiability of the sensor's scale, which is
    # the design's, not the residual's (its standard deviation with the identification's uncertainties and the
    # floors), and for one Gauss-Newton step that starts the fit near its minimum (E -4 % is a step of
    # several of its standard deviations: from the case's values the trust region walks there in many).
    x0 = np.array([start[n] for n in names])
    sc = np.maximum(np.abs(x0), 1e-3)
    r0 = prob.residual(_apply(case, names, x0))
    J = np.column_stack([(prob.residual(_apply(case, names, x0 + 1e-6 * sc * e)) - r0) / 1e-6 for e in
                         np.eye(len(names))])
    nfev0 = 1 + len(names)
    sname = f"coupling_scale.{sens.name}"
    if sname in names and "phi_s/F" not in idn.channels and len(names) > 2:
        k = names.index(sname)
        sd = float(np.sqrt(max(np.linalg.pinv(J.T @ J)[k, k], 0.0)))
        if sd > MAX_SIGMA:
            names.remove(sname)
            J, x0, sc = np.delete(J, k, axis=1), np.delete(x0, k), np.delete(sc, k)
            notes.append(f"the sensor's coupling scale is not separable from the actuator's with these channels (its "
                         f"standard deviation would be {100 * sd:.2g} %): held at the case's value {start[sname]:g}, "
                         "the product fitted as the actuator's (a phi_s/F channel would split it)")
    while len(names) >= n_data:
        dropped = names.pop()
        J, x0, sc = J[:, :-1], x0[:-1], sc[:-1]
        notes.append(f"{dropped} held at the case's value: {n_data} data for {len(names) + 1} parameters")
    step = np.linalg.lstsq(J, -r0, rcond=None)[0] * sc
    x, sig, chi2, corr, nfev, rb, Jb = run(names, dict(zip(names, x0 + step)))
    nfev += nfev0
    tm_note = None
    if tip_mass != "no" and "w_tip/F" in idn.channels and len(names) + 1 < n_data:
        nm2 = names + ["tip_mass"]
        # Start from the fit without it and the mass the first mode's tip constant asks for: a point mass m on
        # the tip adds m t_1^2 to the unit modal mass, so a_1 = t_1^2 / (1 + m t_1^2) to first order (t_1^2
        # hardly depends on the modulus).  From m = 0 the trial stays in the minimum where a wrong modulus
        # stands in for the missing mass.
        # First the score test: the chi^2 a small positive tip mass would remove, from the base fit's Jacobian and
        # one more evaluation; the full fit only when that is worth it (most beams carry no mass).
        h = 1e-4 * _beam_mass(case)
        jm = (prob.residual(_apply(case, nm2, np.append(x, case.tip_mass + h))) - rb) / h
        nfev += 1
        jp = jm - Jb @ np.linalg.lstsq(Jb, jm, rcond=None)[0]
        dm = float(-(jp @ rb) / (jp @ jp)) if jp @ jp > 0 else 0.0
        predicted = float((jp @ rb) ** 2 / (jp @ jp)) if dm > 0 and jp @ jp > 0 else 0.0
        if tip_mass == "fit" or predicted > 0.5 * TIP_MASS_DCHI2:
            base = dict(zip(names, x))
            _, const0, _, _ = prob.predict(_apply(case, names, x))
            t2, a1 = float(const0["w_tip/F"][0]), float(idn.modes[0].a["w_tip/F"])
            m0 = float(np.clip((t2 / a1 - 1.0) / t2, 0.0, bound["tip_mass"][1])) if a1 > 0 else 0.0
            x2, sig2, chi22, corr2, nfev2, _, _ = run(nm2, {**base, "tip_mass": case.tip_mass + max(m0, dm, 0.0)})
            asks = chi2 - chi22 > TIP_MASS_DCHI2 and x2[-1] > 3 * sig2[-1]
            nfev += nfev2
            if tip_mass == "fit" or asks:
                names, x, sig, chi2, corr = nm2, x2, sig2, chi22, corr2
                tm_note = f"tip mass fitted: {x2[-1] * 1e3:.3g} +- {sig2[-1] * 1e3:.2g} g"
            else:
                tm_note = (f"tip mass not asked for by the data: it would be {x2[-1] * 1e3:.3g} +- "
                           f"{sig2[-1] * 1e3:.2g} g and lower chi^2 by {chi2 - chi22:.3g} (< {TIP_MASS_DCHI2:g} "
                           "or within 3 sigma)")
        else:
            tm_note = (f"tip mass not asked for by the data: a positive one would lower chi^2 by {predicted:.2g} at "
                       f"most (score test; < {0.5 * TIP_MASS_DCHI2:g})")
    if tm_note:
        notes.append(tm_note)
    # Written with 6 significant digits (damping 4): far below their standard deviations, and an updated case
    # that does not change in its last bits with the BLAS's summation order (codegen hashes the file).
    x = np.array([float(f"{v:.6g}") for v in x])
    new = _apply(case, names, x)
    # The identified damping of each paired model mode; the others keep the case's.
    damping = list(new.damping) + [new.residual_damping] * max(0, prob.kept - len(new.damping))
    for m, j in zip(idn.modes, prob.pairs):
        damping[j] = float(f"{m.damping:.4g}")
    new = new.with_changes(damping=tuple(damping[:max(len(new.damping), new.modes, prob.kept)]))
    f, const, _, bm = prob.predict(new)
    f0, _, _, bm0 = prob.predict(case)
    params = []
    for n in ("core_E", f"coupling_scale.{act.name}", f"coupling_scale.{sens.name}", "tip_mass"):
        unit = "Pa" if n == "core_E" else "kg" if n == "tip_mass" else "-"
        if n in names:
            k = names.index(n)
            params.append(Parameter(n, float(x[k]), float(sig[k]), float(start[n]), unit, "fitted"))
        else:
            params.append(Parameter(n, float(start[n]), 0.0, float(start[n]), unit, "held"))
    for m, j in zip(idn.modes, prob.pairs):
        params.append(Parameter(f"damping[{j}]", m.damping, m.sigma_damping,
                                float(case.damping[j]) if j < len(case.damping) else case.residual_damping, "-",
                                "identified"))
    per_mode = []
    for i, (m, j) in enumerate(zip(idn.modes, prob.pairs)):
        row = {"mode": j + 1, "measured_hz": m.frequency_hz, "original_hz": float(f0[i]), "updated_hz": float(f[i]),
               "frequency_error_pct": 100 * (f[i] / m.frequency_hz - 1)}
        for ch in idn.channels:
            row[f"constant_error_pct_{ch}"] = 100 * (const[ch][i] / m.a[ch] - 1)
        per_mode.append(row)
    G = fe_static_gains(bm.fe)
    G0 = fe_static_gains(bm0.fe)
    fit = {"chi2": chi2, "data": n_data, "parameters_fitted": len(names), "evaluations": nfev,
           "floors": dict(FLOORS),
           "correlation": {a: {b: float(corr[i, j]) for j, b in enumerate(names)} for i, a in enumerate(names)},
           "static": {}}
    for ch in idn.channels:
        meas = idn.static(ch)
        fit["static"][ch] = {"measured": meas, "original": float(G0[_OUT[ch]]), "updated": float(G[_OUT[ch]]),
                             "updated_error_pct": 100 * (float(G[_OUT[ch]]) / meas - 1)}
    return Update(case=new, parameters=tuple(params), per_mode=tuple(per_mode), fit=fit, notes=tuple(notes),
                  pairs=prob.pairs)


# ----------------------------------------------------------------------------------------------------------------
# The updated case file


def _key(k: str) -> str:
    return k if k and all(ch.isalnum() or ch in "-_" for ch in k) else '"' + k.replace('"', '\\"') + '"'


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        import json

        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dump_toml(data: dict, header: str = "") -> str:
    """TOML text of ``data`` (tables, arrays of tables, scalars and arrays of scalars; inline tables inside
    arrays).  Plain and deterministic: no third-party writer is needed for a case file."""
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]

    def table(d: dict, path: list):
        scal = {k: v for k, v in d.items() if not isinstance(v, dict) and not _is_aot(v)}
        if path and (scal or not d):  # a table of sub-tables only needs no header of its own
            lines.append("")
            lines.append("[" + ".".join(map(_key, path)) + "]")
        for k, v in scal.items():
            lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in d.items():  # sub-tables and arrays of tables in the file's own order
            if isinstance(v, dict):
                table(v, path + [k])
            elif _is_aot(v):
                for item in v:
                    lines.append("")
                    lines.append("[[" + ".".join(map(_key, path + [k])) + "]]")
                    for kk, vv in item.items():
                        lines.append(f"{_key(kk)} = {_value(vv)}")

    table(data, [])
    return "\n".join(lines).lstrip("\n") + "\n"


def _is_aot(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(t, dict) for t in v)


def updated_case_dict(original: dict, upd: Update, provenance: dict) -> dict:
    """The original case file's table with the updated values written in and a ``[provenance]`` table."""
    import copy

    d = copy.deepcopy(original)
    c = upd.case
    core = d["beam"]["core"]
    E = isotropic_core(c).E
    if isinstance(core.get("material"), dict):
        core["material"]["E"] = E
    else:
        m = isotropic_core(c)
        core["material"] = {"kind": "isotropic", "E": float(E), "nu": float(m.nu), "rho": float(m.rho)}
    if c.tip_mass > 0:
        d["beam"]["tip_mass"] = float(c.tip_mass)
    for p, pd in zip(c.patches, d.get("patches", [])):
        if p.coupling_scale != 1.0 or "coupling_scale" in pd:
            pd["coupling_scale"] = float(p.coupling_scale)
    d["modal"]["damping"] = [float(z) for z in c.damping]
    d["name"] = f"{c.name} (updated to a measurement)" if "updated to a measurement" not in c.name else c.name
    d["provenance"] = provenance
    return d


def sha256(data: bytes) -> str:
    return "sha256:" + hashlib.sha256(data).hexdigest()
