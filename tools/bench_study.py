#!/usr/bin/env python3
"""Benchmark of the control study: the whole study end to end, and the cost per simulated second of each loop
with smartbeam's simulators against python-control's on the same loops.

    python3 tools/bench_study.py [--repeats 5] [--study-repeats 3] [--json build/bench/bench_study.json]

Run it against the installed package (``bash tools/setup.sh``) or with PYTHONPATH=python.  BLAS and OpenMP are
pinned to one thread with threadpoolctl for everything in this process, and through OPENBLAS_NUM_THREADS /
OMP_NUM_THREADS / MKL_NUM_THREADS for the ``smartbeam study`` subprocess; every figure is the median of the
repeats (wall-clock time.perf_counter).

    python3 tools/bench_study.py --baseline-ref main [--cli-repeats 3]   (the whole report against an older build)
    python3 tools/bench_study.py --only-cli --anchor --cli-repeats 5      (and scaled to the issue's machine)

What is timed
* ``smartbeam`` (the whole report: the study, the real beam, every figure) as a fresh subprocess, its CPU
  seconds (user + sys of the child, resource.getrusage: on a machine shared with other jobs the wall clock
  says little) and wall seconds, median of --cli-repeats.  With ``--baseline-ref REF`` the same command of the
  sources of the git revision REF (``git archive REF python``, the compiled firmware module copied beside them)
  runs alternately with the current one, so both see the same load; the ratio current / baseline is reported.
  Target: under 5 CPU-s for the built-in case, on the machine issue 17 was written on.  With ``--anchor`` the
  build the issue timed there (8ff8534, 8.3 CPU-s) runs straight after the current sources in every round: each
  round's current / anchor ratio times 8.3 s is an estimate of the current build's seconds on the issue's
  machine (the median and the range over the rounds are reported).
* ``run_study``: smartbeam.studies.study.run_study on the built-in case (both scenarios, every loop, ambiguity readings),
  the model built once beforehand.
* ``smartbeam study`` (figures and report included): in-process (smartbeam.cli.app, imports warm) and as a
  fresh subprocess (what a user waits for, Python start-up and imports included).  Target: under 15 s.
* Per loop of the white-noise scenario (the study's designs, dt = 1e-4 s, force held over 1 ms), seconds of
  computation per simulated second of one record:
    - ours: simulate_linear (exact ZOH, lifted over hold blocks) for the linear loops, also per record-second in
      a batch of 20 records as the study runs them; simulate_switched for CAVF (sampled-data sign law);
    - python-control forced_response on the continuous loop (its default for continuous systems interpolates
      the input linearly between samples, a first-order hold: not the same numbers; the deviation from ours is
      reported), and on the ZOH-discretised loop (control.sample_system; the same numbers as ours);
    - python-control input_output_response for CAVF as a nonlinear system: continuous time (solve_ivp, RK45;
      run over a short span and scaled to one second, said in the table) and discrete time (the sampled-data
      loop of simulate_switched, the same numbers; also over a short span and scaled).
"""

from __future__ import annotations

import argparse
import compileall
import contextlib
import io
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

