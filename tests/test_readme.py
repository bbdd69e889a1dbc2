"""The README against the package: its library example runs and prints what it says, and its command table is
in step with every command's --help (each option of --help is in the README's line, and no option is listed
there that --help does not have)."""

from __future__ import annotations

import contextlib
import io
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _section(title: str) -> str:
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## )", README, re.S | re.M)
    assert m, f"README has no section '## {title}'"
    return m.group(1)


def test_library_example_runs_and_prints_what_it_says():
    code = re.search(r"```python\n(.*?)```", _section("As a library"), re.S).group(1)
    out = io.StringIO()
    ns: dict = {}
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md (As a library)", "exec"), ns)
    lines = out.getvalue().splitlines()
    assert len(lines) == 5
    assert lines[0].startswith("[") and "11.64" in lines[0] and "372.7" in lines[0]
    assert float(lines[1]) == pytest.approx(-3.24, abs=0.005)
    assert "stable" in lines[2] and "0.999702" in lines[2] and "UNSTABLE" not in lines[2]
    assert lines[3] == "True"                                        # the shipped design passes the gate
    assert float(lines[4]) == pytest.approx(278.3, abs=0.05)
    assert ns["on_truth"].stable and ns["on_design"].stable
    # the python-control record is the package's own loop (1e-9: the same double arithmetic, another order)
    import numpy as np
    import smartbeam

    ref = smartbeam.run_scenario(ns["dset"], "lqg_x_initial", "initial", ns["T"].size)
    assert np.max(np.abs(ns["r"].outputs[1] - ref.u)) <= 1e-9 * np.max(np.abs(ref.u))


def _help_options(argv) -> set:
    from smartbeam.cli.app import build_parser

    p = build_parser(full=True)
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        p.parse_args([*argv, "--help"])
    return set(re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", out.getvalue())) - {"--help", "--version"}


def _readme_row(command: str) -> str:
    rows = [l for l in _section("Commands").splitlines() if l.startswith(f"| `{command}")]
    assert len(rows) == 1, f"README's command table has {len(rows)} rows for {command}"
    return re.split(r"(?<!\\)\|", rows[0])[1]  # cells split on unescaped pipes


@pytest.mark.parametrize("argv, row", [([], "smartbeam` (= `smartbeam study`)"), (["modes"], "smartbeam modes"),
                                       (["codegen"], "smartbeam codegen"),
                                       (["robustness"], "smartbeam robustness")])
def test_readme_command_table_matches_help(argv, row):
    want = _help_options(argv)
    got = set(re.findall(r"(--[a-z][a-z0-9-]*)", _readme_row(row)))
    assert got == want, f"README lists {sorted(got - want)} that --help lacks, lacks {sorted(want - got)}"


@pytest.mark.skipif(shutil.which("smartbeam-loop") is None, reason="the native executable is not installed")
def test_readme_loop_row_matches_its_help():
    p = subprocess.run(["smartbeam-loop", "--help"], capture_output=True, text=True, timeout=30)
    assert p.returncode == 0
    want = set(re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", p.stdout)) - {"--help"}
    got = set(re.findall(r"(--[a-z][a-z0-9-]*)", _readme_row("smartbeam-loop")))
    assert got == want, f"README lists {sorted(got - want)} that --help lacks, lacks {sorted(want - got)}"
