"""``smartbeam codegen``: discretise the controllers at a fixed rate and write the C headers of the firmware.

    smartbeam codegen [--case FILE] [--rate HZ] [--controllers NAMES] [--truth-cutoff HZ] [--out DIR]
                      [--designs rig|ladder|paper] [--kalman-detune X] [--delay-samples N] [--override-gate]
                      [--predictor] [--cgvf-corner HZ] [--c-step]

Writes ``smartbeam_<id>.h`` per controller and scenario, ``smartbeam_plant.h`` (the discrete truth plant) and
``smartbeam_generated.h`` (includes them all) into DIR, following firmware/GENERATED_HEADERS.md.

Order of work: load and validate every input, design and discretise, check every loop (refusing a loop that
is unstable with the design plant always, and a linear loop below the margin gate of smartbeam.analysis.margins on the
truth plant unless --override-gate: disk margin, delay margin, stability over the residual damping), generate
every header's text, read the text back and compare it with the numbers it came from, and only then write.
The folder is replaced as a whole (smartbeam.folders.write_folder: made beside it, swapped in with one rename,
under an advisory lock), so a failed or killed generation leaves the old set of headers as it was, and a second
codegen into the same folder at the same time is refused.  Unchanged files keep their modification time (a
build that depends on them is not redone).

The input hash is the sha256 of the case file's bytes (the built-in case's packaged file when no --case is
given) and of the design options in canonical JSON; the numbers are deterministic (fixed Lanczos start, BLAS
limited to one thread), so the same inputs give the same bytes.
"""

from __future__ import annotations

import argparse
import errno
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._version import __version__
from .. import provenance
from ..blas import single_thread
from ..discrete.contract import DEFAULT_RATE_HZ, DEFAULT_TRUTH_CUTOFF_HZ, Options
from ..errors import InputError, OptionError, RefusedError
from ..ids import CONTROLLER_IDS, ID_PARTS, LAW_SIGN, parse_controllers
from ..model.build import build
from ..model.case import case_source
from ..pipeline import DiscreteSet, discretise, enforce
from .headers import (
    HeaderMeta,
    array_sizes,
    controller_header,
    parse_header,
    plant_header,
    umbrella_header,
)

PLANT_FILE = "smartbeam_plant.h"
UMBRELLA_FILE = "smartbeam_generated.h"
DEFAULT_OUT = "smartbeam-headers"


def _case_from_bytes(data: bytes, path):
    """The case of exactly the bytes that are hashed (load_case's validation and messages)."""
    from ..model.case import case_from_dict, parse_case_bytes

    source = "<built-in paper.toml>" if path is None else str(path)
    return case_from_dict(parse_case_bytes(data, source), source=source)


def input_hash(data: bytes, opts: Options) -> str:
    """The header set's input hash (:func:`smartbeam.provenance.input_hash`): the case's bytes and the options."""
    return provenance.input_hash("smartbeam-codegen-inputs-v1", data, "options", opts.as_dict())


def canonical_command(case_name, opts: Options, ids, override_gate: bool, c_step: bool = False) -> str:
    """The command line that reproduces the generation (no output folder: it does not change the bytes)."""
    parts = ["smartbeam codegen"]
    if case_name is not None:
        parts.append(f"--case {case_name}")
    parts.append(f"--rate {opts.rate_hz:g}")
    parts.append(f"--truth-cutoff {opts.truth_cutoff_hz:g}")
    if opts.cgvf_corner_hz is not None:
        parts.append(f"--cgvf-corner {opts.cgvf_corner_hz:g}")
    if tuple(ids) != CONTROLLER_IDS:
        parts.append("--controllers " + ",".join(ids))
    if opts.predictor:
        parts.append("--predictor")
    if opts.designs != "rig":
        parts.append(f"--designs {opts.designs}")
    if opts.kalman_detune is not None:
        parts.append(f"--kalman-detune {opts.kalman_detune:g}")
    if opts.delay_samples:
        parts.append(f"--delay-samples {opts.delay_samples}")
    if override_gate:
        parts.append("--override-gate")
    if c_step:
        parts.append("--c-step")
    return " ".join(parts)


@dataclass(frozen=True)
class Generation:
    """Everything a generation produced, before anything is written."""

    files: dict          # file name -> text (CONTROLLER_IDS order, then the plant, then the umbrella)
    dset: DiscreteSet
    meta: HeaderMeta


