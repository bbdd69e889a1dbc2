"""Issue 14 item 5 (last part): a member header edited after generation (LQG-x's gain sign flipped) built
through smartbeam_add_header_set; only gen_headers --check saw it.  The set header now pins each member's
sha256 and the CMake function checks them when the build is configured."""

from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from smartbeam.codegen import headers

PIN = re.compile(r'^#define SB_[A-Z0-9_]+_FILE_SHA256 "([0-9a-f]{64})"  /\* sha256 of (smartbeam_[a-z0-9_]+\.h) \*/$',
                 re.M)

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "firmware" / "generated"


def _configure(tmp_path: Path, header_dir: Path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed")
    src = tmp_path / "consumer"
    src.mkdir(exist_ok=True)
    (src / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.16)\nproject(consumer NONE)\n"
        f'include("{ROOT / "cmake" / "smartbeamFunctions.cmake"}")\n'
        f'smartbeam_add_header_set(user_headers DIRECTORY "{header_dir}" C_ONLY)\n')
    return subprocess.run(["cmake", "-S", str(src), "-B", str(tmp_path / "build")], capture_output=True, text=True,
                          timeout=120)


def _flip_gain_sign(path: Path) -> None:
    """The first number of the gain array H of an LQG header, its sign flipped."""
    text = path.read_text()
    start = text.index("sb_lqg_x_initial_H[")
    body = text.index("{", start) + 1
    while text[body] in " \n":
        body += 1
    num_end = text.index(",", body)
    num = text[body:num_end]
    flipped = num[1:] if num.startswith("-") else "-" + num
    path.write_text(text[:body] + flipped + text[num_end:])


def test_the_committed_set_pins_every_member_and_configures(tmp_path):
    umbrella = (COMMITTED / "smartbeam_generated.h").read_text()
    pins = {f: h for h, f in PIN.findall(umbrella)}
    assert sorted(pins) == sorted(headers.set_members(umbrella))
    for f, h in pins.items():
        assert hashlib.sha256((COMMITTED / f).read_bytes()).hexdigest() == h
    r = _configure(tmp_path, COMMITTED)
    assert r.returncode == 0, r.stderr


def test_a_member_with_a_flipped_gain_sign_fails_to_configure(tmp_path):
    d = tmp_path / "h"
    shutil.copytree(COMMITTED, d)
    _flip_gain_sign(d / "smartbeam_lqg_x_initial.h")
    r = _configure(tmp_path, d)
    assert r.returncode != 0
    assert "smartbeam_lqg_x_initial.h is not the header its set header pins" in " ".join(r.stderr.split())


def test_an_edit_after_configuring_stops_the_next_build(tmp_path):
    d = tmp_path / "h"
    shutil.copytree(COMMITTED, d)
    assert _configure(tmp_path, d).returncode == 0
    _flip_gain_sign(d / "smartbeam_lqg_x_initial.h")
    # The members are configure dependencies: the next build re-runs the check.
    r = subprocess.run(["cmake", "--build", str(tmp_path / "build")], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert "smartbeam_lqg_x_initial.h is not the header its set header pins" in " ".join((r.stdout + r.stderr).split())
