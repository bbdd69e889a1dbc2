"""The ``smartbeam`` console command.

    smartbeam [study] [--case FILE] [--out DIR] [--duration S] [--seeds N] [--saturate] [--lqg-sensor-noise]
    smartbeam modes [--case FILE] [--json] [--plot FILE.png] [--electrode element-average|equipotential]
    smartbeam robustness [--case FILE] [--samples N] [--seed S] [--out DIR] [--jobs J]   (smartbeam.studies.robustness)
    smartbeam identify FILE [--case FILE] [--out DIR]                                    (smartbeam.measured)
"""

from __future__ import annotations

import argparse
import errno
import gc
import importlib
import json
import math
import os
import signal
import sys

from ..errors import InputError


MODES_SCHEMA_VERSION = 1   # `smartbeam modes --json`: bump when a key changes meaning or unit


def _modes_report(case_path, electrode=None):
    from dataclasses import replace

    from ..model.build import build
    from ..model.case import case_from_dict, case_source, parse_case_bytes

    source = "<built-in paper.toml>" if case_path is None else str(case_path)
    from ..model.modal import solve_modes
    from ..model.statics import fe_statics, modal_statics

    data, _ = case_source(case_path)   # read once: these bytes are both the model's and the hash's
    case = case_from_dict(parse_case_bytes(data, source), source=source)
    if electrode is not None:  # every sensor patch with this electrode model instead of the case's
        case = case.with_changes(patches=tuple(replace(p, electrode=electrode) if p.role == "sensor" else p
                                               for p in case.patches))
    bm = build(case)
    fe_st = fe_statics(bm.fe)
    md_st = modal_statics(bm.modal)
    lowest = solve_modes(bm.fe, count=max(2 * bm.case.modes, 8))
    from .. import provenance

    ih = provenance.input_hash("smartbeam-modes-inputs-v1", data, "options", {"electrode": electrode})
    return bm, {
        **provenance.stamp(MODES_SCHEMA_VERSION, ih),
        "case": bm.case.name,
        "source": bm.case.source,
        "reduction": bm.case.reduction,
        "sensor_electrode": [p.electrode for p in bm.case.patches if p.role == "sensor"],
        "elements": bm.case.elements,
        "dofs": bm.fe.n_dof,
        "frequencies_hz": bm.modal.frequencies_hz.tolist(),
        "damping_ratios": bm.modal.zeta.tolist(),
        "modal_tip": bm.modal.t_tip.tolist(),
        "modal_actuator": (-bm.modal.b_act).tolist(),
        "modal_sensor": bm.modal.c_sens.tolist(),
        "lowest_modes": [{"frequency_hz": float(f), "kind": "flexural" if k else "extensional/other",
                          "transverse_fraction": float(t)}
                         for f, k, t in zip(lowest.frequencies_hz, lowest.flexural, lowest.transverse_fraction)],
        "static": {
            "fe": {"tip_compliance_m_per_n": fe_st.tip_compliance, "sensor_v_per_mm": fe_st.sensor_v_per_mm,
                   "tip_m_per_v": fe_st.tip_per_volt},
            "modal": {"tip_compliance_m_per_n": md_st.tip_compliance, "sensor_v_per_mm": md_st.sensor_v_per_mm,
                      "tip_m_per_v": md_st.tip_per_volt},
        },
    }


def _print_modes(rep):
    print(f"{rep['case']}  ({rep['source']}; {rep['elements']} elements, {rep['dofs']} DoFs, "
          f"{rep['reduction']}-beam constants, sensor electrode {', '.join(rep['sensor_electrode'])})")
    print()
    print(" mode   f [Hz]    zeta    tip [m/sqrt(kg)]  actuator [N/V/sqrt(kg)]  sensor [V/(m sqrt(kg))]")
    for i, f in enumerate(rep["frequencies_hz"]):
        print(f" {i + 1:4d} {f:9.3f}  {rep['damping_ratios'][i]:6.4f}  {rep['modal_tip'][i]:+16.5e}  "
              f"{rep['modal_actuator'][i]:+22.5e}  {rep['modal_sensor'][i]:+22.5e}")
    print()
    print(" lowest modes of the FE model:")
    for m in rep["lowest_modes"]:
        print(f"   {m['frequency_hz']:10.3f} Hz  {m['kind']:<18s} (transverse kinetic energy {m['transverse_fraction']:.3f})")
    print()
    st = rep["static"]
    print("                                 full FE        modal model")
    print(f" tip compliance [mm/N]      {st['fe']['tip_compliance_m_per_n'] * 1e3:12.5f}   {st['modal']['tip_compliance_m_per_n'] * 1e3:12.5f}")
    print(f" sensor [V per mm of tip]   {st['fe']['sensor_v_per_mm']:12.5f}   {st['modal']['sensor_v_per_mm']:12.5f}")
    print(f" tip per actuator volt [um/V]{st['fe']['tip_m_per_v'] * 1e6:11.5f}   {st['modal']['tip_m_per_v'] * 1e6:12.5f}")