def generate(case_path=None, opts: Options = Options(), ids=CONTROLLER_IDS, override_gate: bool = False,
             bm=None, c_step: bool = False) -> Generation:
    """Design, discretise, check and write the text of every header (nothing is written to disk); with
    ``c_step`` also each controller's C99 step function (smartbeam.codegen.cstep, ``smartbeam_<id>_step.h``)."""
    from ..control.studyconfig import study_config

    opts = opts.validate()
    ids = parse_controllers(ids)
    data, shown = case_source(case_path)
    with single_thread():
        if bm is None:
            bm = build(_case_from_bytes(data, shown if case_path is not None else None))
        cfg = study_config(bm.case)
        dset = discretise(bm, cfg, opts, ids)
    enforce(dset, override_gate=override_gate)
    h = input_hash(data, opts)
    od = opts.as_dict()
    meta = HeaderMeta(
        version=__version__, input_hash=h,
        command=canonical_command(None if case_path is None else shown, opts, ids, override_gate, c_step),
        inputs=(f"case file: {shown} (its bytes), options: rate {od['rate_hz']:g} Hz, truth cut-off "
                f"{od['truth_cutoff_hz']:g} Hz, designs {od['designs']}, Kalman form {od['kalman_form']}, CGVF "
                f"differentiator corner {od['cgvf_corner_hz']:g} Hz"
                + (f", Kalman detune {od['kalman_detune']:g}" if "kalman_detune" in od else "")
                + (f", margins with a {od['delay_samples']}-sample delay" if "delay_samples" in od else ""),),
        override_gate=override_gate)
    rng = dset.sensor_range
    y_note = (f"Y_MAX_V = {rng['y_max_v']:g} V: 10 x the largest sensor voltage of the open-loop scenarios and of "
              f"a full actuator reversal on the truth plant ({rng['largest_v']:.3f} V; initial field "
              f"{rng['initial_field_v']:.3f} V, 4 std of the white-noise open loop {rng['white_noise_open_4std_v']:.3f} V, "
              f"-U_MAX -> +U_MAX step {rng['reversal_peak_v']:.3f} V), rounded up to 1-2-5.")
    files = {}
    for cid in ids:
        ctrl = dset.controllers[cid]
        g = dset.continuous_truth.get(cid)
        cont = () if g is None else (
            f"For comparison, the continuous design with the continuous truth plant: "
            f"{'stable' if g < 0 else 'UNSTABLE'}, largest real part of its poles {g:+.4g} 1/s.",)
        files[f"smartbeam_{cid}.h"] = controller_header(
            ctrl, meta, checks=dset.checks[cid], gate=dset.gates.get(cid),
            plant_notes=cont + ((f"design plant: the {bm.modal.n_modes} design modes, the static residual of the rest "
                          f"and the rig's electronics ({dset.design.n_modes} blocks); truth plant: the rig truth "
                          f"(FE modes to {dset.rig.rig.truth_modes_hz:g} Hz for the gate, compiled to "
                          f"{dset.truth.n_modes} blocks), residual damping {bm.case.residual_damping:g}.")
                         if dset.rig is not None else
                         f"design plant: the {dset.design.n_modes} design modes; truth plant: {dset.truth.n_modes} "
                         f"FE modes below {opts.truth_cutoff_hz:g} Hz, residual damping "
                         f"{bm.case.residual_damping:g}.", y_note))
    notes: tuple[str, ...] = (f"Initial field: the static shape under the tip force that gives {cfg.initial_tip:g} m at the tip "
             f"(full FE model), projected on these modes (eta = Phi' M q); its tip on these modes: "
             f"{dset.initial_tip_m:.9g} m (SB_PLANT_INITIAL_TIP_M).",
             f"White noise: tip force of std sqrt(study.noise_variance = {cfg.noise_variance:g} N^2) = "
             f"{dset.noise_std_n:.6g} N, each sample held study.noise_hold = {cfg.noise_hold:g} s = "
             f"{dset.noise_hold_steps} steps.",
             f"Actuator limit U_MAX = study.voltage_limit = {cfg.voltage_limit:g} V; {y_note}")
    fw, fx0 = compiled_plant(dset)
    if dset.rig is not None:
        from ..pipeline import FIRMWARE_TRUTH_HZ

        n_el = sum(1 for k in fw.kinds if k not in ("flexural", "other"))
        notes = notes + (f"The rig truth plant (smartbeam.rig): the {fw.n_modes - n_el} FE modes up to "
                         f"{FIRMWARE_TRUTH_HZ:g} Hz with the static residual of the rest and the rig's electronics "
                         "(amplifier, DC block, anti-alias filter), one exact ZOH in the cascade's block basis; its "
                         f"last {n_el} blocks are the electronics, not modes. The gate judged the loops on the truth "
                         f"to {dset.rig.rig.truth_modes_hz:g} Hz; this compiled one gives the same margins within "
                         "0.01 (tests/test_rig.py).",)
    files[PLANT_FILE] = plant_header(fw, meta, fx0, dset.initial_tip_m, dset.noise_std_n,
                                     dset.noise_hold_steps, notes=notes, initial_force_n=dset.initial_force_n)
    members = [PLANT_FILE] + [f"smartbeam_{c}.h" for c in ids]
    files[UMBRELLA_FILE] = umbrella_header(members, meta, texts=files)
    if c_step:
        from .cstep import step_file, step_header

        for cid in ids:
            files[step_file(cid)] = step_header(cid, meta)
    gen = Generation(files=files, dset=dset, meta=meta)
    validate(gen)
    return gen