from benchutil import median_time, write_json  # tools/benchutil.py beside this script


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="repeats of each per-loop timing (median reported)")
    ap.add_argument("--study-repeats", type=int, default=3, help="repeats of the end-to-end timings")
    ap.add_argument("--record", type=float, default=2.0, help="simulated record [s] for the per-loop costs")
    ap.add_argument("--nl-span", type=float, default=0.05,
                    help="span [s] of the continuous-time input_output_response run of CAVF (scaled to 1 s)")
    ap.add_argument("--nl-discrete-span", type=float, default=0.2,
                    help="span [s] of the discrete-time input_output_response run of CAVF (scaled to 1 s)")
    ap.add_argument("--skip-cli", action="store_true", help="do not time the full 'smartbeam study'")
    ap.add_argument("--json", default="build/bench/bench_study.json", help="where to write the figures")
    ap.add_argument("--baseline-ref", help="git revision whose `smartbeam` to time beside the current one")
    ap.add_argument("--cli-repeats", type=int, default=3, help="repeats of the whole-report subprocess timings")
    ap.add_argument("--only-cli", action="store_true", help="time the whole report only (skip the rest)")
    ap.add_argument("--anchor", action="store_true",
                    help=f"also time {ANCHOR_REF}, the build issue 17 timed at {ANCHOR_ISSUE_CPU_S:g} CPU-s, to scale "
                         "this machine's seconds to that machine's")
    args = ap.parse_args(argv)
    whole = whole_report(args.baseline_ref, args.cli_repeats, args.anchor)
    if args.only_cli:
        out = write_json(args.json, {"whole_report": whole})
        print(f"\nfigures written to {out}")
        return 0

    from threadpoolctl import threadpool_info, threadpool_limits

    import control
    import numpy as np

    from smartbeam.control.closedloop import LinearLoop
    from smartbeam.model.build import build
    from smartbeam.control.noise import held_force
    from smartbeam.control.simulate import simulate_linear, simulate_switched, zoh
    from smartbeam.studies.study import design_scenario, loops_of, run_study
    from smartbeam.control.studyconfig import study_config

    result = {"whole_report": whole, "machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                          "cpus": os.cpu_count(), "numpy": np.__version__, "control": control.__version__},
              "blas_threads": 1, "repeats": args.repeats, "study_repeats": args.study_repeats}

    with threadpool_limits(limits=1):
        result["threadpools"] = [{k: p.get(k) for k in ("internal_api", "num_threads", "version")}
                                 for p in threadpool_info()]

        # ---- whole study ----------------------------------------------------------------------------------
        t_build, bm = median_time(lambda: build(), args.study_repeats)
        cfg = study_config(bm.case)
        t_study, _ = median_time(lambda: run_study(bm, cfg), args.study_repeats)
        result["study"] = {"build_model_s": t_build, "run_study_s": t_study}
        print(f"build model (built-in case)        {t_build:7.2f} s")
        print(f"run_study (built-in case)          {t_study:7.2f} s")

        if not args.skip_cli:
            from smartbeam.cli import app as cli

            def cli_in_process():
                with tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()), \
                        contextlib.redirect_stderr(io.StringIO()):
                    rc = cli.main(["study", "--out", str(Path(d) / "report")])
                if rc != 0:
                    raise RuntimeError(f"smartbeam study returned {rc}")

            t_cli, _ = median_time(cli_in_process, args.study_repeats)
            env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")

            def cli_subprocess():
                with tempfile.TemporaryDirectory() as d:
                    subprocess.run([sys.executable, "-m", "smartbeam.cli", "study", "--out", str(Path(d) / "r")],
                                   check=True, capture_output=True, env=env)

            t_sub, _ = median_time(cli_subprocess, args.study_repeats)
            result["study"].update({"smartbeam_study_in_process_s": t_cli, "smartbeam_study_subprocess_s": t_sub,
                                    "target_s": 15.0, "target_met": bool(t_sub < 15.0)})
            print(f"smartbeam study, in process        {t_cli:7.2f} s   (figures and report included)")
            print(f"smartbeam study, fresh subprocess  {t_sub:7.2f} s   (target < 15 s: "
                  f"{'met' if t_sub < 15.0 else 'NOT met'})")

        # ---- per loop --------------------------------------------------------------------------------------
        ss = bm.ss
        loops = loops_of(ss, design_scenario(ss, cfg.designs["white-noise"], cfg), cfg)
        dt, hold = cfg.dt, cfg.hold_steps
        N = cfg.steps(args.record)
        T = np.arange(N) * dt
        sim_s = N * dt
        std = float(np.sqrt(cfg.noise_variance))
        F1 = held_force(cfg.first_seed, N, hold, std)[None, :]
        F20 = np.stack([held_force(cfg.first_seed + s, N, hold, std) for s in range(cfg.seeds)])
        rows = []
        for name, loop in loops.items():
            row = {"loop": name}
            if isinstance(loop, LinearLoop):
                t1, rec = median_time(lambda: simulate_linear(loop, dt, N, force=F1, hold=hold), args.repeats)
                t20, _ = median_time(lambda: simulate_linear(loop, dt, N, force=F20, hold=hold), args.repeats)
                sysc = control.ss(loop.A, loop.B_F, loop.C_out, np.zeros((3, 1)))
                tfc, frc = median_time(lambda: control.forced_response(sysc, timepts=T, inputs=F1[0]), args.repeats)
                sysd = control.sample_system(sysc, dt, method="zoh")
                tfd, frd = median_time(lambda: control.forced_response(sysd, timepts=T, inputs=F1[0]), args.repeats)
                scale = np.abs(rec.tip[0]).max()
                row.update({
                    "ours": "simulate_linear", "ours_s_per_s": t1 / sim_s, "ours_batch20_s_per_record_s": t20 / (20 * sim_s),
                    "control": "forced_response", "control_continuous_s_per_s": tfc / sim_s,
                    "control_discrete_s_per_s": tfd / sim_s,
                    "dev_continuous_foh": float(np.abs(frc.outputs[0] - rec.tip[0]).max() / scale),
                    "dev_discrete_zoh": float(np.abs(frd.outputs[0] - rec.tip[0]).max() / scale),
                })
            else:
                t1, rec = median_time(lambda: simulate_switched(loop, dt, N, force=F1), args.repeats)
                t20, _ = median_time(lambda: simulate_switched(loop, dt, N, force=F20), max(1, args.repeats // 2))
                Bu, BF, Cl, amp = loop.B_u[:, 0], loop.B_F[:, 0], loop.C_law[0], loop.amplitude
                n_x = loop.A.shape[0]

                def law(t, x):
                    return amp * np.sign(Cl @ x) if loop.t_on <= t < loop.t_off else 0.0

                def upd(t, x, u, params):
                    return loop.A @ x + Bu * law(t, x) + BF * u[0]

                def out(t, x, u, params):
                    return np.array([loop.C_out[0] @ x, law(t, x), loop.C_out[1] @ x])

                nlc = control.nlsys(upd, out, states=n_x, inputs=1, outputs=3, name="cavf_ct")
                nc = cfg.steps(args.nl_span)
                tnc, rnc = median_time(lambda: control.input_output_response(nlc, T[:nc], F1[0, :nc]),
                                        max(1, args.repeats // 2))
                Phi, Gam = zoh(loop.A, np.hstack([loop.B_u, loop.B_F]), dt)

                def updd(t, x, u, params):
                    return Phi @ x + Gam[:, 0] * law(t, x) + Gam[:, 1] * u[0]

                nld = control.nlsys(updd, out, states=n_x, inputs=1, outputs=3, dt=dt, name="cavf_dt")
                nd = cfg.steps(args.nl_discrete_span)
                tnd, rnd = median_time(lambda: control.input_output_response(nld, T[:nd], F1[0, :nd]),
                                        max(1, args.repeats // 2))
                scale = np.abs(rec.tip[0, :nc]).max()
                row.update({
                    "ours": "simulate_switched", "ours_s_per_s": t1 / sim_s,
                    "ours_batch20_s_per_record_s": t20 / (20 * sim_s),
                    "control": "input_output_response", "control_continuous_s_per_s": tnc / (nc * dt),
                    "control_continuous_span_s": nc * dt,
                    "control_discrete_s_per_s": tnd / (nd * dt), "control_discrete_span_s": nd * dt,
                    "dev_continuous_foh": float(np.abs(rnc.outputs[0] - rec.tip[0, :nc]).max() / scale),
                    "dev_discrete_zoh": float(np.abs(rnd.outputs[0] - rec.tip[0, :nd]).max()
                                              / np.abs(rec.tip[0, :nd]).max()),
                })
            rows.append(row)
        result["per_loop"] = rows
        result["per_loop_setup"] = {"scenario": "white-noise", "dt_s": dt, "hold_steps": hold,
                                    "record_s": sim_s, "batch_records": cfg.seeds}

    print()
    print(f"cost per simulated second [ms/s], white-noise loops, dt = {dt:g} s, one {sim_s:g} s record, "
          f"BLAS pinned to 1 thread, median of {args.repeats}")
    print(f"{'loop':7s} {'ours':>9s} {'ours/rec':>9s}  {'python-control':<22s} {'cont.':>9s} {'discrete':>9s}   "
          f"{'speed-up':>8s}  {'dev cont.':>9s} {'dev disc.':>9s}")
    print(f"{'':7s} {'1 rec':>9s} {'in 20':>9s}  {'':<22s} {'':>9s} {'(ZOH)':>9s}   {'vs disc.':>8s}")
    for r in rows:
        note = ""
        if r["control"] == "input_output_response":
            note = (f"   (continuous over {r['control_continuous_span_s']:g} s, discrete over "
                    f"{r['control_discrete_span_s']:g} s, scaled to 1 s)")
        print(f"{r['loop']:7s} {1e3 * r['ours_s_per_s']:9.2f} {1e3 * r['ours_batch20_s_per_record_s']:9.2f}  "
              f"{r['control']:<22s} {1e3 * r['control_continuous_s_per_s']:9.1f} "
              f"{1e3 * r['control_discrete_s_per_s']:9.1f}   "
              f"{r['control_discrete_s_per_s'] / r['ours_s_per_s']:7.1f}x  "
              f"{r['dev_continuous_foh']:9.1e} {r['dev_discrete_zoh']:9.1e}{note}")
    print("dev: largest |tip - ours| / largest |tip| over the run; 'cont.' forced_response interpolates the input "
          "linearly (FOH), input_output_response integrates the sign law in continuous time (RK45)")

    out = write_json(args.json, result)
    print(f"\nfigures written to {out}")
    return 0


def _child_cpu(cmd, env) -> tuple[float, float]:
    """(CPU seconds, wall seconds) of one run of ``cmd``: user + sys of the finished child (getrusage)."""
    import resource
    import time

    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), wall


# The build issue 17 names with its CPU time on the machine it was written on ("14.4 CPU-s from the command line
# against 8.3 for the earlier build (8ff8534)"): timed here beside the current sources, it scales this machine's
# seconds to that machine's, where the 5 s target was set.
ANCHOR_REF, ANCHOR_ISSUE_CPU_S = "8ff8534", 8.3


def _sources(root: str, ref: str, dest: Path, here: Path) -> str:
    """The ``python`` folder of git revision ``ref`` under ``dest``, with the compiled firmware module copied in
    and its bytecode compiled (as an installed package has it); its path."""
    import shutil

    dest.mkdir(parents=True)
    tar = subprocess.run(["git", "-C", root, "archive", ref, "python"], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=tar, check=True)
    for so in here.glob("_firmware*.so"):
        shutil.copy(so, dest / "python" / "smartbeam" / so.name)
    compileall.compile_dir(str(dest / "python"), quiet=1)
    return str(dest / "python")


def whole_report(baseline_ref, repeats: int, anchor: bool = False) -> dict:
    """CPU and wall seconds of `smartbeam --out DIR` (the whole report of the built-in case), current sources
    and optionally those of ``baseline_ref`` and of the issue's anchor build (:data:`ANCHOR_REF`), alternately,
    so that all see the same load; BLAS pinned to one thread in the children.  Every tree runs with its
    bytecode compiled, as an installed package does (PYTHONDONTWRITEBYTECODE in the caller's environment would
    otherwise make each run compile the package again: 0.1 s).

    The anchor predates slycot in the environment: with slycot importable, that build's python-control LQR
    takes slycot's solver, which refuses this case (SlycotArithmeticError), so the anchor runs with a stub that
    makes ``import slycot`` fail, as when it was measured."""
    import statistics

    import smartbeam

    here = Path(smartbeam.__file__).resolve().parent
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    runs: dict = {"current": [], "baseline": [], "anchor": []}
    with tempfile.TemporaryDirectory() as d:
        compileall.compile_dir(str(here), quiet=1)
        paths = {"current": str(here.parent)}
        root = subprocess.run(["git", "-C", str(Path(__file__).resolve().parent), "rev-parse", "--show-toplevel"],
                              check=True, capture_output=True, text=True).stdout.strip()
        # the anchor straight after the current tree in each round: the pair the scaling divides is back to back
        if anchor:
            stub = Path(d) / "no-slycot" / "slycot"
            stub.mkdir(parents=True)
            (stub / "__init__.py").write_text('raise ImportError("hidden: the anchor build predates slycot")\n')
            paths["anchor"] = str(stub.parent) + os.pathsep + _sources(root, ANCHOR_REF, Path(d) / "anchor", here)
        if baseline_ref:
            paths["baseline"] = _sources(root, baseline_ref, Path(d) / "baseline", here)
        for i in range(repeats):
            for name, pp in paths.items():
                e = dict(env, PYTHONPATH=pp)
                runs[name].append(_child_cpu([sys.executable, "-m", "smartbeam.cli", "--out", str(Path(d) / f"r{i}{name}")],
                                             e))
    out: dict = {"command": "smartbeam --out DIR (built-in case, BLAS 1 thread)", "repeats": repeats,
                 "target_cpu_s": 5.0}
    for name, rr in runs.items():
        if rr:
            out[name] = {"cpu_s": statistics.median(c for c, _ in rr), "wall_s": statistics.median(w for _, w in rr),
                         "runs": [{"cpu_s": c, "wall_s": w} for c, w in rr]}
            label = {"baseline": baseline_ref, "anchor": ANCHOR_REF}.get(name, "current")
            print(f"smartbeam (whole report), {label:8s}: CPU {out[name]['cpu_s']:6.2f} s, wall "
                  f"{out[name]['wall_s']:6.2f} s (median of {repeats})")
    if runs["baseline"]:
        out["baseline_ref"] = baseline_ref
        out["cpu_ratio_current_to_baseline"] = out["current"]["cpu_s"] / out["baseline"]["cpu_s"]
        print(f"CPU ratio current / {baseline_ref}: {out['cpu_ratio_current_to_baseline']:.3f}")
    out["target_met_here"] = bool(out["current"]["cpu_s"] < 5.0)
    if runs["anchor"]:
        # Per round, the current run over the anchor's run beside it: a shared machine's speed changes from one
        # minute to the next (here by 30 %), and a pair sees the same minute.
        paired = [c / a for (c, _), (a, _) in zip(runs["current"], runs["anchor"])]
        there = [r * ANCHOR_ISSUE_CPU_S for r in paired]
        out["anchor_ref"], out["anchor_issue_cpu_s"] = ANCHOR_REF, ANCHOR_ISSUE_CPU_S
        out["machine_scale"] = out["anchor"]["cpu_s"] / ANCHOR_ISSUE_CPU_S
        out["paired_ratio_current_to_anchor"] = paired
        out["current_cpu_s_on_issue_machine"] = statistics.median(there)
        out["current_cpu_s_on_issue_machine_range"] = [min(there), max(there)]
        out["target_met_on_issue_machine"] = bool(max(there) < 5.0)
        print(f"this machine / the issue's: x{out['machine_scale']:.2f} ({ANCHOR_REF}: {out['anchor']['cpu_s']:.2f} s "
              f"here, {ANCHOR_ISSUE_CPU_S:g} s there); the current build there, from each round's pair: "
              f"{out['current_cpu_s_on_issue_machine']:.2f} CPU-s (rounds {min(there):.2f}-{max(there):.2f}; "
              "target 5)")
    return out


if __name__ == "__main__":
    sys.exit(main())