def _plot_modes(bm, path):
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..model.element import W0

    idx = bm.fe.dof_index[:, W0]
    x = bm.fe.x_nodes * 1e3
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i in range(bm.modal.n_modes):
        w = np.where(idx >= 0, bm.modal.shapes[np.maximum(idx, 0), i], 0.0)
        ax.plot(x, w / np.max(np.abs(w)), label=f"mode {i + 1}: {bm.modal.frequencies_hz[i]:.2f} Hz")
    for p in bm.case.patches:
        ax.axvspan(p.start * 1e3, p.end * 1e3, alpha=0.15, color="C3" if p.role == "actuator" else "C2")
    ax.set_xlabel("x from the clamp [mm]")
    ax.set_ylabel("transverse displacement (normalised)")
    ax.set_title("Flexural modes (shaded: piezoelectric patches)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    from ..fileio import atomic_savefig

    atomic_savefig(fig, path)
    plt.close(fig)


def cmd_modes(args) -> int:
    if args.plot and not args.plot.lower().endswith(".png"):
        raise InputError(f"--plot {args.plot}: the mode shapes are written as PNG; give a FILE.png")
    if args.plot:
        parent = os.path.dirname(os.path.abspath(args.plot))
        if not os.path.isdir(parent):  # a plot goes into an existing folder; a typo must not create one
            raise InputError(f"--plot {args.plot}: the folder {parent} does not exist")
    bm, rep = _modes_report(args.case, args.electrode)
    # JSON has no NaN or infinity: a non-finite figure is an error here, never "NaN" in the output.
    text = json.dumps(rep, indent=2, allow_nan=False) if args.json else None
    if args.plot:
        _plot_modes(bm, args.plot)
    if args.json:
        print(text)
    else:
        _print_modes(rep)
        if args.plot:
            print(f"\n mode shapes written to {args.plot}")
    return 0


def cmd_study(args) -> int:
    import time
    from dataclasses import replace

    from ..control.studyconfig import study_config
    from ..model.build import build
    from ..report.study import check_output_folder, write_report
    from ..progress import Progress
    from ..studies.study import reduction_sensitivity, run_study

    t0 = time.perf_counter()
    check_output_folder(args.out)  # refuse a bad --out before minutes of work, not after
    progress = Progress(sys.stderr)
    bm = build(args.case)
    cfg = study_config(bm.case)
    if args.seeds is not None:
        if args.seeds < 2:
            raise InputError(f"--seeds {args.seeds}: must be an integer >= 2 (a spread needs two records)")
        cfg = replace(cfg, seeds=args.seeds)
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise InputError(f"--duration {args.duration!r}: must be a finite number of seconds > 0")
        cfg = replace(cfg, duration=float(args.duration))
    if args.duration is not None or args.seeds is not None:
        # Both options together: --duration 1000 --seeds 2 is two records, whatever the case's seeds.
        cfg.check_size("--duration" if args.duration is not None else "--seeds")
    if args.saturate or args.lqg_sensor_noise:
        cfg = replace(cfg, saturate=cfg.saturate or args.saturate,
                      lqg_sensor_noise=cfg.lqg_sensor_noise or args.lqg_sensor_noise)
    progress(f"model: {bm.case.elements} elements, {bm.fe.n_dof} DoFs, modes at "
             + ", ".join(f"{f:.2f}" for f in bm.modal.frequencies_hz) + " Hz")
    res = run_study(bm, cfg, progress)
    extra = {"case_name": bm.case.name, "case_source": bm.case.source, "reduction": bm.case.reduction,
             "damping": list(bm.modal.zeta), "builtin": args.case is None}
    extra["reduction_sensitivity"] = reduction_sensitivity(bm, cfg)
    progress("beam-reduction sensitivity (narrow vs wide constants)")
    from ..studies.realbeam import real_beam

    extra["real_beam"] = real_beam(bm, cfg, res.metrics, progress)
    extra["t0"] = t0  # the report states the run time with its figures
    from ..model.case import case_source
    from ..report.study import study_input_hash

    extra["input_hash"] = study_input_hash(case_source(args.case)[0], cfg)
    out = write_report(res, args.out, extra, progress)
    _print_study_table(res.metrics)
    print(f"report written to {out / 'report.md'} (results.json, figures beside it) in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


def _print_study_table(m: dict) -> None:
    """The console summary, each column saying how its number was obtained: settling from the simulated record,
    standard deviations stationary (exact from the Lyapunov equation; * from long records for the switching
    CAVF), the first-resonance reduction exact (analytic receptance) and estimated (2 s FFTs, as the paper and
    the comparison chart)."""
    print("loop     settle 5% [s]  tip std [mm]  voltage std [V]  reduction [dB]  reduction [dB]")
    print("         simulated      stationary    stationary       exact           estimated (FFT)")
    for name in m:
        r = m[name]
        est = "*" if "stationary_estimate" in r else " "
        exact = r.get("first_mode_reduction_db") if r.get("first_mode_reduction_method") == "exact" else None
        red_e = r.get("first_mode_reduction_db_estimated")
        ts = r["settling_5pct_s"]
        ts = f"{ts:13.3f}" if math.isfinite(ts) else f"{'> record':>13s}"  # not settled within the record
        print(f"{name:7s}  {ts}  {r['tip_std_mm']:11.3f}{est}  {r['voltage_std_v']:14.1f}{est}  "
              f"{'' if exact is None else f'{exact:14.1f}':>14s}  {'' if red_e is None else f'{red_e:14.1f}':>14s}")
    if any("stationary_estimate" in r for r in m.values()):
        print("(* from long records: a switching loop has no Lyapunov equation; CAVF's reduction is estimated only)")


_STUDY_OPTIONS = (  # (flag, dest, argparse keywords): the study's options, also accepted before a subcommand
    ("--case", "case", dict(metavar="FILE", help="case file (TOML); default: the built-in case (the paper's beam)")),
    ("--out", "out", dict(metavar="DIR", default="smartbeam-report", help="report folder (default ./smartbeam-report)")),
    ("--duration", "duration", dict(type=float, metavar="S", help="length of the white-noise records [s] (default 2)")),
    ("--seeds", "seeds", dict(type=int, metavar="N", help="number of white-noise records (default 20)")),
    ("--saturate", "saturate", dict(action="store_true", help="clip every loop at the voltage limit (300 V)")),
    ("--lqg-sensor-noise", "lqg_sensor_noise",
     dict(action="store_true", help="add the Kalman design's sensor noise to the LQG loops' measurement")),
)
_LEADING = "leading_"   # dest prefix of an option given before the subcommand


def _add_study_args(p, leading: bool = False):
    for flag, dest, kw in _STUDY_OPTIONS:
        if leading:  # kept apart from the subcommand's own (argparse lets a subcommand's defaults overwrite them)
            kw = {**kw, "dest": _LEADING + dest, "default": argparse.SUPPRESS}
        p.add_argument(flag, **kw)


def _apply_leading_options(parser, sub, args) -> None:
    """An option given before the subcommand (``smartbeam --case mine.toml codegen``) is applied to the
    subcommand when it has that option and was not given it again differently; otherwise it is refused (exit 2),
    never silently dropped."""
    leading = {k[len(_LEADING):]: v for k, v in vars(args).items() if k.startswith(_LEADING)}
    for k in leading:
        delattr(args, _LEADING + k)
    flags = {dest: flag for flag, dest, _ in _STUDY_OPTIONS}
    cmd = args.command
    for dest, value in leading.items():
        if cmd is None:
            setattr(args, dest, value)
            continue
        subparser = sub.choices[cmd]
        if not any(a.dest == dest for a in subparser._actions):
            parser.error(f"{flags[dest]} is not an option of 'smartbeam {cmd}' (it is the study's)")
        current = getattr(args, dest)
        if current != subparser.get_default(dest) and current != value:
            parser.error(f"{flags[dest]} given twice, before and after '{cmd}', with different values")
        setattr(args, dest, value)


# Commands whose parser lives with their code: (module, the one-line summary `smartbeam --help` shows; the same
# words as the module's own add_parser, checked by tests/test_cli_traps.py).
COMMAND_MODULES = {
    "codegen": ("..codegen.command", "discretise the controllers at a fixed rate and write the firmware's C headers"),
    "robustness": ("..studies.robustness", "Monte Carlo over as-built beams: every default controller on perturbed beams"),
    "sweep": ("..studies.sweep", "design-space sweep: where the patch pair goes and how long it is"),
    "identify": ("..measured.command", "identify a measured beam's modes and write an updated case"),
}
_ALL = object()
_VALUED = {flag for flag, _, kw in _STUDY_OPTIONS if kw.get("action") != "store_true"}


def _chosen_command(argv):
    """The subcommand named on the command line (skipping the leading options' values), or None."""
    skip = False
    for tok in argv:
        if skip:
            skip = False
        elif tok in _VALUED:
            skip = True
        elif not tok.startswith("-"):
            return tok
    return None


def build_parser(argv=None, full: bool = False) -> argparse.ArgumentParser:
    """The command's parser; the subcommand named in ``argv`` (or every one, ``full``) with all its options,
    the others by name only, so that ``smartbeam --help`` and ``smartbeam modes`` load no command they do not run."""
    if full:
        argv = _ALL
    from .._version import __version__

    p = argparse.ArgumentParser(prog="smartbeam", description="Active vibration control of smart piezoelectric beams.")
    p.add_argument("--version", action="version", version=f"smartbeam {__version__}")
    _add_study_args(p, leading=True)
    p.set_defaults(func=cmd_study, **{dest: kw.get("default", False if kw.get("action") == "store_true" else None)
                                      for _, dest, kw in _STUDY_OPTIONS})
    sub = p.add_subparsers(dest="command")
    p._smartbeam_sub = sub  # type: ignore[attr-defined]  # a private attribute for _apply_leading_options
    chosen = _ALL if argv is _ALL else _chosen_command(sys.argv[1:] if argv is None else argv)
    for name, (module, summary) in COMMAND_MODULES.items():
        if name == chosen or chosen == _ALL:
            importlib.import_module(module, __package__).add_parser(sub)
        else:  # only named in the list: its module (numpy, scipy, python-control) loads when it runs
            sub.add_parser(name, help=summary, add_help=False)
    st = sub.add_parser("study", help="run the control study and write the report (the default command)")
    _add_study_args(st)
    st.set_defaults(func=cmd_study)
    m = sub.add_parser("modes", help="natural frequencies, modal participations and static figures")
    m.add_argument("--case", metavar="FILE", help="case file (TOML); default: the built-in case (the paper's beam)")
    m.add_argument("--json", action="store_true", help="print one JSON object")
    m.add_argument("--plot", metavar="FILE.png", help="write the mode shapes as a PNG")
    m.add_argument("--electrode", choices=("element-average", "equipotential"),
                   help="sensor electrode model for this run (default: the case's)")
    m.set_defaults(func=cmd_modes)
    return p


EXIT_BAD_INPUT = 2
EXIT_REFUSED = 3    # a result refused by a check (the margin gate): RefusedError
EXIT_INTERNAL = 70  # sysexits' EX_SOFTWARE: a bug of smartbeam, not the user's input
EXIT_TERMINATED = 128 + signal.SIGTERM
EXIT_BROKEN_PIPE = 128 + 13  # SIGPIPE's status: the output's reader closed it


def _is_bad_input(exc: BaseException) -> bool:
    """Bad input is decided by the error's type (:mod:`smartbeam.errors`), never by where it was raised: an
    :class:`~smartbeam.errors.InputError` (a case field, an option, a file), or an OSError on a named path
    (a file given on the command line that cannot be read or written).  Anything else is a bug of ours."""
    from ..errors import InputError

    if isinstance(exc, InputError):
        return True
    if isinstance(exc, OSError) and exc.errno in _FULL:
        return True  # a full disk or the file-size limit: the machine's state, not a bug
    return isinstance(exc, OSError) and getattr(exc, "filename", None) is not None


_FULL = {errno.ENOSPC: "the file system is full", errno.EFBIG: "the file-size limit (ulimit -f) was reached",
         errno.EDQUOT: "the disk quota is used up"}


def _os_message(exc: OSError) -> str:
    """One line for an OSError: the file (when known), what failed, and for a full disk or a file-size limit,
    that nothing was half-written (every writer writes beside its target and renames at the end)."""
    where = f"{exc.filename}: " if exc.filename is not None else ""
    if exc.errno in _FULL:
        return (f"writing failed: {where}{exc.strerror} ({_FULL[exc.errno]}); nothing was replaced: the old "
                "output, if any, is as it was")
    return f"{where}{exc.strerror}"


def _internal_error(exc: BaseException) -> int:
    """One line naming the bug, and the traceback kept in a file for the report."""
    import tempfile
    import traceback

    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    try:
        fd, path = tempfile.mkstemp(prefix="smartbeam-internal-error-", suffix=".txt")
        with os.fdopen(fd, "w") as fh:
            fh.write(f"smartbeam {' '.join(sys.argv)}\n\n{text}")
        where = f"the traceback is in {path}"
    except OSError:
        where = "the traceback follows"
        print(text, file=sys.stderr)
    msg = str(exc).splitlines()[0] if str(exc) else ""
    print(f"smartbeam: internal error (a bug of smartbeam, not of your input): {type(exc).__name__}: {msg}; "
          f"{where}; please report it", file=sys.stderr)
    return EXIT_INTERNAL


def _on_sigterm(signum, frame):
    # As SIGINT does: unwind, so that every "except BaseException" clean-up (temporary report folders,
    # half-written headers) runs before the process ends, with the exit status the signal would have given.
    raise SystemExit(128 + signum)


# Every signal whose default ends the process and that Python lets a handler catch (SIGINT is KeyboardInterrupt;
# SIGPIPE and SIGXFSZ Python ignores, so a write fails with an OSError instead). A kill -9 cannot be caught: the
# next writer removes what it left (smartbeam.folders.sweep_stale).
_CLEANUP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2",
                                                      "SIGALRM", "SIGVTALRM", "SIGPROF", "SIGXCPU")
                         if hasattr(signal, n))