def compiled_plant(dset):
    """(plant, x0) the plant header carries: the set's compiled plant (rig designs: the rig truth reduced to the
    FE modes below 5 kHz, smartbeam.rigdesigns) or its truth plant."""
    return dset.truth, dset.x0_truth


def validate(gen: Generation) -> None:
    """Read every header back and compare it with the numbers it came from (exactly: %.17g round-trips).  A
    mismatch is a bug of the writer, not of the input: RuntimeError (the command's exit 70)."""
    ds = gen.dset
    for fname, text in gen.files.items():
        if not text.isascii():
            raise RuntimeError(f"{fname}: not ASCII")
        if fname.endswith("_step.h"):  # code over the controller header's arrays, no numbers of its own
            continue
        parsed = parse_header(text)
        mac, arr = parsed["macros"], parsed["arrays"]
        sizes = array_sizes(text)
        for name, a in arr.items():
            if a.size != sizes[name]:
                raise RuntimeError(f"{fname}: {name} has {a.size} numbers, its declared size is {sizes[name]}")
        if fname == UMBRELLA_FILE:
            continue
        if fname == PLANT_FILE:
            pl, fx0 = compiled_plant(ds)
            want = {"sb_plant_Ad": pl.blocks_A, "sb_plant_Bd": pl.blocks_B, "sb_plant_C": pl.C, "sb_plant_D": pl.D,
                    "sb_plant_x0_initial": fx0, "sb_plant_freq_hz": pl.freq_hz, "sb_plant_zeta": pl.zeta}
            scal = {"SB_PLANT_N_MODES": pl.n_modes, "SB_PLANT_NX": pl.nx, "SB_PLANT_RATE_HZ": pl.rate_hz,
                    "SB_PLANT_NOISE_STD_N": ds.noise_std_n, "SB_PLANT_NOISE_HOLD_STEPS": ds.noise_hold_steps,
                    "SB_PLANT_INITIAL_TIP_M": ds.initial_tip_m, "SB_PLANT_INPUT_HASH": gen.meta.input_hash}
        else:
            cid = fname[len("smartbeam_"):-2]
            c = ds.controllers[cid]
            P, p = "SB_" + cid.upper(), "sb_" + cid
            want = {f"{p}_{n}": getattr(c, n) for n in ("F", "G", "H", "J", "P", "Q", "S")}
            want[f"{p}_Z0"] = c.z0
            scal = {f"{P}_NZ": c.nz, f"{P}_RATE_HZ": c.rate_hz, f"{P}_LAW": c.law, f"{P}_AMPLITUDE_V": c.amplitude_v,
                    f"{P}_ON_START_STEP": c.on_start_step, f"{P}_ON_STOP_STEP": c.on_stop_step,
                    f"{P}_U_MAX_V": c.u_max_v, f"{P}_Y_MAX_V": c.y_max_v, f"{P}_INPUT_HASH": gen.meta.input_hash,
                    f"{P}_SAT_WATCHDOG_STEPS": c.watchdog_steps, f"{P}_SAT_WATCHDOG_LEAK": c.watchdog_leak}
        for name, v in want.items():
            got = arr.get(name)
            if got is None or not np.array_equal(got, np.asarray(v, dtype=float).ravel()):
                raise RuntimeError(f"{fname}: {name} does not read back to the generated numbers")
        for name, value in scal.items():
            if mac.get(name) != value:
                raise RuntimeError(f"{fname}: {name} = {mac.get(name)!r}, expected {value!r}")


