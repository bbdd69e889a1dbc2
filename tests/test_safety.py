"""Issue 9: nothing lost, nothing mixed, nothing silently wrong (data safety, header integrity, error paths)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from smartbeam import report

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args, cwd=None, timeout=600, env=None):
    return subprocess.run([sys.executable, "-m", "smartbeam.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env=env)


# ---------------------------------------------------------------------------------------------------------------
# 1. A report replaces only what a report wrote
# ---------------------------------------------------------------------------------------------------------------
def _fake_report(folder: Path, names=("report.md", "results.json")):
    folder.mkdir(parents=True, exist_ok=True)
    for n in names:
        (folder / n).write_text("x")


def test_folder_with_report_names_and_a_user_folder_is_refused(tmp_path):
    p = tmp_path / "p"
    _fake_report(p)
    (p / "src").mkdir()
    (p / "src" / "main.c").write_text("c")
    with pytest.raises(ValueError, match="src"):
        report.check_output_folder(p)


def test_legacy_report_without_manifest_is_replaced_and_nothing_beside_it_touched(tmp_path):
    p = tmp_path / "p"
    _fake_report(p, ("report.md", "results.json", "fig3_initial_velocity_feedback.png"))
    sibling = tmp_path / ".p.old"  # a user's folder that happens to have the old fixed name
    sibling.mkdir()
    (sibling / "keep.txt").write_text("mine")
    new = tmp_path / ".new"
    _fake_report(new, ("report.md", "results.json", report.MANIFEST))
    report.replace_folder(new, p)
    assert sorted(q.name for q in p.iterdir()) == sorted(["report.md", "results.json", report.MANIFEST])
    assert (sibling / "keep.txt").read_text() == "mine"
    assert sorted(q.name for q in tmp_path.iterdir()) == [".p.old", "p"]  # no temporary folder left


def test_manifest_report_refuses_a_file_added_later(tmp_path):
    p = tmp_path / "p"
    _fake_report(p, ("report.md", "results.json", "extra_figure.png"))
    (p / report.MANIFEST).write_text("# head\nreport.md\nresults.json\nextra_figure.png\n")
    assert report.check_output_folder(p) == p.resolve()  # only the manifest's files: accepted
    (p / "notes.txt").write_text("user notes")
    with pytest.raises(ValueError, match="notes.txt"):
        report.check_output_folder(p)


def test_study_refuses_a_folder_with_user_files_and_keeps_them(tmp_path):
    p = tmp_path / "p"
    _fake_report(p)
    (p / "src").mkdir()
    (p / "src" / "main.c").write_text("c")
    r = _cli("study", "--out", p, "--duration", 0.2, "--seeds", 2, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "src" in r.stderr and "Traceback" not in r.stderr
    assert (p / "src" / "main.c").read_text() == "c"


# ---------------------------------------------------------------------------------------------------------------
# 2. gen_headers.py --check compares the whole text
# ---------------------------------------------------------------------------------------------------------------
COMMITTED = ROOT / "firmware" / "generated"


@pytest.fixture(scope="module")
def gen():
    from smartbeam import codegen
    from smartbeam.discretise import Options

    return codegen.generate(None, Options(), allow_spillover=True)


def _copy_committed(dst: Path) -> Path:
    dst.mkdir()
    for f in COMMITTED.glob("*.h"):
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


def test_check_names_the_first_line_of_an_appended_override(gen, tmp_path):
    from smartbeam import codegen

    d = _copy_committed(tmp_path / "h")
    assert codegen.text_differences(gen, d) == []
    f = d / "smartbeam_lqg_x_initial.h"
    n_lines = f.read_text().count("\n")
    with open(f, "a") as fh:
        fh.write("static const double sb_zero_H[8]={0};\n#define sb_lqg_x_initial_H sb_zero_H\n")
    probs = codegen.text_differences(gen, d)
    assert len(probs) == 1
    assert "smartbeam_lqg_x_initial.h" in probs[0] and f"line {n_lines + 1} differs" in probs[0]
    assert "sb_zero_H" in probs[0]


def test_check_reports_a_hex_float_edit_without_a_traceback(gen, tmp_path):
    d = _copy_committed(tmp_path / "h")
    f = d / "smartbeam_plant.h"
    text = f.read_text()
    lines = text.split("\n")
    i = next(j for j, ln in enumerate(lines) if ln.startswith("    ") and "," in ln)
    lines[i] = "    0x1.8p+1," + lines[i].split(",", 1)[1]
    f.write_text("\n".join(lines))
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_headers.py"), "--check", "--allow-spillover",
                        "--out", str(d)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    assert f"line {i + 1} differs" in r.stderr and "0x1.8p+1" in r.stderr
