"""The package's layout (issue 19): layers that point down only, no cycles, modules of one job and bounded size."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

import smartbeam

PKG = Path(smartbeam.__file__).resolve().parent
ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 500   # issue 19: no Python module over 500 lines


def test_import_linter_contracts_hold():
    """pyproject.toml's [tool.importlinter] contracts (layers, acyclic siblings) on the installed package."""
    exe = Path(sys.executable).with_name("lint-imports")
    if not exe.exists():
        pytest.skip("import-linter is not installed (pip install .[test])")
    p = subprocess.run([str(exe), "--no-cache", "--config", str(ROOT / "pyproject.toml")], capture_output=True,
                       text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-2000:]
    assert "0 broken" in p.stdout


@pytest.mark.parametrize("path", sorted(PKG.rglob("*.py")), ids=lambda p: str(p.relative_to(PKG)))
def test_no_module_over_the_limit(path):
    n = len(path.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"{path.relative_to(PKG)} has {n} lines (> {MAX_LINES}): split it by job"


def _upward_lazy_imports():
    """(module, imported) pairs of imports inside functions that reach a higher layer than their module's."""
    order = ["_version", "errors", "ids", "fileio", "blas", "provenance", "model", "control", "discrete",
             "analysis", "pipeline", "interop", "codegen", "studies", "report", "api", "cli"]
    out = []
    for path in PKG.rglob("*.py"):
        rel = path.relative_to(PKG).with_suffix("").parts
        top = rel[0]
        if top not in order:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef):
                for sub in ast.walk(node):
                    if isinstance(sub, ast.ImportFrom) and sub.level:
                        base = list(rel[:-1])[:len(rel) - sub.level]
                        target = (base + (sub.module.split(".") if sub.module else []))
                        t = target[0] if target else None
                        if t in order and order.index(t) > order.index(top):
                            out.append((".".join(rel), ".".join(target), node.name))
    return out


def test_the_only_upward_imports_are_the_to_control_methods():
    bad = [x for x in _upward_lazy_imports() if x[2] != "to_control"]
    assert not bad, bad


def test_help_does_not_load_scipy_or_control():
    """`smartbeam --help` parses arguments only: the numerics load when a command runs."""
    code = ("import sys; from smartbeam.cli.app import build_parser; build_parser(); "
            "print(','.join(m for m in ('scipy', 'control', 'matplotlib') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                       env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "", f"--help loads {p.stdout.strip()}"