def owned_headers(folder: Path, entries) -> set:
    """The files of ``folder`` an earlier codegen wrote: the members its set header includes, the set header, and
    any other smartbeam_*.h that carries the generated banner (the C step headers).  The rest is the user's."""
    from .headers import set_members

    own = set()
    umbrella = folder / UMBRELLA_FILE
    if umbrella.is_file():
        own |= {UMBRELLA_FILE, *set_members(umbrella.read_text(encoding="utf-8", errors="replace"))}
    for name in entries:
        p = folder / name
        if name.startswith("smartbeam_") and name.endswith(".h") and p.is_file() and not p.is_symlink():
            with open(p, "rb") as fh:
                if b"GENERATED FILE, DO NOT EDIT." in fh.read(256):
                    own.add(name)
    return own


def check_out(out_dir) -> Path:
    """``--out`` checked before any work: a new or empty folder, or the folder of an earlier set (fileio's
    manifest rule with owned_headers)."""
    from ..folders import check_folder

    return check_folder(out_dir, owned_headers, "--out", manifest=None)


def write(gen: Generation, out_dir) -> dict:
    """Write the headers into ``out_dir`` as one set: {file name: "written" | "unchanged" | "removed"}.

    A set is one generation: the folder is replaced as a whole (smartbeam.folders.write_folder: the new set is
    made in a sibling folder and swapped in with one rename, under the folder's lock), so that a kill at any
    instant leaves the old set or the new one, and no header of another case or other options is left beside
    the new ones.  A folder holding files that no codegen wrote is refused (owned_headers).  Unchanged files
    keep their modification time (a build that depends on them is not redone)."""
    from ..folders import write_folder

    return write_folder(out_dir, gen.files, owned_headers, "--out", manifest=None)


def text_differences(gen: Generation, out_dir) -> list:
    """The headers in ``out_dir`` against the text of ``gen``, whole: one line per header that is missing,
    unreadable or not byte for byte the generated text, naming its first differing line (an empty list: they
    agree).  The generator is deterministic, so any difference, a comment or an appended line included, is an
    edit or another generation; nothing of the committed text is parsed, so no edit can make this fail
    otherwise than with a difference."""
    problems = []
    out = Path(out_dir)
    for fname, text in gen.files.items():
        path = out / fname
        try:
            have = path.read_bytes()
        except FileNotFoundError:
            problems.append(f"{fname}: missing")
            continue
        except OSError as exc:
            problems.append(f"{fname}: cannot be read ({exc.strerror})")
            continue
        want = text.encode("utf-8")
        if have == want:
            continue
        a, b = have.split(b"\n"), want.split(b"\n")
        i = next((j for j in range(min(len(a), len(b))) if a[j] != b[j]), min(len(a), len(b)))

        def shown(lines, j):
            if j >= len(lines):
                return "<end of file>"
            s = lines[j].decode("utf-8", "backslashreplace")
            return repr(s if len(s) <= 100 else s[:100] + "...")
        problems.append(f"{path}: line {i + 1} differs: has {shown(a, i)}, the generator writes {shown(b, i)}")
    return problems


