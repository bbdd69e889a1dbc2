#!/usr/bin/env python3
"""Benchmark of `smartbeam identify`'s numerics: identification and updating of the built-in case's four modes
from 2000 frequency lines (issue 13: under 5 s), against scipy's plain least squares on the same data.

Command (from the repository root; BLAS pinned to one thread here with smartbeam.blas.single_thread, and said so in
the output)::

    python3 tools/bench_identify.py                    # table on stdout, JSON in bench_identify.json
    python3 tools/bench_identify.py --repeats 5 --out FILE.json

The measurement: tools/make_measurement.py's perturbed beam (core E -4 %, actuator coupling +8 %, damping
0.2-0.6 %, 1 % complex noise, 0.5 Hz sensor high-pass, 2000 lines from 2.0011 to 450.0013 Hz).

* ``ours``: ``smartbeam.measured.identify.identify`` (LSCF poles by sdypy-ema, the stabilisation diagram, the
  residues by linear least squares and the poles refined by variable projection), then
  ``smartbeam.measured.update.update`` (the FE parameters by bounded least squares);
* ``sdypy``: sdypy-ema's LSCF poles (the same stabilisation diagram) and its own LSFD
  (``sdypy.EMA.EMA.LSFD``: complex residues, a constant upper and a 1/omega^2 lower residual, lines unweighted),
  no refinement, no update (its residues are what the comparison is about);
* ``plain``: ``scipy.optimize.least_squares`` on the same rational form and the same weighting (every line over
  |H|), every parameter at once (poles, residues, residual terms: 34), from peak picking
  (``scipy.signal.find_peaks`` on the channels' summed magnitude, damping 1 %): the obvious alternative;
  then the same update.

Each time is the median of ``--repeats`` runs; the errors are against the perturbed beam's exact modes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import warnings
from dataclasses import replace

import numpy as np
import scipy
from benchutil import median_time, write_json  # tools/benchutil.py beside this script
from scipy.optimize import least_squares
from scipy.signal import find_peaks
from smartbeam.measured.identify import Identification, Mode, identify
from smartbeam.measured.synthetic import measure
from smartbeam.measured.update import update
from smartbeam.model.build import build
from smartbeam.blas import single_thread
from smartbeam.model.case import load_case

DAMPING = (0.006, 0.004, 0.002, 0.003)


def plain_identify(frf, n_modes: int = 4) -> Identification:
    """All parameters of the rational form by one scipy least_squares from peak picking (module docstring)."""
    f = frf.f_hz
    s = 2j * np.pi * f
    chans = list(frf.channels)
    total = sum(np.abs(h) / np.median(np.abs(h)) for h in frf.channels.values())
    pk, prop = find_peaks(np.log(total), prominence=0.5)
    pk = np.sort(pk[np.argsort(prop["prominences"])[::-1][:n_modes]])
    w0 = 2 * np.pi * f[pk]
    k, nc = w0.size, len(chans)
    wr = 2 * np.pi * f[-1] * 1.5

    def unpack(x):
        w, z = np.exp(x[:k]), x[k:2 * k]
        lin = x[2 * k:].reshape(nc, 2 * k + 3)
        return w, z, lin

    def model(x):
        w, z, lin = unpack(x)
        out = []
        for c in range(nc):
            h = np.zeros(f.size, complex)
            for i in range(k):
                den = s * s + 2 * z[i] * w[i] * s + w[i] ** 2
                h += (lin[c, 2 * i] + lin[c, 2 * i + 1] * s) / den
            h += lin[c, 2 * k] + lin[c, 2 * k + 1] * (wr * wr / (s * s + wr * wr) - 1) + lin[c, 2 * k + 2] / s
            out.append(h)
        return out

    def fun(x):
        r = []
        for h, hm in zip(model(x), frf.channels.values()):
            e = (h - hm) / np.abs(hm)
            r += [e.real, e.imag]
        return np.concatenate(r)

    x0 = np.concatenate([np.log(w0), np.full(k, 0.01), np.zeros(nc * (2 * k + 3))])
    sol = least_squares(fun, x0, method="trf", x_scale="jac")
    w, z, lin = unpack(sol.x)
    modes = tuple(Mode(float(w[i] / (2 * np.pi)), float(z[i]), 0.0, 0.0,
                       {c: float(lin[j, 2 * i]) for j, c in enumerate(chans)},
                       {c: float(lin[j, 2 * i + 1]) for j, c in enumerate(chans)},
                       {c: 0.0 for c in chans}) for i in np.argsort(w))
    res = {c: {"D": float(lin[j, 2 * k]), "sigma_D": 0.0, "R": float(lin[j, 2 * k + 1]), "f_R_hz": wr / (2 * np.pi),
               "L": float(lin[j, 2 * k + 2])} for j, c in enumerate(chans)}
    r = sol.fun
    return Identification(modes, res, np.zeros((0, 4)), {"rms_relative_misfit": float(np.sqrt(np.mean(r ** 2) * 2)),
                                                         "nfev": int(sol.nfev)}, (float(f[0]), float(f[-1])),
                          tuple(chans))


def errors(idn, f_true):
    fe = [abs(m.frequency_hz / f - 1) for m, f in zip(idn.modes, f_true)]
    ze = [abs(m.damping / z - 1) for m, z in zip(idn.modes, DAMPING)]
    return max(fe) if len(fe) == 4 else float("nan"), max(ze) if len(ze) == 4 else float("nan")


def constant_error(a: dict, true: dict) -> float:
    """The largest relative error of the modal constants over channels and modes."""
    return float(max(np.max(np.abs(np.asarray(a[c]) / true[c] - 1)) for c in true))


def sdypy_lsfd(frf):
    """sdypy-ema's LSFD at LSCF's poles: the modal constants a = -2 Re(r conj(p)) of its complex residues r."""
    from sdypy.EMA.EMA import LSFD

    raw = identify(frf, refine=False)
    poles = np.array([2 * np.pi * m.frequency_hz * (-m.damping + 1j * np.sqrt(1 - m.damping ** 2))
                      for m in raw.modes])
    H = np.vstack([frf.channels[c] for c in frf.channels])
    A = np.asarray(LSFD(poles, H, frf.f_hz, True, True, 0, frf.f_hz.size, "receptance")[0])
    return raw, {c: -2 * np.real(A[k] * np.conj(poles)) for k, c in enumerate(frf.channels)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default="bench_identify.json")
    a = p.parse_args(argv)
    c0 = load_case()
    truth = c0.with_changes(core_material=replace(c0.core_material, E=c0.core_material.E * 0.96),
                            patches=tuple(replace(q, coupling_scale=1.08 if q.role == "actuator" else 1.0)
                                          for q in c0.patches), damping=DAMPING)
    frf = measure(truth, 2.0011, 450.0013, 2000, noise=0.01, highpass_hz=0.5, seed=13)
    mm = build(truth).modal
    f_true = mm.frequencies_hz
    true = {"phi_s/phi_a": mm.c_sens * -mm.b_act, "w_tip/F": mm.t_tip * mm.f_tip}
    warnings.simplefilter("ignore")
    with single_thread():  # numpy's and scipy's OpenBLAS both (smartbeam.blas)
        identify(frf)  # imports and first-call costs out of the timings
        t_id, idn = median_time(lambda: identify(frf), a.repeats)
        t_up, upd = median_time(lambda: update(c0, idn), a.repeats)
        t_sd, (sraw, sconst) = median_time(lambda: sdypy_lsfd(frf), a.repeats)
        t_plain, pidn = median_time(lambda: plain_identify(frf), a.repeats)
        try:
            t_pup, _ = median_time(lambda: update(c0, pidn), a.repeats)
        except Exception:  # noqa: BLE001 - the plain fit may not give four modes to pair
            t_pup = float("nan")
    fe, ze = errors(idn, f_true)
    pfe, pze = errors(pidn, f_true)
    sfe, sze = errors(sraw, f_true)

    def consts(i):
        return {c: [m.a[c] for m in i.modes] for c in true}
    par = {q.name: q.value for q in upd.parameters}
    rows = {
        "ours": {"identify_s": t_id, "update_s": t_up, "total_s": t_id + t_up, "max_frequency_error": fe,
                 "max_damping_error": ze, "misfit": idn.fit["rms_relative_misfit"],
                 "max_constant_error": constant_error(consts(idn), true),
                 "core_E_error": par["core_E"] / truth.core_material.E - 1,
                 "actuator_error": par["coupling_scale.actuator"] / 1.08 - 1},
        "sdypy": {"identify_s": t_sd, "update_s": float("nan"), "total_s": float("nan"), "max_frequency_error": sfe,
                  "max_damping_error": sze, "misfit": float("nan"), "max_constant_error": constant_error(sconst, true)},
        "plain": {"identify_s": t_plain, "update_s": t_pup, "total_s": t_plain + t_pup, "max_frequency_error": pfe,
                  "max_damping_error": pze, "misfit": pidn.fit["rms_relative_misfit"], "nfev": pidn.fit["nfev"],
                  "max_constant_error": constant_error(consts(pidn), true)},
    }
    rows["ratio_identify_plain_over_ours"] = t_plain / t_id
    load = os.getloadavg()
    print(f"BLAS pinned to one thread (smartbeam.blas.single_thread, threadpoolctl); median of {a.repeats}; "
          f"{frf.n_lines} lines, {len(frf.channels)} channels, 4 modes; python {platform.python_version()}, numpy "
          f"{np.__version__}, scipy {scipy.__version__}, {os.cpu_count()} cpus, load average {load[0]:.1f}")
    print("method  identify [s]  update [s]  total [s]  max |df/f|  max |dzeta/zeta|  max |da/a|  misfit")
    for k in ("ours", "sdypy", "plain"):
        r = rows[k]
        print(f"{k:6s}  {r['identify_s']:12.3f}  {r['update_s']:10.3f}  {r['total_s']:9.3f}  "
              f"{r['max_frequency_error']:10.2e}  {r['max_damping_error']:16.2e}  {r['max_constant_error']:10.2e}  "
              f"{r['misfit']:.4f}")
    print(f"plain / ours (identification time): {rows['ratio_identify_plain_over_ours']:.2f}; "
          f"ours: core E error {rows['ours']['core_E_error']:+.2e}, actuator coupling error "
          f"{rows['ours']['actuator_error']:+.2e}; budget 5 s: {'met' if rows['ours']['total_s'] < 5 else 'MISSED'}")
    rows = json.loads(json.dumps(rows), parse_constant=lambda c: None)  # NaN -> null: JSON has no NaN
    write_json(a.out, {"command": " ".join(["python3", "tools/bench_identify.py", *sys.argv[1:]]),
                       "blas_threads": 1, "load_average_1min": load[0], "repeats": a.repeats, "lines": int(frf.n_lines), **rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
