"""Code generation (smartbeam.codegen.command, smartbeam.codegen.headers): the committed headers, the contract's names and
kinds, determinism, atomic writes, refusals and bad arguments.

Tolerances, each with its reason:
* committed headers against a regeneration: the input hash, strings and integers exactly; every double within
  1e-9 of the largest magnitude of its array: LAPACK/BLAS builds may differ in the last bits of the Riccati
  solutions and eigenvectors, far below 1e-9; entries that are rounding noise (LQG-x's gains on the modes it
  does not weight, 1e-14 of the largest) have no reproducible digits, hence norm-wise, not element-wise.
* the initial field's tip from the header's C and x0 against SB_PLANT_INITIAL_TIP_M: 1e-12 relative, one dot
  product of 28 terms.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from smartbeam.codegen.command import compiled_plant

from smartbeam._version import __version__
from smartbeam.codegen import command as codegen
from smartbeam.model.case import case_source
from smartbeam.codegen import headers
from smartbeam.ids import CONTROLLER_IDS
from smartbeam.discrete.contract import Options
from smartbeam.errors import StabilityError

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "firmware" / "generated"
ALL_FILES = [f"smartbeam_{c}.h" for c in CONTROLLER_IDS] + ["smartbeam_plant.h", "smartbeam_generated.h"]


# Its module fixtures are expensive: the whole file on one xdist worker (--dist loadgroup), so they are made once.
pytestmark = pytest.mark.xdist_group("test_codegen")


@pytest.fixture(scope="module")
def gen():
    return codegen.generate(None, Options())


# ------------------------------------------------------------------------------------------ committed headers

def test_committed_headers_agree_with_a_regeneration(gen):
    assert sorted(gen.files) == sorted(ALL_FILES)
    assert sorted(p.name for p in COMMITTED.glob("*.h")) == sorted(ALL_FILES)
    for f in ALL_FILES:
        committed = headers.parse_header((COMMITTED / f).read_text())["macros"]
        hashes = [v for k, v in committed.items() if k.endswith("_INPUT_HASH")]
        assert hashes == [gen.meta.input_hash], f       # the input hash: exactly
    assert codegen.compare(gen, COMMITTED, rtol=1e-9) == []


def test_determinism_same_inputs_same_bytes(gen):
    again = codegen.generate(None, Options())
    assert list(again.files) == list(gen.files)
    for f in gen.files:
        assert again.files[f].encode() == gen.files[f].encode(), f


def test_input_hash_covers_the_inputs(tmp_path):
    data, _ = case_source(None)
    h0 = codegen.input_hash(data, Options())
    assert re.fullmatch(r"sha256:[0-9a-f]{64}", h0)
    for opts in (Options(rate_hz=20000.0), Options(truth_cutoff_hz=4000.0), Options(predictor=True),
                 Options(cgvf_corner_hz=1500.0)):
        assert codegen.input_hash(data, opts) != h0
    # The corner is hashed resolved: rate/5 given explicitly is the same design.
    assert codegen.input_hash(data, Options(cgvf_corner_hz=2000.0)) == h0
    copy = tmp_path / "paper.toml"
    copy.write_bytes(data)
    assert codegen.input_hash(case_source(copy)[0], Options()) == h0
    copy.write_bytes(data + b"\n# a comment changes the bytes\n")
    assert codegen.input_hash(case_source(copy)[0], Options()) != h0


# --------------------------------------------------------------------------------------------- the contract

CONTROLLER_MACROS = {"GENERATOR_VERSION": str, "INPUT_HASH": str, "NZ": int, "RATE_HZ": float, "TS_S": float,
                     "LAW": int, "AMPLITUDE_V": float, "ON_START_STEP": int, "ON_STOP_STEP": int, "U_MAX_V": float,
                     "Y_MAX_V": float}
PLANT_MACROS = {"GENERATOR_VERSION": str, "INPUT_HASH": str, "N_MODES": int, "NX": int, "RATE_HZ": float,
                "TS_S": float, "NOISE_STD_N": float, "NOISE_HOLD_STEPS": int, "INITIAL_TIP_M": float,
                "INITIAL_FORCE_N": float}


def test_controller_headers_follow_the_contract(gen):
    for cid in CONTROLLER_IDS:
        text = gen.files[f"smartbeam_{cid}.h"]
        P, p = "SB_" + cid.upper(), "sb_" + cid
        h = headers.parse_header(text)
        mac, arr = h["macros"], h["arrays"]
        for name, kind in CONTROLLER_MACROS.items():
            assert isinstance(mac[f"{P}_{name}"], kind), (cid, name)
        nz = mac[f"{P}_NZ"]
        assert nz >= 1 and mac[f"{P}_GENERATOR_VERSION"] == __version__
        assert mac[f"{P}_RATE_HZ"] == 10000.0 and mac[f"{P}_TS_S"] == 1e-4
        assert mac[f"{P}_U_MAX_V"] == 300.0 and mac[f"{P}_Y_MAX_V"] == gen.dset.sensor_range["y_max_v"] == 500.0
        sizes = {"F": nz * nz, "G": nz, "H": nz, "J": 1, "P": nz * nz, "Q": nz, "S": nz, "Z0": nz}
        assert {k: v.size for k, v in arr.items()} == {f"{p}_{k}": v for k, v in sizes.items()}
        assert headers.array_sizes(text) == {f"{p}_{k}": v for k, v in sizes.items()}
        law = mac[f"{P}_LAW"]
        if cid.startswith("cavf"):
            assert law == 1 and mac[f"{P}_AMPLITUDE_V"] == 250.0
            assert mac[f"{P}_ON_STOP_STEP"] == (2000 if cid.endswith("initial") else -1)
        else:
            assert law == 0 and mac[f"{P}_AMPLITUDE_V"] == 0.0 and mac[f"{P}_ON_STOP_STEP"] == -1
        assert f"#ifndef SMARTBEAM_{cid.upper()}_H" in text and text.endswith(f"#endif /* SMARTBEAM_{cid.upper()}_H */\n")


def test_plant_header_follows_the_contract(gen):
    h = headers.parse_header(gen.files["smartbeam_plant.h"])
    mac, arr = h["macros"], h["arrays"]
    for name, kind in PLANT_MACROS.items():
        assert isinstance(mac[f"SB_PLANT_{name}"], kind), name
    n, nx = mac["SB_PLANT_N_MODES"], mac["SB_PLANT_NX"]
    # the rig truth compiled (issue 15): 14 FE modes to 5 kHz + the amplifier/high-pass and anti-alias blocks
    assert nx == 2 * n and n == 16
    pl, x0c = compiled_plant(gen.dset)
    sizes = {"Ad": 4 * n, "Bd": 4 * n, "C": 2 * nx, "D": 4, "x0_initial": nx, "freq_hz": n, "zeta": n}
    assert {k: v.size for k, v in arr.items()} == {f"sb_plant_{k}": v for k, v in sizes.items()}
    # The static correction of the truncated modes (smartbeam.model.statics) reaches the sensor through the
    # amplifier and the filters (states): no sensor feedthrough; the tip keeps its share of the force's.
    assert np.array_equal(arr["sb_plant_D"], pl.D.ravel()) and arr["sb_plant_D"][0] == arr["sb_plant_D"][1] == 0.0
    assert arr["sb_plant_D"][3] > 0
    assert mac["SB_PLANT_NOISE_STD_N"] == pytest.approx(0.02, rel=1e-15) and mac["SB_PLANT_NOISE_HOLD_STEPS"] == 10
    C = arr["sb_plant_C"].reshape(2, nx)
    x0 = arr["sb_plant_x0_initial"]
    # The tip at release: the retained modes' static shape plus the truncated modes' share D F_0 (the force that
    # held the beam is still held over the interval before the first sample): the FE static tip, 1.5 mm.
    D = arr["sb_plant_D"].reshape(2, 2)
    assert C[1] @ x0 + D[1, 1] * gen.dset.initial_force_n == pytest.approx(mac["SB_PLANT_INITIAL_TIP_M"], rel=1e-9)
    assert mac["SB_PLANT_INITIAL_TIP_M"] == pytest.approx(1.5e-3, rel=1e-12)
    assert mac["SB_PLANT_INITIAL_FORCE_N"] == gen.dset.initial_force_n > 0.0     # exactly: %.17g round-trips
    # headers reads back what the loop needs: the plant with its D, and the scenarios' data
    back = headers.plant_from_header(gen.files["smartbeam_plant.h"])
    assert np.array_equal(back.D, pl.D) and np.array_equal(back.C, pl.C)
    sc = headers.plant_scenarios_from_header(gen.files["smartbeam_plant.h"])
    assert sc.initial_force_n == gen.dset.initial_force_n and np.array_equal(sc.x0_initial, x0c)
    assert (sc.initial_tip_m, sc.noise_std_n, sc.noise_hold_steps) == \
        (gen.dset.initial_tip_m, gen.dset.noise_std_n, gen.dset.noise_hold_steps)
    n_fe = sum(1 for k in pl.kinds if k in ("flexural", "other"))
    assert n_fe == 14 and not x0[1:2 * n_fe:2].any()  # released at rest (the last blocks are the electronics')
    f = arr["sb_plant_freq_hz"]
    assert np.all(np.diff(f[:n_fe]) > 0) and f[n_fe - 1] <= 5000.0
    assert list(pl.kinds[n_fe:]) == ["antialias", "amplifier+highpass"]
    # Block form: Ad's blocks are ZOH transitions of damped modes (|eig| < 1).
    for blk in arr["sb_plant_Ad"].reshape(n, 2, 2):
        assert np.abs(np.linalg.eigvals(blk)).max() < 1.0


def test_banner_and_umbrella(gen):
    for f, text in gen.files.items():
        head = text.split("*/", 1)[0]
        assert "GENERATED FILE, DO NOT EDIT" in head and f"Generator: smartbeam {__version__}" in head
        assert "Generated by: smartbeam codegen --rate 10000 --truth-cutoff 5000\n" in head
        assert f"Input hash: {gen.meta.input_hash}" in head
        assert not re.search(r"\d{4}-\d{2}-\d{2}|\d{2}:\d{2}:\d{2}", text)      # no timestamp
        assert text.isascii() and "\r" not in text
    umb = gen.files["smartbeam_generated.h"]
    assert [ln.split('"')[1] for ln in umb.splitlines() if ln.startswith("#include")] == \
        ["smartbeam_plant.h"] + [f"smartbeam_{c}.h" for c in CONTROLLER_IDS]


def test_numbers_read_back_exactly():
    rng = np.random.default_rng(0)
    vals = list(rng.standard_normal(200) * 10.0 ** rng.integers(-300, 300, 200)) + [
        0.0, -0.0, 1.0, -3.0, 1e300, 5e-324, 1 / 3, 2.0 ** 60, 123456789012345678.0]
    for v in vals:
        s = headers.c_double(v)
        assert float(s) == v and math.copysign(1.0, float(s)) == math.copysign(1.0, v)
        assert re.fullmatch(r"-?(\d+\.\d*|\d+(\.\d*)?e[-+]\d+|\d\.?\d*)", s), s     # a double literal, not an int
        assert any(ch in s for ch in ".e")
    for bad in (math.inf, -math.inf, math.nan):
        with pytest.raises(ValueError):
            headers.c_double(bad)


def test_float_literals_read_back_exactly():
    rng = np.random.default_rng(1)
    vals = list((rng.standard_normal(300) * 10.0 ** rng.integers(-36, 37, 300)).astype(np.float32)) + [
        np.float32(x) for x in (0.0, -0.0, 1.0, -3.0, 3.4028235e38, 1.4e-45, 1 / 3, 2.0 ** 60)]
    for v in vals:
        s = headers.c_float(v)
        assert s.endswith("f") and any(ch in s for ch in ".e")
        back = np.float32(float(s[:-1]))
        assert back == v and math.copysign(1.0, back) == math.copysign(1.0, v)
    for bad in (math.inf, math.nan, 1e39):  # 1e39 overflows float
        with pytest.raises(ValueError):
            headers.c_float(bad)


def test_float_folded_arrays_are_the_same_map(gen):
    """The float arrays of the folded form (contract) are P F, P G + S, H F, H G + J of the header's own double
    arrays, rounded once; the folded map equals the literal one (to double rounding before the float rounding),
    and the literal step and the folded step on the double arrays agree on a random run."""
    for cid in CONTROLLER_IDS:
        text = gen.files[f"smartbeam_{cid}.h"]
        p = "sb_" + cid
        dc = headers.controller_from_header(text, cid, "x", "y")
        fa = headers.parse_float_arrays(text)
        nz = dc.nz
        assert {k: v.size for k, v in fa.items()} == {f"{p}_{k}_f": n for k, n in (
            ("PF", nz * nz), ("PGS", nz), ("HF", nz), ("HGJ", 1), ("Q", nz), ("Z0", nz))}
        assert all(v.dtype == np.float32 for v in fa.values())
        PF, PGS, HF, HGJ = (fa[f"{p}_{k}_f"].astype(float) for k in ("PF", "PGS", "HF", "HGJ"))
        # float rounding (2^-24 relative) of each coefficient, against the products by BLAS
        for got, want in ((PF.reshape(nz, nz), dc.P @ dc.F), (PGS, dc.P @ dc.G + dc.S), (HF, dc.H @ dc.F),
                          (HGJ, np.array([dc.H @ dc.G + dc.J[0]]))):
            scale = np.abs(want).max() + 1e-300
            assert np.abs(got - want).max() <= 2.0 ** -23 * scale, cid
        assert np.array_equal(fa[f"{p}_Q_f"], dc.Q.astype(np.float32))
        assert np.array_equal(fa[f"{p}_Z0_f"], dc.z0.astype(np.float32))
        # the float section of the text is what folded_float() writes (one writer, deterministic)
        assert headers.float_folded_section(dc) in text


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_headers_compile_as_c99(gen, tmp_path):
    codegen.write(gen, tmp_path)
    src = tmp_path / "t.c"
    src.write_text('#include "smartbeam_generated.h"\n#include "smartbeam_generated.h"\n'
                   "int main(void) { return (int)(sb_plant_C[0] == 0.0) + (int)SB_CGVF_INITIAL_NZ; }\n")
    r = subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fsyntax-only",
                        "-I", str(tmp_path), str(src)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


# ------------------------------------------------------------------------------------------------- writing

def test_write_is_atomic_and_all_or_nothing(gen, tmp_path, monkeypatch):
    out = tmp_path / "out"
    assert set(codegen.write(gen, out).values()) == {"written"}
    old = {f: (out / f).read_bytes() for f in ALL_FILES}
    new = codegen.generate(None, Options(predictor=True))
    assert any(new.files[f] != gen.files[f] for f in ALL_FILES)
    # The third file's write fails (a full disk): the folder is replaced as a whole (smartbeam.fileio), so the
    # old set stays untouched and the half-made new one is removed.
    real = os.fsync
    calls = []

    def failing(fd):
        calls.append(fd)
        if len(calls) == 3:
            raise OSError(28, "No space left on device (simulated)")
        real(fd)

    monkeypatch.setattr(os, "fsync", failing)
    with pytest.raises(OSError, match="simulated"):
        codegen.write(new, out)
    assert len(calls) == 3
    assert {f: (out / f).read_bytes() for f in ALL_FILES} == old          # the old set, whole
    assert sorted(p.name for p in out.iterdir()) == sorted(ALL_FILES)     # no temporary files left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]          # nor beside the folder


def test_failed_generation_writes_nothing(tmp_path, monkeypatch):
    out = tmp_path / "out"
    # A writer bug that loses digits: the read-back validation catches it before anything is written.
    monkeypatch.setattr(headers, "c_double", lambda x: "%.6e" % x)
    with pytest.raises(RuntimeError, match="does not read back"):  # the writer's bug, not bad input
        codegen.main(["--out", str(out), "--controllers", "lqg_x_initial"])
    assert not out.exists()


def test_unchanged_headers_are_not_rewritten(gen, tmp_path):
    codegen.write(gen, tmp_path)
    stamp = {f: os.stat(tmp_path / f).st_mtime_ns for f in ALL_FILES}
    assert set(codegen.write(gen, tmp_path).values()) == {"unchanged"}
    assert {f: os.stat(tmp_path / f).st_mtime_ns for f in ALL_FILES} == stamp


# ---------------------------------------------------------------------------------------- refusals and errors

def test_the_gate_refuses_the_paper_designs_naming_the_margin(tmp_path, capsys):
    """--designs paper: every linear design fails the margin gate on the truth plant; the refusal says which
    requirement, by how much and where, and nothing is written.  --override-gate writes it with a warning."""
    out = tmp_path / "out"
    rc = codegen.main(["--designs", "paper", "--controllers", "cgvf_initial", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 3 and not out.exists()
    assert "below the margin gate" in err and "--override-gate" in err and "disk margin alpha >= 0.3" in err
    assert "cgvf_initial: unstable with the truth plant" in err and "truth mode 14 (4557.27 Hz" in err
    with pytest.raises(StabilityError, match=r"(?s)lqg_y_initial: unstable.*radius 1\.01.*truth mode 1 \(11\.64 Hz"):
        codegen.generate(None, Options(designs="paper"), ids=("lqg_y_initial",))
    # A design that is stable but short of a margin: named with the margin, the shortfall and the frequency.
    with pytest.raises(StabilityError, match=r"lqg_y_white_noise: disk margin alpha = 0\.1\d\d < 0\.3 \(short by "
                                             r"0\.1\d\d\) at \d+\.\d Hz"):
        codegen.generate(None, Options(designs="ladder", kalman_detune=2.0), ids=("lqg_y_white_noise",))
    rc = codegen.main(["--designs", "paper", "--controllers", "cgvf_initial", "--out", str(out), "--override-gate"])
    assert rc == 0 and sorted(p.name for p in out.iterdir()) == sorted(
        ["smartbeam_cgvf_initial.h", "smartbeam_plant.h", "smartbeam_generated.h"])
    text = (out / "smartbeam_cgvf_initial.h").read_text()
    assert "does NOT meet the margin gate" in text and "--override-gate" in text.split("*/", 1)[0]


def test_allow_spillover_is_replaced_by_the_override(tmp_path, capsys):
    rc = codegen.main(["--allow-spillover", "--out", str(tmp_path / "o")])
    assert rc == 2 and "--override-gate" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_refuses_a_loop_unstable_with_the_design_plant_even_with_the_override(tmp_path, capsys):
    out = tmp_path / "out"
    rc = codegen.main(["--rate", "2000", "--truth-cutoff", "1000", "--controllers", "cgvf", "--designs", "paper",
                       "--override-gate", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 3 and not out.exists()
    assert "unstable with the design plant" in err and "design mode 4 (372.72 Hz" in err and "radius 1.3" in err


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("keep me")
    assert codegen.main(["--out", str(f)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert f.read_text() == "keep me"


@pytest.mark.parametrize("argv, text", [
    (["--rate", "0"], "option '--rate' = 0.0: must be a finite number of Hz > 0"),
    (["--rate", "-10000"], "option '--rate'"),
    (["--truth-cutoff", "6000"], "must not exceed the Nyquist frequency rate/2 = 5000 Hz"),
    # Only --rate given: the default cut-off lies above its Nyquist frequency, and the message names --rate.
    (["--rate", "8000"], "option '--rate' = 8000.0: is below twice the default truth-plant cut-off 5000 Hz"),
    (["--rate", "1e9"], "option '--rate' = 1000000000.0: must be <= 1e+06 Hz"),
    (["--controllers", "pid"], "option '--controllers' = 'pid': unknown; allowed: all, LQG-x, LQG-y, CGVF, CAVF (or lqg_x, lqg_y, cgvf, cavf)"),
    (["--controllers", "LQR-x"], "full-state LQR"),
    (["--controllers", ""], "option '--controllers'"),
    (["--cgvf-corner", "-5"], "option '--cgvf-corner'"),
    (["--case", "/nonexistent/beam.toml"], "cannot be read"),
    (["--designs", "ladder", "--truth-cutoff", "300"], "highest design mode (372.72 Hz)"),
    (["--rate", "2500", "--truth-cutoff", "1000"], "whole number of steps"),
])
def test_bad_arguments(argv, text, tmp_path, capsys):
    out = tmp_path / "out"
    assert codegen.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert text in err and err.startswith("smartbeam codegen: error:")
    assert not out.exists()


def test_controller_names():
    assert codegen.parse_controllers(None) == CONTROLLER_IDS
    assert codegen.parse_controllers("LQG-x") == ("lqg_x_initial", "lqg_x_white_noise")
    assert codegen.parse_controllers("cavf_white_noise, cgvf") == ("cgvf_initial", "cgvf_white_noise",
                                                                   "cavf_white_noise")
    assert codegen.parse_controllers("all") == CONTROLLER_IDS


def test_cmake_entry_checks_the_committed_headers():
    """tools/gen_headers.py (the build's entry) regenerates in memory from the source tree and compares."""
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_headers.py"), "--check"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "agree with a regeneration" in r.stdout


@pytest.mark.skipif(shutil.which("smartbeam-loop") is None, reason="the native executable is not installed")
@pytest.mark.parametrize("name, cid, scenario, rig", [
    ("LQG-x", "lqg_x_initial", "initial", {}),
    ("LQG-y", "lqg_y_white_noise", "white-noise", {}),
    ("CAVF", "cavf_white_noise", "white-noise", {}),
    ("LQG-x", "lqg_x_white_noise", "white-noise", {"delay_samples": 2, "adc_bits": 12, "dac_bits": 16}),
    ("CGVF", "cgvf_initial", "initial", {"delay_samples": 3, "adc_bits": 10, "adc_range_v": 50.0}),
    (None, None, "initial", {"delay_samples": 1, "dac_bits": 8, "dac_range_v": 10.0})])
def test_reference_loop_matches_the_native_executable(gen, tmp_path, name, cid, scenario, rig):
    """smartbeam.discrete.reference against the C++ loop of the installed smartbeam-loop (built from the committed
    headers, which test_committed_headers_agree_with_a_regeneration ties to this code), sample by sample over
    0.3 s, also with the rig's delay, ADC and DAC: 1e-12 of the peak (double arithmetic in another order along
    stable loops; a converter gives both sides the same step, asserted for the DAC by bit-equal voltages)."""
    import json

    from smartbeam.discrete.reference import run_scenario

    csv = tmp_path / "loop.csv"
    args = [f"--{k.replace('_v', '').replace('_', '-')}={v}" for k, v in rig.items()]
    out = subprocess.run(["smartbeam-loop", "--controller", name or "open", "--scenario", scenario, "--seed", "3",
                          "--duration", "0.3", "--out", str(csv), *args], check=True, capture_output=True, text=True,
                         timeout=60).stdout
    summary = json.loads(out)
    assert summary["delay_samples"] == rig.get("delay_samples", 0)
    assert (summary["adc_bits"], summary["dac_bits"]) == (rig.get("adc_bits", 0), rig.get("dac_bits", 0))
    d = np.loadtxt(csv, delimiter=",", skiprows=1)
    r = run_scenario(gen.dset, cid, scenario, d.shape[0], seed=3, **rig)
    assert np.array_equal(d[:, 4], r.fault) and not r.fault.any()
    for col, ref in ((1, r.tip), (2, r.sensor), (3, r.u)):
        assert np.abs(d[:, col] - ref).max() <= 1e-12 * np.abs(ref).max()
    if rig.get("dac_bits"):
        assert np.array_equal(d[:, 3], r.u)
    if scenario == "initial":                       # the first sample: the FE static solve's tip
        assert d[0, 1] == pytest.approx(1.5e-3, rel=1e-12)