def compare(gen: Generation, out_dir, rtol: float = 1e-9) -> list:
    """Differences between the headers of ``gen`` and those in ``out_dir`` (an empty list: they agree).

    The input hash, the strings and the integers must be equal; the doubles within ``rtol`` of the largest
    magnitude of their array (or of the value itself, for a scalar).  Norm-wise, not element-wise: entries that
    are rounding noise of a Riccati solution (e.g. LQG-x's gains on modes it does not weight, 1e-14 of the
    largest gain) have no digits that another LAPACK would reproduce."""
    problems = []
    out = Path(out_dir)
    for fname, text in gen.files.items():
        path = out / fname
        if not path.exists():
            problems.append(f"{fname}: missing")
            continue
        if fname.endswith("_step.h"):  # code, not numbers: the same text (the banner's hash included)
            if path.read_text() != text:
                problems.append(f"{fname}: differs from a regeneration")
            continue
        a, b = parse_header(path.read_text()), parse_header(text)
        for name in sorted(set(a["macros"]) | set(b["macros"])):
            va, vb = a["macros"].get(name), b["macros"].get(name)
            if isinstance(vb, float) and isinstance(va, float):
                if not abs(va - vb) <= rtol * abs(vb):
                    problems.append(f"{fname}: {name} = {va!r}, regenerated {vb!r}")
            elif va != vb:
                problems.append(f"{fname}: {name} = {va!r}, regenerated {vb!r}")
        for name in sorted(set(a["arrays"]) | set(b["arrays"])):
            va, vb = a["arrays"].get(name), b["arrays"].get(name)
            if va is None or vb is None or va.shape != vb.shape:
                problems.append(f"{fname}: array {name} missing or of another size")
                continue
            scale = float(np.max(np.abs(vb))) if vb.size else 0.0
            err = float(np.max(np.abs(va - vb))) if vb.size else 0.0
            if not err <= rtol * scale:
                problems.append(f"{fname}: {name} differs by {err:.3g} (tolerance {rtol:g} x {scale:.3g})")
    return problems


# --------------------------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------------------------

def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "codegen", help="discretise the controllers at a fixed rate and write the firmware's C headers",
        description="Discretise the plant and the controllers at a fixed rate, check every loop with the design "
                    "plant and with the truth plant, and write the C99 headers of firmware/GENERATED_HEADERS.md.")
    p.add_argument("--case", metavar="FILE", help="case file (TOML); default: the built-in case (the paper's beam)")
    p.add_argument("--rate", metavar="HZ", type=float, default=DEFAULT_RATE_HZ,
                   help=f"sample rate [Hz] (default {DEFAULT_RATE_HZ:g})")
    p.add_argument("--controllers", metavar="NAMES", default=None,
                   help="comma-separated: all (default), LQG-x, LQG-y, CGVF, CAVF (both scenarios; lqg_x, cgvf, ... "
                        "also accepted), or header ids such as lqg_x_initial, cavf_white_noise")
    p.add_argument("--truth-cutoff", metavar="HZ", type=float, default=DEFAULT_TRUTH_CUTOFF_HZ,
                   help=f"truth plant: every FE mode up to this frequency [Hz] (default {DEFAULT_TRUTH_CUTOFF_HZ:g}, "
                        "at most rate/2)")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--designs", choices=("rig", "ladder", "robust", "paper"), default="rig",
                   help="rig (default): per controller the best design passing the rig gate on the rig truth plant "
                        "(frequency-shaped LQG, CGVF on a reduced observer; smartbeam.rigdesigns); ladder (old name "
                        "robust): the detune-ladder designs of issue 7; paper: the paper's designs discretised (they "
                        "fail the gate)")
    p.add_argument("--kalman-detune", metavar="X", type=float, default=None,
                   help="robust designs: the Kalman sensor-noise factor (default: the smallest of the ladder that "
                        "passes the gate)")
    p.add_argument("--delay-samples", metavar="N", type=int, default=0,
                   help="judge the margins with N samples of computation delay in the loop (default 0)")
    p.add_argument("--override-gate", action="store_true",
                   help="write loops that fail the margin gate on the truth plant (disk margin, delay margin, "
                        "residual-damping sweep); the headers then say so. Never loops unstable with the design plant")
    p.add_argument("--allow-spillover", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--predictor", action="store_true",
                   help="Kalman filter in predictor form x[k+1|k] (default: current estimator x[k|k])")
    p.add_argument("--cgvf-corner", metavar="HZ", type=float, default=None,
                   help="corner of CGVF's band-limited differentiator [Hz] (default rate/5)")
    p.add_argument("--c-step", action="store_true",
                   help="also write smartbeam_<id>_step.h per controller: the step function in plain C99 (no Eigen, "
                        "no C++), for a C-only MCU project")
    p.set_defaults(func=run)
    return p


