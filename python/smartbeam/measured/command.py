"""``smartbeam identify FILE [--case CASE] [--out DIR]``: a measured beam in, an updated case out.

Reads the measurement (:mod:`.frf`), identifies its modes (:mod:`.identify`), updates the case (:mod:`.update`)
and writes DIR/identification.json, DIR/updated.toml and DIR/identification.md with its figures
(:mod:`.report`).  The folder is assembled beside DIR and put in place whole, with a manifest: nothing is
half-written on failure, and a folder holding files the command did not write is refused before any work.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

DEFAULT_OUT = "smartbeam-identification"
MANIFEST_HEAD = "# smartbeam identify: the files this command wrote (a new run replaces exactly these)"


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("identify", help="identify a measured beam's modes and write an updated case",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("file", metavar="FILE", help="measurement: UFF58 (.uff/.unv), FRF CSV or time-record CSV")
    p.add_argument("--case", metavar="CASE", help="case file (TOML) to update; default: the built-in case")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT, help=f"output folder (default ./{DEFAULT_OUT})")
    p.add_argument("--band", metavar=("LO", "HI"), type=float, nargs=2, help="frequency band to use [Hz]")
    p.add_argument("--loop-seed", metavar="N", type=int,
                   help="the seed of the smartbeam-loop run that wrote FILE (its tip force is regenerated from it)")
    p.add_argument("--tip-mass", choices=("auto", "fit", "no"), default="auto",
                   help="fit a tip mass: when the data ask for it (default), always, never")
    p.set_defaults(func=run)
    return p


SCHEMA_VERSION = 1


def run(args) -> int:
    """The command; a bad measurement raises MeasurementError (an InputError: the CLI's exit 2)."""
    from .._version import __version__
    from ..fileio import atomic_write_text
    from ..model.case import (
        builtin_case_path,
        case_from_dict,
        load_case,
        parse_case_bytes,
        read_case_bytes,
    )
    from ..progress import Progress
    from ..provenance import input_hash, stamp
    from ..report.study import MANIFEST, check_output_folder, replace_folder
    from . import report
    from .frf import MeasurementError, read_measurement
    from .identify import identify
    from .response import check_scale
    from .update import dump_toml, isotropic_core, sha256, update, updated_case_dict

    t0 = time.perf_counter()
    say = Progress(sys.stderr)
    out = check_output_folder(args.out)  # refuse a bad --out before any work
    case_data = builtin_case_path().read_bytes() if args.case is None else read_case_bytes(args.case)
    case = load_case(args.case)
    try:
        meas_bytes = Path(args.file).read_bytes()
    except OSError as exc:
        raise MeasurementError(f"{args.file}: cannot be read ({exc.strerror})") from None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frf = read_measurement(args.file, loop_seed=args.loop_seed)
        if args.band:
            lo, hi = args.band
            if not 0 <= lo < hi:
                raise MeasurementError(f"--band {lo:g} {hi:g}: need 0 <= LO < HI")
            frf = frf.band(lo, hi)
            if frf.n_lines < 16:
                raise MeasurementError(f"--band {lo:g} {hi:g}: {frf.n_lines} lines of {args.file} in it")
        say(f"read {frf.n_lines} lines, {frf.f_hz[0]:g}-{frf.f_hz[-1]:g} Hz, channels {', '.join(frf.channels)}")
        check_scale(frf, case)
        idn = identify(frf)
        say("modes " + ", ".join(f"{m.frequency_hz:.3f} Hz (zeta {m.damping:.4f})" for m in idn.modes))
        upd = update(case, idn, tip_mass=args.tip_mass)
        say("updated: " + ", ".join(f"{p.name} {p.value:.5g}" for p in upd.parameters if p.status == "fitted"))
    for w in caught:
        print(f"smartbeam: warning: {w.message}", file=sys.stderr)
    command = "smartbeam identify " + " ".join(sys.argv[2:] if len(sys.argv) > 2 and sys.argv[1] == "identify"
                                               else [str(args.file)])
    provenance = {"tool": f"smartbeam {__version__} identify", "measurement": os.path.basename(str(args.file)),
                  "measurement_sha256": sha256(meas_bytes),
                  "original_case": "<built-in paper.toml>" if args.case is None else os.path.basename(args.case),
                  "original_case_sha256": sha256(case_data), "method": idn.fit["method"],
                  "fitted": [p.name for p in upd.parameters if p.status == "fitted"]}
    original = parse_case_bytes(case_data, case.source)
    toml = dump_toml(updated_case_dict(original, upd, provenance),
                     header="A smartbeam case updated to a measurement by `smartbeam identify` ([provenance] below).\n"
                            "SI units; the schema is smartbeam.model.case's.")
    check = case_from_dict(parse_case_bytes(toml.encode("utf-8"), "updated.toml"), source="updated.toml")
    u = upd.case
    same = (isotropic_core(check).E == isotropic_core(u).E and check.tip_mass == u.tip_mass
            and check.damping == u.damping and [p.coupling_scale for p in check.patches] ==
            [p.coupling_scale for p in u.patches] and check.modes == u.modes and check.elements == u.elements)
    if not same:
        raise RuntimeError("the updated case file does not read back as the updated case")
    # The inputs of the numbers: the case's bytes, the measurement's hash and the options that change them.
    config = {"measurement_sha256": provenance["measurement_sha256"], "band": args.band, "loop_seed": args.loop_seed,
              "tip_mass": args.tip_mass}
    res = {**stamp(SCHEMA_VERSION, input_hash("smartbeam-identify-inputs-v1", case_data, "identify", config)),
           **report.clean_json(report.results(frf, idn, upd, provenance, "updated.toml",
                                              warned=[str(w.message) for w in caught]))}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        atomic_write_text(tmp / "updated.toml", toml)
        atomic_write_text(tmp / "identification.json", json.dumps(res, indent=1, allow_nan=False) + "\n")
        report.plot_frf(frf, case, upd.case, tmp / report.FRF_FIGURE)
        report.plot_stabilisation(frf, idn, tmp / report.STAB_FIGURE)
        atomic_write_text(tmp / "identification.md", report.markdown(frf, idn, upd, res, command))
        names = sorted(p.name for p in tmp.iterdir()) + [MANIFEST]
        atomic_write_text(tmp / MANIFEST, "\n".join([MANIFEST_HEAD, *sorted(set(names))]) + "\n")
        replace_folder(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(f"identification written to {out / 'identification.md'} (identification.json, updated.toml beside it) "
          f"in {time.perf_counter() - t0:.1f} s")
    return 0
