"""Issue 14, items 5, 9-12 and the unclear messages (cases and command lines): degenerate case values refused
in one line naming the field, the model's memory estimated before assembling, every loop bounded, a case file
that is not a regular file refused, valid input never an internal error (exit 70), a non-ASCII case path
escaped in the header comment, a full file-size limit one line."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from smartbeam.model.case import builtin_case_path, load_case

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "python"), "OPENBLAS_NUM_THREADS": "1"}


def _cli(*args, cwd, timeout=300, preexec_fn=None):
    return subprocess.run([sys.executable, "-m", "smartbeam.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env=ENV, preexec_fn=preexec_fn)


def _case(tmp_path, old, new, name="c.toml", extra=""):
    text = builtin_case_path().read_text(encoding="utf-8")
    for o, n in zip(old if isinstance(old, tuple) else (old,), new if isinstance(new, tuple) else (new,)):
        assert o in text, o
        text = text.replace(o, n)
    p = tmp_path / name
    p.write_text(text + extra, encoding="utf-8")
    return p


def _one_line_error(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    for n in needles:
        assert n in last, last
    return last


def test_shear_correction_1e_300_is_refused_naming_the_field(tmp_path):
    # Item 5: modes at 1.6e-146 Hz with exit 0; item 12: exit 70 in codegen.
    p = _case(tmp_path, "shear_correction = 0.8333333333333334", "shear_correction = 1e-300")
    for cmd in ("modes", "codegen"):
        r = _cli(cmd, "--case", p, *(["--out", tmp_path / "h"] if cmd == "codegen" else []), cwd=tmp_path)
        _one_line_error(r, "beam.shear_correction", "1e-300", "[0.1, 1]")
    assert not (tmp_path / "h").exists()


def test_a_patch_material_without_d31_is_named(tmp_path):
    # Unclear messages: d31 = d33 = d15 = 0 gave "math domain error" (exit 70).
    extra = ("\n[materials.INERT]\nkind = \"piezo\"\nc11 = 131.1e9\nc12 = 79.84e9\nc13 = 84.39e9\nc33 = 123.1e9\n"
             "c44 = 25.64e9\nc66 = 25.64e9\nd31 = 0.0\nd33 = 0.0\nd15 = 0.0\nepsT11_rel = 1800.0\n"
             "epsT33_rel = 2100.0\nrho = 7800.0\n")
    text = builtin_case_path().read_text(encoding="utf-8")
    head, sep, rest = text.partition("# The control study")
    p = tmp_path / "c.toml"
    p.write_text(head.replace('material = "PXE-5"', 'material = "INERT"') + extra + "\n" + sep + rest,
                 encoding="utf-8")
    r = _cli("codegen", "--case", p, "--out", tmp_path / "h", cwd=tmp_path)
    _one_line_error(r, "patches[0].material", "'INERT'", "d31 = 0", "d33 = 0", "d15 = 0")


def test_zero_damping_is_no_internal_error(tmp_path):
    # Item 12: damping = [0, 0, 0, 0] gave exit 70 in codegen.
    p = _case(tmp_path, "damping = [0.0171, 0.0072, 0.0042, 0.0041]", "damping = [0, 0, 0, 0]")
    r = _cli("codegen", "--case", p, "--out", tmp_path / "h", "--controllers", "lqg_x", cwd=tmp_path)
    assert r.returncode in (0, 2, 3), r.stderr
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr


def test_a_fifo_case_file_is_refused_at_once(tmp_path):
    # Item 11: --case on a FIFO blocked for ever.
    fifo = tmp_path / "case.toml"
    os.mkfifo(fifo)
    for cmd in ("modes", "codegen"):
        r = _cli(cmd, "--case", fifo, cwd=tmp_path, timeout=60)
        _one_line_error(r, "is a FIFO, not a regular file")
    with pytest.raises(ValueError, match="is a folder, not a regular file"):
        load_case(tmp_path)


def test_a_non_ascii_case_path_is_escaped_in_the_header_comment(tmp_path):
    # Unclear messages: "comment text ... not ASCII" (exit 2) for a case named cäse.toml.
    p = _case(tmp_path, "elements = 160", "elements = 160", name="c\u00e4se \u65e5.toml")
    r = _cli("codegen", "--case", p, "--out", tmp_path / "h", "--controllers", "lqg_x", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for f in (tmp_path / "h").iterdir():
        data = f.read_bytes()
        assert data.isascii()
        if f.suffix == ".h":
            assert b"--case c\\xe4se \\u65e5.toml" in data


def test_a_100_m_beam_is_refused_quickly_naming_the_budget(tmp_path):
    # Item 10: a 100 m beam (f1 = 1.6e-4 Hz) hung codegen for minutes (sensor_range stepped rate/f1 times; the
    # truth plant asked for ~3300 modes). Now each stage states its budget and refuses above it. (Patches of
    # 5 cm on 5 cm elements: the mesh stays small.)
    p = _case(tmp_path, ("length = 0.400", "elements = 160", "start = 0.005", "length = 0.030"),
              ("length = 100.0", "elements = 2000", "start = 0.05", "length = 0.05"))
    r = _cli("codegen", "--case", p, "--out", tmp_path / "h", cwd=tmp_path, timeout=120)
    _one_line_error(r, "--truth-cutoff", "budget of 200")
    assert not (tmp_path / "h").exists()
    # The reversal response's budget, checked before any of its work (rate / f1 = 6e7 steps).
    from types import SimpleNamespace

    import numpy as np
    from smartbeam.discrete.plants import MAX_REVERSAL_STEPS, sensor_range

    with pytest.raises(ValueError, match=f"budget of {MAX_REVERSAL_STEPS:g}"):
        sensor_range(SimpleNamespace(rate_hz=1e4, freq_hz=np.array([1.64e-4])), None, None)


def test_the_model_memory_is_estimated_before_assembling(tmp_path, monkeypatch):
    # Item 9: a valid 0.9 MB case (1e6 elements, 8000 one-element patches) grew to 24 GB and was killed.
    text = builtin_case_path().read_text(encoding="utf-8")
    head = text[:text.index("[[patches]]")]
    tail = text[text.index("[mesh]"):text.index("# The control study")]
    le = 0.4 / 1_000_000
    patches = "".join(
        f'[[patches]]\nname="p{i}"\nrole="{"actuator" if i == 0 else "sensor"}"\nface="{"top" if i % 2 == 0 else "bottom"}"\n'
        f'start={(1 + (i // 2) * 2) * le:.7g}\nlength=4e-7\nthickness=0.001\nmaterial="PXE-5"\n' for i in range(8000))
    p = tmp_path / "huge.toml"
    p.write_text(head + patches + tail.replace("elements = 160", "elements = 1000000"), encoding="utf-8")
    assert p.stat().st_size < 1 << 20
    r = _cli("modes", "--case", p, cwd=tmp_path, timeout=120)
    last = _one_line_error(r, "mesh.elements", "1000000 with 8000 patches", "GB")
    assert "above the bound of 16 GB" in last or "available" in last
    # The other bound: the machine's available memory, with the numbers.
    from smartbeam.model import assembly

    monkeypatch.setattr(assembly, "available_memory_bytes", lambda: 50e6)
    with pytest.raises(ValueError, match=r"about 0\.101 GB .* above the 0\.05 GB this machine has available"):
        assembly.check_memory(load_case())


def test_the_estimate_covers_the_measured_peaks():
    # The constants' sources (assembly.py): 171 MB at 2e4 elements, 596 MB at 1e5 (peak RSS of build()). The
    # estimate must not fall below them (it is a bound), nor be more than twice as large (then it refuses cases
    # that fit).
    from dataclasses import replace

    from smartbeam.model.assembly import model_memory_bytes

    base = load_case()
    for ne, peak in ((20_000, 171e6), (100_000, 596e6)):
        est = model_memory_bytes(replace(base, elements=ne))
        assert peak <= est <= 2 * peak, (ne, est)


def test_a_file_size_limit_is_one_line_and_nothing_is_left(tmp_path):
    # Unclear messages: "error: None: File too large".
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.RLIM_INFINITY))

    r = _cli("codegen", "--out", tmp_path / "h", "--controllers", "lqg_x", cwd=tmp_path, preexec_fn=limit)
    _one_line_error(r, "File too large", "file-size limit")
    assert list(tmp_path.iterdir()) == []


def test_a_study_with_a_short_settling_record_says_not_settled():
    # Item 4: a study with settling_record = 0.365 printed open 0.364 s and CGVF 0.359 s (true 2.36 s and about
    # 0.5 s): the last sample happened to be inside the band. Now "> record" (inf) for both.
    import copy
    import math
    from dataclasses import replace

    from smartbeam.control.studyconfig import study_config
    from smartbeam.model.build import build
    from smartbeam.model.case import case_from_dict, tomllib
    from smartbeam.studies.study import run_study

    raw = tomllib.loads(builtin_case_path().read_text(encoding="utf-8"))
    d = copy.deepcopy(raw)
    d["study"]["settling_record"] = 0.365
    bm = build(case_from_dict(d))
    cfg = replace(study_config(bm.case), duration=0.2, seeds=2)
    res = run_study(bm, cfg, ambiguities=False)
    for name in ("open", "CGVF"):
        assert res.metrics[name]["settling_5pct_s"] == math.inf, (name, res.metrics[name]["settling_5pct_s"])
