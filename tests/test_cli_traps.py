"""The command line's traps (issue 19, item 6) and the public surface's one naming (item 5)."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from smartbeam.cli import app
from smartbeam.errors import CaseError, InputError, OptionError, RefusedError, SmartbeamError, StabilityError


def _run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "smartbeam", *map(str, args)], capture_output=True, text=True,
                          timeout=kw.pop("timeout", 120), **kw)


def test_an_option_before_the_subcommand_is_applied_not_dropped(tmp_path):
    """`smartbeam --case FILE modes` reads FILE (here: a missing one, so the run must name it)."""
    missing = tmp_path / "mine.toml"
    p = _run("--case", missing, "modes")
    assert p.returncode == 2
    assert "mine.toml" in p.stderr


def test_an_option_the_subcommand_lacks_is_refused():
    p = _run("--duration", "3", "codegen")
    assert p.returncode == 2
    assert "--duration is not an option of 'smartbeam codegen'" in p.stderr


def test_an_option_given_twice_differently_is_refused(tmp_path):
    p = _run("--case", tmp_path / "a.toml", "modes", "--case", tmp_path / "b.toml")
    assert p.returncode == 2
    assert "given twice" in p.stderr


def test_the_leading_option_reaches_the_parsed_arguments():
    parser = app.build_parser(["--case", "x.toml", "modes"])
    args = parser.parse_args(["--case", "x.toml", "modes"])
    app._apply_leading_options(parser, parser._smartbeam_sub, args)
    assert args.case == "x.toml" and args.command == "modes"
    args = parser.parse_args(["--out", "r"])   # no subcommand: the study's own options
    app._apply_leading_options(parser, parser._smartbeam_sub, args)
    assert args.out == "r" and args.func is app.cmd_study


def test_a_closed_pipe_ends_quietly():
    """`smartbeam modes | true`: no traceback, no message; the status is SIGPIPE's (141)."""
    p = subprocess.run(f"'{sys.executable}' -m smartbeam modes --json | true; echo \"rc=${{PIPESTATUS[0]}}\"",
                       shell=True, executable="/bin/bash", capture_output=True, text=True, timeout=120)
    assert "Traceback" not in p.stderr and "Error" not in p.stderr, p.stderr
    assert p.stdout.strip() in ("rc=141", "rc=0"), p.stdout   # 0 when the output fitted the pipe before it closed


def test_modes_json_carries_what_made_it():
    p = _run("modes", "--json")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["schema_version"] == app.MODES_SCHEMA_VERSION
    assert rep["generator"] == "smartbeam"
    import smartbeam

    assert rep["generator_version"] == smartbeam.__version__
    assert rep["input_hash"].startswith("sha256:") and len(rep["input_hash"]) == 7 + 64
    q = _run("modes", "--json", "--electrode", "equipotential")
    assert json.loads(q.stdout)["input_hash"] != rep["input_hash"]   # the option is an input


@pytest.mark.parametrize("name", sorted(app.COMMAND_MODULES))
def test_the_help_list_says_what_the_command_says(name):
    """The one-line summaries `smartbeam --help` shows without loading a command are the command's own."""
    full = app.build_parser(full=True)
    sub = full._smartbeam_sub
    real = {a.dest: a.help for a in sub._choices_actions}
    assert real[name] == app.COMMAND_MODULES[name][1]


def test_errors_are_one_hierarchy():
    for cls in (InputError, CaseError, OptionError):
        assert issubclass(cls, InputError) and issubclass(cls, SmartbeamError) and issubclass(cls, ValueError)
    assert issubclass(StabilityError, RefusedError) and not issubclass(RefusedError, InputError)


@pytest.mark.parametrize("exc, code", [(CaseError("f", 1, "no"), 2), (OptionError("--x", 1, "no"), 2),
                                       (StabilityError("refused", ()), 3), (ValueError("numpy said"), 70),
                                       (FileNotFoundError(2, "No such file", "/x"), 2)])
def test_the_exit_code_follows_the_error_type(monkeypatch, capsys, exc, code):
    """Bad input by type (InputError, an OSError on a path), a refusal by type; a bare ValueError is a bug (70),
    wherever it was raised."""
    def boom(args):
        raise exc

    monkeypatch.setattr(app, "cmd_modes", boom)
    monkeypatch.setattr(app, "_internal_error", lambda e: 70)
    assert app.main(["modes"]) == code


def test_run_scenario_takes_the_papers_names(shipped):
    from smartbeam.discrete.reference import run_scenario

    a = run_scenario(shipped, "LQG-x", "initial", 200)
    b = run_scenario(shipped, "lqg_x_initial", "initial", 200)
    np.testing.assert_array_equal(a.u, b.u)   # the same controller, bit for bit
    assert np.max(np.abs(a.u)) > 1.0
    c = run_scenario(shipped, "LQG-x", "white-noise", 200)     # the name takes the scenario's design
    d = run_scenario(shipped, "lqg_x_white_noise", "white-noise", 200)
    np.testing.assert_array_equal(c.u, d.u)
    with pytest.raises(OptionError, match="unknown"):
        run_scenario(shipped, "PID", "initial", 10)


def test_closed_loop_outputs_by_name(shipped):
    import control

    import smartbeam

    lqg = shipped.controllers["lqg_x_initial"]
    loop = smartbeam.closed_loop(shipped.truth, lqg)
    T = np.arange(50) * lqg.ts_s
    r = control.forced_response(loop, T, np.ones_like(T))
    np.testing.assert_array_equal(r.outputs["w_tip"], r.outputs[0])
    np.testing.assert_array_equal(r.outputs["phi_a"], r.outputs[1])
    assert abs(r.outputs["w_tip"][-1]) > 0


def test_cavf_design_to_control_is_the_studys_sign_law(model):
    """CAVFDesign.to_control(): u = A sign(-s c_1 eta_1') inside [t_on, t_off), 0 outside (closedloop.cavf_loop)."""
    from smartbeam.control.designs import design_scenario

    bm, cfg = model
    d = design_scenario(bm.ss, cfg.designs["initial"], cfg)["CAVF"]
    K = d.to_control()
    r = bm.ss.omega.size
    x = np.zeros(2 * r)
    x[r] = 1e-3                                   # a positive first-mode velocity
    expect = d.amplitude * np.sign(-d.sign * float(d.C_v[0] @ x))
    assert expect != 0
    assert np.isfinite(d.t_off)                   # the paper's window: on from t_on, off at 0.2 s
    t_in = 0.5 * (d.t_on + d.t_off)
    assert float(K.output(t_in, [], x)[0]) == expect
    assert float(K.output(t_in, [], -x)[0]) == -expect
    assert float(K.output(d.t_off + 0.01, [], x)[0]) == 0.0


def test_smartbeam_loop_says_its_version_and_its_headers():
    import shutil

    import smartbeam
    from smartbeam.codegen.command import UMBRELLA_FILE
    from smartbeam.codegen.headers import parse_header

    exe = shutil.which("smartbeam-loop", path=os.path.dirname(sys.executable)) or shutil.which("smartbeam-loop")
    assert exe, "smartbeam-loop is installed by tools/setup.sh"
    p = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=30)
    assert p.returncode == 0, p.stderr
    root = os.path.join(os.path.dirname(__file__), "..", "firmware", "generated")
    with open(os.path.join(root, UMBRELLA_FILE), encoding="ascii") as fh:
        ih = parse_header(fh.read())["macros"]["SB_GENERATED_INPUT_HASH"]
    assert p.stdout.strip() == f"smartbeam-loop {smartbeam.__version__} (headers: smartbeam {smartbeam.__version__}, input hash {ih})"
