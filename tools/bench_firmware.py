#!/usr/bin/env python3
"""Benchmark of the firmware's closed loop: the C++ program, the pybind11 module, numpy and python-control,
side by side, in one run.

    python3 tools/bench_firmware.py [--steps 200000] [--reps 7] [--repeats 5] [--py-steps 20000]
                                    [--bind-steps 1000000] [--json build/bench/bench_firmware.json] [--no-build]

Run it from the repository against the installed package (``bash tools/setup.sh``).  It configures and builds
the C++ bench itself (``cmake -S . -B build/bench -G Ninja -DSMARTBEAM_BUILD_TESTS=OFF && cmake --build
build/bench --target smartbeam-bench-loop``; --no-build uses the one already there), runs it and parses its
JSON, then times the Python sides, prints one table and writes everything to build/bench/bench_firmware.json.

The loop everywhere is the same one: LQG-x (white-noise design; its NZ states) closed around the committed headers'
discrete truth plant (N_MODES 2x2 blocks: the modes and the electronics; 2 N_MODES states; the C++ bench prints
both), driven by the contract's white-noise tip force (seed 1), at 10 kHz.

What is timed, ns per step
* C++ (smartbeam-bench-loop, built Release -O2 without -march, as the firmware's own programs): the minimum over
  its --reps repetitions of --steps steps, as it prints them: each controller's step alone (folded, LQG-x also
  literal); the closed loop with the firmware's block-diagonal plant (folded, literal), with a dense NX x NX
  plant; and the reference the firmware must beat, a plain dense Eigen 8-state closed loop (the first 4 modes as
  a dense 8 x 8 plant, the literal controller, Eigen's operator*).  Every "x dense8" ratio is against that
  figure of the same scalar type.
* pybind11 (smartbeam._firmware, built by pip: Release): closed_loop("LQG-x", "white-noise") over --bind-steps
  steps, amortised (it also writes the five record arrays); Controller.run over an array of as many samples; and
  Controller.step called once per sample from a Python loop (the call overhead, interpreter loop included).
* numpy, double unless said, one Python iteration per step over --py-steps steps: the reference's step
  (smartbeam.discrete.reference.run_loop: ReferenceController + ReferencePlant, the contract line by line); a minimal
  plain numpy loop of the contract's step with dense matrices (y = C x; zc = F z + G y; u = clip(H zc + J y);
  z = P zc + Q u + S y; x = Ad x + Bu u + BF F), in double and float32; and the closed loop as one (NX + NZ)-square LTI
  matvec ([x; z] <- A [x; z] + B F, unsaturated).
* python-control forced_response on that same discrete LTI closed loop (control.ss(A, B, C, 0, dt);
  smartbeam.analysis.loops.closed_loop builds A, B, C), --py-steps steps.  LQG-x does not saturate in this record,
  so the LTI loops compute the same numbers as the firmware's: the agreement is checked and written too.

BLAS is pinned to one thread with threadpoolctl for every Python timing (numpy's small matvecs would not gain
from threads, but a multi-threaded BLAS adds wake-up noise); the C++ side uses no BLAS.  Every Python figure is
the median of --repeats repeats (time.perf_counter).  Reference points of the issue: plain dense Eigen 8-state
closed loop ~37 ns per step, numpy per-step loop ~6 us, forced_response ~4 us per step; the goal is to beat the
plain dense Eigen figure with the firmware's loop (it exploits the modal 2 x 2 block structure of the plant).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path

from benchutil import median_time, write_json  # tools/benchutil.py beside this script

ROOT = Path(__file__).resolve().parents[1]
GENERATED = ROOT / "firmware" / "generated"
ISSUE = {"plain_dense8_ns": 37.0, "numpy_per_step_ns": 6000.0, "forced_response_ns": 4000.0}
TARGET_RATIO = 0.6  # issue 16: the firmware's closed loop at most this fraction of the plain dense 8-state loop


def _median_ns(fn, repeats: int, n: int) -> float:
    """Median nanoseconds per step of ``fn``, which runs ``n`` steps."""
    return median_time(fn, repeats)[0] / n * 1e9


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def build_bench(build_dir: Path) -> Path:
    for tool in ("cmake", "ninja"):
        if shutil.which(tool) is None:
            raise SystemExit(f"bench_firmware: '{tool}' not found (bash tools/setup.sh installs it)")
    subprocess.run(["cmake", "-S", str(ROOT), "-B", str(build_dir), "-G", "Ninja", "-DSMARTBEAM_BUILD_TESTS=OFF"],
                   check=True, stdout=subprocess.DEVNULL)
    subprocess.run(["cmake", "--build", str(build_dir), "--target", "smartbeam-bench-loop"], check=True,
                   stdout=subprocess.DEVNULL)
    return build_dir / "firmware" / "smartbeam-bench-loop"


def run_bench(exe: Path, steps: int, reps: int) -> dict:
    if not exe.exists():
        raise SystemExit(f"bench_firmware: {exe} does not exist (drop --no-build)")
    r = subprocess.run([str(exe), "--steps", str(steps), "--reps", str(reps)], check=True, capture_output=True,
                       text=True)
    return json.loads(r.stdout)


def load_loop():
    """The truth plant and the LQG-x white-noise controller from the committed headers (the numbers the bench
    and the module were compiled from)."""
    from smartbeam.codegen import headers

    text = (GENERATED / "smartbeam_plant.h").read_text()
    plant = headers.plant_from_header(text)
    m = headers.parse_header(text)["macros"]
    cid = "lqg_x_white_noise"
    ctrl = headers.controller_from_header((GENERATED / f"smartbeam_{cid}.h").read_text(), cid, "LQG-x",
                                          "white-noise")
    return plant, ctrl, m["SB_PLANT_NOISE_STD_N"], m["SB_PLANT_NOISE_HOLD_STEPS"], m["SB_PLANT_INPUT_HASH"]


def plain_numpy_loop(plant, ctrl, force, dtype):
    """The contract's closed loop with dense numpy matrices, one Python iteration per step: (tip, u), with the
    plant's feedthrough D on the held input (y_k = C x_k + D w_{k-1}), as the firmware does it."""
    import numpy as np

    T = np.dtype(dtype).type
    Ad, Bu, Bf, C = (np.asarray(x, dtype=T) for x in (plant.Ad, plant.Bd[:, 0], plant.Bd[:, 1], plant.C))
    D = np.asarray(plant.D, dtype=T)  # the feedthrough, on the input held over the previous interval
    w = np.zeros(2, dtype=T)
    F, G, H, P, Q, S = (np.asarray(x, dtype=T) for x in (ctrl.F, ctrl.G, ctrl.H, ctrl.P, ctrl.Q, ctrl.S))
    J, umax = T(ctrl.J[0]), T(ctrl.u_max_v)
    f = np.asarray(force, dtype=T)
    n = f.size
    x = np.zeros(plant.nx, dtype=T)
    z = np.zeros(ctrl.nz, dtype=T)
    tip = np.empty(n, dtype=T)
    u_rec = np.empty(n, dtype=T)
    for k in range(n):
        y = C @ x + D @ w
        ys = y[0]
        zc = F @ z + G * ys
        u = H @ zc + J * ys
        u = min(max(u, -umax), umax)
        z = P @ zc + Q * u + S * ys
        x = Ad @ x + Bu * u + Bf * f[k]
        w[0], w[1] = u, f[k]
        tip[k] = y[1]
        u_rec[k] = u
    return tip, u_rec