def _print_summary(gen: Generation, status: dict, out_dir) -> None:
    ds = gen.dset
    o = ds.options
    if ds.rig is not None:
        assert ds.gate_truth is not None  # discretise_rig sets rig and gate_truth together
        truth = (f"rig truth plant to {ds.rig.rig.truth_modes_hz:g} Hz with the electronics "
                 f"({ds.gate_truth.n_modes} blocks), compiled plant {compiled_plant(ds)[0].n_modes} blocks")
    else:
        truth = f"truth plant {ds.truth.n_modes} modes up to {o.truth_cutoff_hz:g} Hz"
    print(f"smartbeam codegen: {o.rate_hz:g} Hz, {truth}, designs {o.designs}, "
          f"Kalman {o.as_dict()['kalman_form']} form, CGVF corner {o.corner_hz:g} Hz")
    for cid, (d, t) in ds.checks.items():
        # A sign law is not decided by eigenvalues: only its linear parts (estimator, plant) are checked.
        what = "linear parts " if ds.controllers[cid].law == LAW_SIGN else ""
        g = ds.gates.get(cid)
        det = ds.controllers[cid].info.get("detune")
        label = "{} {}".format(*ID_PARTS[cid])  # the paper's names, as every command prints them
        print(f"  {label:18s} design: {what}{'stable' if d.stable else 'UNSTABLE'} (radius {d.max_radius:.6f}); "
              f"truth: {what}{'stable' if t.stable else 'UNSTABLE'} (radius {t.max_radius:.6f})"
              + (f"; Kalman detune {det:g}" if det is not None else "")
              + ("; the sign law itself is not decided by a linear check" if what else ""))
        if g is not None and g.margins is not None:
            print(f"    gate {'passed' if g.passed else 'FAILED'}: {g.summary().split(': ', 1)[1]}")
        for f in (g.failures if g is not None else ()):
            print(f"    FAILS: {f}")
    for fname, text in gen.files.items():
        print(f"  {status.get(fname, '?'):9s} {Path(out_dir) / fname} ({len(text.encode('utf-8'))} bytes)")
    for fname, st in status.items():
        if st == "removed":
            print(f"  removed   {Path(out_dir) / fname} (a member of the previous set, not of this one)")
    print(f"  input hash {gen.meta.input_hash}")


def options_from_args(args) -> Options:
    """The discretisation options of the parsed command line (validated)."""
    if getattr(args, "allow_spillover", False):
        raise OptionError("--allow-spillover", True, "was replaced by the margin gate: every default design passes "
                          "it; to write a loop that fails it, pass --override-gate")
    return Options(rate_hz=args.rate, truth_cutoff_hz=args.truth_cutoff, predictor=bool(args.predictor),
                   cgvf_corner_hz=args.cgvf_corner, designs=args.designs, kalman_detune=args.kalman_detune,
                   delay_samples=args.delay_samples).validate()


def run(args) -> int:
    """Run the command; 0 on success, 2 for bad input, 3 when a loop is refused."""
    try:
        check_out(args.out)  # before the work: a folder holding a user's files is refused
        opts = options_from_args(args)
        gen = generate(args.case, opts, parse_controllers(args.controllers), bool(args.override_gate),
                       c_step=bool(args.c_step))
        status = write(gen, args.out)
    except RefusedError as exc:
        print(f"smartbeam codegen: {exc}", file=sys.stderr)
        return 3
    except InputError as exc:
        print(f"smartbeam codegen: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        why: dict[int | None, str] = {  # keyed by OSError.errno, which may be None
            errno.ENOSPC: "the file system is full", errno.EFBIG: "the file-size limit (ulimit -f) was reached",
            errno.EDQUOT: "the disk quota is used up"}
        full = why.get(exc.errno)
        print(f"smartbeam codegen: error: cannot write {args.out}: {exc.strerror or exc}"
              + (f" ({full}); the old headers, if any, are as they were" if full else ""), file=sys.stderr)
        return 2
    _print_summary(gen, status, args.out)
    return 0


def main(argv=None) -> int:
    """Stand-alone entry (tools/gen_headers.py): the same options as ``smartbeam codegen``."""
    parser = argparse.ArgumentParser(prog="smartbeam")
    sub = parser.add_subparsers(dest="command")
    add_parser(sub)
    args = parser.parse_args(["codegen", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)