# CPython's cyclic collector runs a generation-0 pass every 700 net allocations.  A report builds ~10^6
# short-lived matplotlib artists, ticks and texts: at the default thresholds its passes (378 young, 34 middle, 3
# full) take 0.27-0.28 s of the report's CPU, 0.16-0.19 s in the 8 passes of these (timed with gc.callbacks).
# A command raises them for its run (garbage cycles are still collected, in fewer, larger passes) and restores
# them after: the thresholds are the process's, and main() is the command line's entry, not a library call.
_GC_THRESHOLD = (50_000, 20, 100)


def main(argv=None) -> int:
    """Exit codes: 0 done; 2 bad input (one line naming the field or option); 3 a result refused
    (:class:`~smartbeam.errors.RefusedError`: a loop below the gate); 70 an internal error (a bug: the traceback
    is saved for the report); 130 interrupted, 141 the output's reader closed the pipe (quietly), 143
    terminated."""
    from ..blas import pin_kernel

    pin_kernel()  # before numpy loads: the same BLAS kernel, the same header bytes, on every x86-64 machine
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    _apply_leading_options(parser, parser._smartbeam_sub, args)  # type: ignore[attr-defined]  # set in build_parser
    previous = {}
    try:
        for sig in _CLEANUP_SIGNALS:
            previous[sig] = signal.signal(sig, _on_sigterm)
    except ValueError:  # not the main thread (an embedding application): its own signal handling stands
        pass
    gc_before = gc.get_threshold()
    try:
        gc.set_threshold(*_GC_THRESHOLD)
        return args.func(args)
    except KeyboardInterrupt:
        print("smartbeam: interrupted", file=sys.stderr)
        return 128 + signal.SIGINT
    except BrokenPipeError:
        # The reader went away (`smartbeam modes | head -1`): stop quietly, as a SIGPIPE'd program does; stdout
        # points at /dev/null so that the interpreter's final flush does not raise again.
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return EXIT_BROKEN_PIPE
    except MemoryError:
        print("smartbeam: error: out of memory: the input asks for more than this machine has", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001 - sorted into bad input and internal errors here, on purpose
        if os.environ.get("SMARTBEAM_DEBUG"):
            raise
        from ..errors import RefusedError

        if isinstance(exc, RefusedError):
            print(f"smartbeam: refused: {exc}", file=sys.stderr)
            return EXIT_REFUSED
        if _is_bad_input(exc):
            msg = str(exc)
            if isinstance(exc, OSError) and exc.strerror:
                msg = _os_message(exc)
            print(f"smartbeam: error: {msg}", file=sys.stderr)
            return EXIT_BAD_INPUT
        return _internal_error(exc)
    finally:
        gc.set_threshold(*gc_before)
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