def lti_numpy_loop(A, B, C, force):
    """The unsaturated closed loop as one LTI matvec per step: outputs (tip, u, sensor) per step."""
    import numpy as np

    n = force.size
    xz = np.zeros(A.shape[0])
    b = B[:, 0]
    out = np.empty((n, C.shape[0]))
    for k in range(n):
        out[k] = C @ xz
        xz = A @ xz + b * force[k]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000, help="steps per repetition of the C++ bench (short: a "
                    "loaded machine leaves a short repetition undisturbed)")
    ap.add_argument("--reps", type=int, default=15, help="interleaved rounds of the C++ bench (min reported)")
    ap.add_argument("--repeats", type=int, default=5, help="repeats of every Python timing (median reported)")
    ap.add_argument("--py-steps", type=int, default=20000, help="steps of the per-step Python loops")
    ap.add_argument("--bind-steps", type=int, default=1_000_000, help="steps of the pybind11 array runs")
    ap.add_argument("--build-dir", default=str(ROOT / "build" / "bench"), help="CMake build folder of the bench")
    ap.add_argument("--no-build", action="store_true", help="use the bench program already built there")
    ap.add_argument("--json", default=str(ROOT / "build" / "bench" / "bench_firmware.json"),
                    help="where to write the figures")
    args = ap.parse_args(argv)

    import control
    import numpy as np
    from threadpoolctl import threadpool_info, threadpool_limits

    from smartbeam import _firmware as fw
    from smartbeam.discrete.reference import run_loop
    from smartbeam.control.noise import held_force
    from smartbeam.analysis.loops import closed_loop

    build_dir = Path(args.build_dir)
    exe = build_dir / "firmware" / "smartbeam-bench-loop"
    if not args.no_build:
        print(f"building {exe.relative_to(ROOT) if exe.is_relative_to(ROOT) else exe} ...", flush=True)
        exe = build_bench(build_dir)
    print(f"running the C++ bench ({args.steps} steps x {args.reps} reps) ...", flush=True)
    cxx = run_bench(exe, args.steps, args.reps)

    plant, ctrl, std_n, hold, header_hash = load_loop()
    if fw.input_hash != header_hash:
        print(f"warning: the installed module was built from other headers ({fw.input_hash}) than "
              f"firmware/generated ({header_hash}): reinstall with bash tools/setup.sh", file=sys.stderr)
    A, B, Cout = closed_loop(plant, ctrl)          # state [x; z]; outputs tip, u, sensor
    ts = plant.ts_s
    nb, npy, R = args.bind_steps, args.py_steps, args.repeats
    f_py = held_force(1, npy, hold, std_n)

    py = {}
    agree = {}
    with threadpool_limits(limits=1):
        pools = [{k: p.get(k) for k in ("user_api", "internal_api", "num_threads")} for p in threadpool_info()]
        print("timing pybind11, numpy and python-control (BLAS pinned to 1 thread) ...", flush=True)
        # pybind11
        for dt in ("float64", "float32"):
            fw.closed_loop("LQG-x", "white-noise", seed=1, n_steps=1000, dtype=dt)     # warm-up
            py[f"bind_closed_loop_{dt}"] = _median_ns(
                lambda: fw.closed_loop("LQG-x", "white-noise", seed=1, n_steps=nb, dtype=dt), R, nb)
            y = fw.closed_loop("LQG-x", "white-noise", seed=1, n_steps=nb, dtype=dt)[2]
            c = fw.controller("LQG-x", "white-noise", dt)

            def run_array(c=c, y=y):
                c.reset()
                c.run(y)

            py[f"bind_controller_run_{dt}"] = _median_ns(run_array, R, nb)
            ys = y[:npy].tolist()

            def step_calls(c=c, ys=ys):
                c.reset()
                step = c.step
                for v in ys:
                    step(v)

            py[f"bind_controller_step_call_{dt}"] = _median_ns(step_calls, R, npy)
        # numpy
        py["numpy_reference_float64"] = _median_ns(lambda: run_loop(plant, ctrl, npy, force=f_py), R, npy)
        for dt in ("float64", "float32"):
            py[f"numpy_plain_{dt}"] = _median_ns(lambda: plain_numpy_loop(plant, ctrl, f_py, dt), R, npy)
        py["numpy_lti_float64"] = _median_ns(lambda: lti_numpy_loop(A, B, Cout, f_py), R, npy)
        # python-control
        sys_cl = control.ss(A, B, Cout, np.zeros((Cout.shape[0], 1)), dt=ts)
        t_py = np.arange(npy) * ts
        py["control_forced_response_float64"] = _median_ns(lambda: control.forced_response(sys_cl, T=t_py, U=f_py),
                                                           R, npy)
        # the same numbers?
        t, tip, sensor, u, fault = fw.closed_loop("LQG-x", "white-noise", seed=1, n_steps=npy)
        ref = run_loop(plant, ctrl, npy, force=f_py)
        fr = control.forced_response(sys_cl, T=t_py, U=f_py)
        lti = lti_numpy_loop(A, B, Cout, f_py)
        plain_tip, plain_u = plain_numpy_loop(plant, ctrl, f_py, "float64")
        scale = float(np.abs(ref.tip).max())
        agree = {"saturated_steps": int(np.sum(np.abs(ref.u) >= ctrl.u_max_v)), "faults": int(np.count_nonzero(fault)),
                 "tip_rel_diff_vs_firmware_double": {
                     "numpy_reference": float(np.abs(ref.tip - tip).max() / scale),
                     "numpy_plain": float(np.abs(plain_tip - tip).max() / scale),
                     "numpy_lti": float(np.abs(lti[:, 0] - tip).max() / scale),
                     "control_forced_response": float(np.abs(np.asarray(fr.outputs)[0] - tip).max() / scale)}}

    # The plain numpy loop is the contract's: it must be the firmware's loop (to rounding), else its time is not
    # comparable.
    if agree["tip_rel_diff_vs_firmware_double"]["numpy_plain"] > 1e-9:
        raise SystemExit(f"bench_firmware: the plain numpy loop is not the firmware's loop: {agree}")
    dense8 = {dt: cxx[dt]["loop_plain_dense8_reference"]["min"] for dt in ("float64", "float32")}
    rows = []     # (group, label, key, {dtype: ns})

    def cxx_row(label, key):
        rows.append(("C++ bench (smartbeam-bench-loop)", label, key,
                     {dt: cxx[dt][key]["min"] for dt in ("float64", "float32")}))

    cxx_row("controller step LQG-x, folded (firmware default)", "controller_lqg_x")
    cxx_row("controller step LQG-x, literal", "controller_lqg_x_literal")
    cxx_row("controller step LQG-y, folded", "controller_lqg_y")
    cxx_row("controller step CGVF", "controller_cgvf")
    cxx_row("controller step CAVF", "controller_cavf")
    nx = 2 * cxx["n_modes"]
    cxx_row(f"plant step alone, block ({nx} states)", "plant_block")
    cxx_row(f"plant step alone, dense {nx} x {nx}", "plant_dense")
    cxx_row("closed loop LQG-x + truth plant, block, folded (firmware)", "loop_lqg_x_block")
    cxx_row("closed loop LQG-x + truth plant, block, literal", "loop_lqg_x_block_literal")
    cxx_row(f"closed loop LQG-x + truth plant, dense {nx} x {nx} plant", "loop_lqg_x_dense")
    cxx_row("REFERENCE plain dense Eigen 8-state closed loop", "loop_plain_dense8_reference")
    g = "pybind11 (smartbeam._firmware)"
    rows.append((g, f"closed_loop LQG-x white-noise, {nb} steps (5 record arrays)", "bind_closed_loop",
                 {dt: py[f"bind_closed_loop_{dt}"] for dt in ("float64", "float32")}))
    rows.append((g, f"Controller.run LQG-x, array of {nb} samples", "bind_controller_run",
                 {dt: py[f"bind_controller_run_{dt}"] for dt in ("float64", "float32")}))
    rows.append((g, "Controller.step LQG-x, one Python call per sample", "bind_controller_step_call",
                 {dt: py[f"bind_controller_step_call_{dt}"] for dt in ("float64", "float32")}))
    g = f"numpy {np.__version__}, one Python iteration per step"
    rows.append((g, "reference step (discrete_loop.run_loop)", "numpy_reference",
                 {"float64": py["numpy_reference_float64"]}))
    rows.append((g, "plain numpy loop of the contract's step (dense)", "numpy_plain",
                 {dt: py[f"numpy_plain_{dt}"] for dt in ("float64", "float32")}))
    rows.append((g, f"closed loop as one {A.shape[0]} x {A.shape[0]} LTI matvec (unsaturated)", "numpy_lti",
                 {"float64": py["numpy_lti_float64"]}))
    rows.append((f"python-control {control.__version__}", f"forced_response, the discrete {A.shape[0]}-state closed loop",
                 "control_forced_response", {"float64": py["control_forced_response_float64"]}))

    def fmt_ns(v):
        if v is None:
            return "-"
        return f"{v:,.1f}" if v < 1000 else f"{v:,.0f}"

    width = max(len(r[1]) for r in rows) + 2
    head = f"{'ns per step (C++: min of rounds)':<{width}}{'float64':>11}{'float32':>11}{'x dense8 f64':>14}{'x dense8 f32':>14}"
    lines = [head, "-" * len(head)]
    group = None
    for grp, label, _, vals in rows:
        if grp != group:
            lines.append(grp + ":")
            group = grp
        f64, f32 = vals.get("float64"), vals.get("float32")
        r64 = f"{f64 / dense8['float64']:.2f}" if f64 is not None else "-"
        r32 = f"{f32 / dense8['float32']:.2f}" if f32 is not None else "-"
        lines.append(f"  {label:<{width - 2}}{fmt_ns(f64):>11}{fmt_ns(f32):>11}{r64:>14}{r32:>14}")
    loop = {dt: cxx[dt]["loop_lqg_x_block"]["min"] for dt in ("float64", "float32")}
    beat = all(loop[dt] < dense8[dt] for dt in loop)
    ratio = {dt: loop[dt] / dense8[dt] for dt in loop}
    target = all(r <= TARGET_RATIO for r in ratio.values())
    lines += ["",
              f"Goal (beat the plain dense Eigen 8-state loop with the firmware's {nx}-state block loop): " +
              ("MET" if beat else "NOT MET") + f" (double {loop['float64']:.1f} vs {dense8['float64']:.1f} ns, "
              f"float {loop['float32']:.1f} vs {dense8['float32']:.1f} ns)",
              f"Issue 16's target (the firmware's loop <= {TARGET_RATIO}x the plain dense 8-state loop, double and "
              f"float): " + ("MET" if target else "NOT MET") + f" (double {ratio['float64']:.2f}x, float "
              f"{ratio['float32']:.2f}x)",
              f"Reference points of the issue: dense8 ~{ISSUE['plain_dense8_ns']:.0f} ns (here "
              f"{dense8['float64']:.1f}), numpy per-step ~{ISSUE['numpy_per_step_ns'] / 1000:.0f} us (here "
              f"{py['numpy_plain_float64'] / 1000:.1f} plain, {py['numpy_reference_float64'] / 1000:.1f} reference), "
              f"forced_response ~{ISSUE['forced_response_ns'] / 1000:.0f} us (here "
              f"{py['control_forced_response_float64'] / 1000:.1f}).",
              "Same numbers: tip vs the firmware's double loop, max relative difference "
              + ", ".join(f"{k} {v:.1e}" for k, v in agree["tip_rel_diff_vs_firmware_double"].items())
              + f" ({agree['saturated_steps']} saturated steps, {agree['faults']} faults).",
              f"C++: {args.steps} steps x {args.reps} reps; Python: median of {R} repeats, per-step loops over "
              f"{npy} steps, pybind11 arrays over {nb}; BLAS pinned to 1 thread (threadpoolctl)."]
    table = "\n".join(lines)
    print()
    print(table)

    result = {
        "command": "python3 tools/bench_firmware.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "unit": "ns per step", "statistic": "median",
        "machine": {"cpu": _cpu_model(), "cpus": os.cpu_count(), "platform": platform.platform(),
                    "python": sys.version.split()[0], "numpy": np.__version__, "control": control.__version__},
        "settings": {"cxx_steps": args.steps, "cxx_reps": args.reps, "py_repeats": R, "py_steps": npy,
                     "bind_steps": nb, "blas_threads": 1, "threadpools": pools, "loop": "LQG-x white-noise design + "
                     f"truth plant of {cxx['n_modes']} 2x2 blocks, white-noise force seed 1", "input_hash": header_hash},
        "cxx_bench": cxx,
        "python": py,
        "rows": [{"group": g_, "label": l_, "key": k_, "ns": v_,
                  "ratio_vs_plain_dense8": {dt: v / dense8[dt] for dt, v in v_.items()}} for g_, l_, k_, v_ in rows],
        "plain_dense8_reference_ns": dense8,
        "goal_beat_plain_dense8": beat,
        "loop_over_plain_dense8": ratio,
        "target_ratio": TARGET_RATIO,
        "target_met": target,
        "issue_reference_points_ns": ISSUE,
        "agreement": agree,
        "table": table,
    }
    out = write_json(args.json, result)
    print(f"\nwritten {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
