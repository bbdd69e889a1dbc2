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

from smartbeam.report import study as report
from smartbeam.discrete.contract import Options
from smartbeam.pipeline import discretise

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


# Its module fixtures are expensive: the whole file on one xdist worker (--dist loadgroup), so they are made once.
pytestmark = pytest.mark.xdist_group("test_safety")


@pytest.fixture(scope="module")
def gen():
    from smartbeam.codegen import command as codegen
    from smartbeam.discrete.contract import Options

    return codegen.generate(None, Options())   # the shipped designs pass the gate: no override


def _copy_committed(dst: Path) -> Path:
    dst.mkdir()
    for f in COMMITTED.glob("*.h"):
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


def test_check_names_the_first_line_of_an_appended_override(gen, tmp_path):
    from smartbeam.codegen import command as codegen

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
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_headers.py"), "--check",
                        "--out", str(d)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    assert f"line {i + 1} differs" in r.stderr and "0x1.8p+1" in r.stderr


# ---------------------------------------------------------------------------------------------------------------
# 6, 7, 10. Bad input is one line naming the field (exit 2); an internal error says so (exit 70); no nonsense
# ---------------------------------------------------------------------------------------------------------------
def _mutated(tmp_path, old, new, name="c.toml"):
    from smartbeam.model.case import builtin_case_path

    text = builtin_case_path().read_text(encoding="utf-8")
    assert old in text, old
    p = tmp_path / name
    p.write_text(text.replace(old, new, 1), encoding="utf-8")
    return p


def _main(argv, capsys):
    from smartbeam.cli import app as cli

    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("old, new, field", [
    ("thickness = 0.002", "thickness = 1e-9", "beam.core.thickness"),
    ("length = 0.400", "length = 1e300", "beam.length"),
    ("[[patches]]\nname = \"actuator\"", "[materials.stiff]\nkind = \"isotropic\"\nE = 1e300\nnu = 0.3\n"
     "rho = 2700.0\n\n[[patches]]\nname = \"actuator\"", None),
    ("material = \"aluminium\"", "material = { kind = \"isotropic\", E = 1e-300, nu = 0.3, rho = 2700.0 }",
     "beam.core.material.E"),
    ("material = \"aluminium\"", "material = { kind = \"isotropic\", E = 7e10, nu = 0.3, rho = 1e300 }",
     "beam.core.material.rho"),
    ("length = 0.030", "length = 1e-12", "patches[0].length"),
    ("sensor_noise = 1.0", "sensor_noise = 1e-300", "study.kalman.sensor_noise"),
    ("LQR-y = { qy = [1.0, 1.0], R = 1.5 }", "LQR-y = { qy = [1.0, 1.0], R = 1e-300 }", "study.initial.LQR-y.R"),
    ("scale = 1e10, modes = [1], R = 3.0", "scale = 1e300, modes = [1], R = 3.0", "study.initial.LQR-x.scale"),
    ("settling_record = 5.0", "settling_record = 1e9", "study.settling_record"),
])
def test_extreme_values_are_refused_naming_the_field(tmp_path, capsys, old, new, field):
    from smartbeam.errors import CaseError
    from smartbeam.model.case import load_case
    from smartbeam.control.studyconfig import study_config

    p = _mutated(tmp_path, old, new)
    with pytest.raises(CaseError) as e:
        study_config(load_case(p))
    if field is not None:
        assert e.value.field == field
    rc, out, err = _main(["modes", "--case", p, "--json"], capsys) if field and field.startswith(("beam", "patch")) \
        else (2, "", f"smartbeam: error: {e.value}\n")
    assert rc == 2 and out == "" and err.count("\n") == 1 and err.startswith("smartbeam: error: ")


def test_user_material_may_not_shadow_a_builtin(tmp_path):
    from smartbeam.errors import CaseError
    from smartbeam.model.case import load_case

    p = _mutated(tmp_path, "[[patches]]\nname = \"actuator\"", "[materials.aluminium]\nkind = \"isotropic\"\n"
                 "E = 1e9\nnu = 0.3\nrho = 2700.0\n\n[[patches]]\nname = \"actuator\"")
    with pytest.raises(CaseError, match="built-in material") as e:
        load_case(p)
    assert e.value.field == "materials.aluminium"


def test_case_file_errors_name_the_file(tmp_path, capsys):
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    bad = tmp_path / "latin1.toml"
    bad.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    for p, text in ((deep, "too deeply"), (bad, "not UTF-8"), ("/dev/zero", "is a device, not a regular file")):
        rc, out, err = _main(["modes", "--case", p], capsys)
        assert rc == 2 and str(p) in err and text in err and err.count("\n") == 1, err


def test_case_is_read_as_utf8_whatever_the_locale(tmp_path):
    p = _mutated(tmp_path, 'name = "Vasques', 'name = "Vasques \u00e9\u00e8 \u2013')
    env = dict(os.environ, LC_ALL="C", LANG="C", PYTHONUTF8="0", PYTHONIOENCODING="utf-8")
    r = subprocess.run([sys.executable, "-c", "import sys; from smartbeam.model.case import load_case; "
                        "print(load_case(sys.argv[1]).name)", str(p)], capture_output=True, text=True, env=env,
                       timeout=120, encoding="utf-8")
    assert r.returncode == 0, r.stderr
    assert "\u00e9\u00e8 \u2013" in r.stdout


def test_internal_errors_are_not_bad_input(monkeypatch, capsys, tmp_path):
    import smartbeam.model.build as model

    def broken(*a, **k):
        np.ones(3) + np.ones(4)  # a broadcasting error: a ValueError raised inside numpy, i.e. a bug of ours

    monkeypatch.setattr(model, "build", broken)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    rc, out, err = _main(["modes"], capsys)
    assert rc == 70
    assert err.startswith("smartbeam: internal error") and "ValueError" in err and err.count("\n") == 1
    saved = list(tmp_path.glob("smartbeam-internal-error-*.txt"))
    assert len(saved) == 1 and "Traceback" in saved[0].read_text() and "broadcast" in saved[0].read_text()

    def singular(*a, **k):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(model, "build", singular)
    rc, out, err = _main(["modes"], capsys)
    assert rc == 70 and "LinAlgError" in err


def test_modes_json_is_strict_json(capsys):
    rc, out, err = _main(["modes", "--json"], capsys)
    assert rc == 0
    data = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert all(math.isfinite(f) and f > 0 for f in data["frequencies_hz"])


def test_non_physical_stiffness_is_an_error():
    from smartbeam.errors import CaseError
    from smartbeam.model.modal import _check_physical

    _check_physical(np.array([1.0, 2.0]))
    for lam in (np.array([-1e-3, 5.0]), np.array([0.0, 1.0]), np.array([np.nan, 1.0])):
        with pytest.raises(CaseError, match="not physical"):
            _check_physical(lam)


def test_plot_into_a_missing_folder_creates_nothing(tmp_path, capsys):
    target = tmp_path / "nonexistent" / "x.png"
    rc, out, err = _main(["modes", "--plot", target], capsys)
    assert rc == 2 and "does not exist" in err
    assert not target.parent.exists()


def test_duration_and_seeds_are_checked_together(capsys, tmp_path):
    rc, out, err = _main(["study", "--out", tmp_path / "r", "--duration", 1e4, "--seeds", 2], capsys)
    assert rc == 2 and "2 records of 10000 s" in err and "20 records" not in err
    from smartbeam.control.studyconfig import BYTES_PER_SAMPLE, MAX_SAMPLES

    assert f"about {MAX_SAMPLES * BYTES_PER_SAMPLE / 1e9:.1f} GB" in err


# ---------------------------------------------------------------------------------------------------------------
# 4. SIGTERM cleans up as SIGINT does (the study)
# ---------------------------------------------------------------------------------------------------------------
def test_study_terminated_while_writing_leaves_nothing(tmp_path):
    """SIGTERM while the report is being written (its temporary folder exists): exit 143, nothing left.  The write
    phase is short (a fraction of a second since the report got faster), so on a loaded machine the signal can
    arrive after the run has finished; such a run says nothing about the property and is repeated (up to 4)."""
    import signal
    import time

    for attempt in range(4):
        work = tmp_path / f"try{attempt}"
        work.mkdir()
        out = work / "rep"
        proc = subprocess.Popen([sys.executable, "-m", "smartbeam.cli", "study", "--out", str(out), "--duration",
                                 "0.2", "--seeds", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                cwd=work)
        t_end = time.monotonic() + 240
        seen = False
        while time.monotonic() < t_end and proc.poll() is None:
            if any(p.name.startswith(".rep.") and ".probe." not in p.name for p in work.iterdir()):
                seen = True
                break
            time.sleep(0.002)
        if seen:
            proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        if proc.returncode == 0:      # finished before the signal landed: try again
            continue
        assert seen, "the study never started writing its report"
        assert proc.returncode == 143, err
        assert "Traceback" not in err
        assert sorted(p.name for p in work.iterdir()) == []  # neither the report nor its temporary folder
        return
    pytest.fail("in 4 runs the study finished writing before SIGTERM reached it")


# ---------------------------------------------------------------------------------------------------------------
# 4, 5. smartbeam-loop: SIGTERM removes the partial CSV; a record that will not fit is refused before the run
# ---------------------------------------------------------------------------------------------------------------
def _loop_exe():
    import shutil

    exe = shutil.which("smartbeam-loop")
    if exe is None:
        pytest.skip("the native executable is not installed")
    return exe


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_loop_killed_mid_record_leaves_no_partial_file(tmp_path, sig):
    import signal
    import time

    proc = subprocess.Popen([_loop_exe(), "--controller", "LQG-x", "--scenario", "white-noise", "--duration", "2000",
                             "--out", str(tmp_path / "big.csv")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    t_end = time.monotonic() + 30
    while time.monotonic() < t_end and not any(p.stat().st_size > 1 << 20 for p in tmp_path.iterdir()):
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(getattr(signal, sig))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + getattr(signal, sig), err
    assert out == "" and "removed" in err
    assert list(tmp_path.iterdir()) == []


def test_loop_refuses_a_record_larger_than_the_free_space(tmp_path):
    import re

    # Where the 86400 s record (8.64e8 rows, up to 98 bytes each: 84.7 GB) does not fit.
    need = 64 + 98 * 864_000_000
    target = min((tmp_path, Path("/dev/shm")), key=lambda d: os.statvfs(d).f_bavail * os.statvfs(d).f_frsize
                 if d.is_dir() else math.inf)
    st = os.statvfs(target)
    if st.f_bavail * st.f_frsize >= need:
        pytest.skip("every candidate file system has room for the largest record")
    out = target / f"smartbeam-issue9-{os.getpid()}.csv"
    r = subprocess.run([_loop_exe(), "--controller", "LQG-x", "--scenario", "initial", "--duration", "86400",
                        "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and r.stdout == ""
    m = re.search(r"needs up to ([0-9.]+) GB .* has ([0-9.]+) GB free", r.stderr)
    assert m, r.stderr
    assert float(m.group(1)) == pytest.approx(need / 1e9, rel=1e-2)  # printed to 3 digits
    assert not out.exists() and not list(target.glob(out.name + ".tmp.*"))


# ---------------------------------------------------------------------------------------------------------------
# 8, 9. Report sentences computed from the run; a hold is a whole number of steps
# ---------------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def short_study():
    from dataclasses import replace

    from smartbeam.model.build import build
    from smartbeam.studies.study import reduction_sensitivity, run_study
    from smartbeam.control.studyconfig import study_config

    bm = build()
    cfg = replace(study_config(bm.case), duration=0.2, seeds=2)
    res = run_study(bm, cfg)
    extra = {"case_name": "x", "case_source": "y", "reduction": bm.case.reduction, "damping": list(bm.modal.zeta),
             "builtin": True, "reduction_sensitivity": reduction_sensitivity(bm, cfg)}
    return bm, res, extra


def test_hold_of_1_25_ms_is_13_substeps_not_12_steps(short_study):
    from smartbeam.studies.study import hold_substeps

    assert hold_substeps(1e-3, 1e-4) == (10, pytest.approx(1e-4, rel=1e-15))
    assert hold_substeps(1.25e-3, 1e-4) == (13, pytest.approx(1.25e-3 / 13, rel=1e-15))
    bm, res, _ = short_study
    row = next(r for r in res.ambiguities["noise_hold"] if r["hold_s"] == 1.25e-3)
    assert row["hold_steps"] * row["step_s"] == pytest.approx(1.25e-3, rel=1e-15)
    # A true 1.25 ms hold: the same figure at a 4x finer sub-step (averaging over 13 or 50 sub-steps of the hold
    # differs by 1e-10 relative), and not the 1.2 ms hold of 12 steps of 0.1 ms (0.555 mm).
    from smartbeam.control.closedloop import open_loop
    from smartbeam.control.simulate import stationary_covariance

    fine = math.sqrt(stationary_covariance(open_loop(bm.ss), 1.25e-3 / 50, 50, res.cfg.noise_variance)[0, 0]) * 1e3
    assert row["open_tip_std_mm"] == pytest.approx(fine, rel=1e-6)
    assert round(row["open_tip_std_mm"], 3) == 0.567


def test_report_sentences_follow_the_run(short_study):
    from smartbeam.report.study import _markdown

    bm, res, extra = short_study
    md = _markdown(res, extra)
    import re

    assert not re.search(r"(?<![0-9.])2 s FFT", md) and "0.5 Hz bins" not in md
    assert "0.2 s FFTs" in md and "5 Hz bins" in md
    from smartbeam.report.study import _reasons

    why = _reasons(res, extra)  # printed where a figure is more than 15 % off; every number is this run's
    assert "1.25 ms would give 0.567 mm" in why[("tip_std_mm", "open")]
    assert "0.2 s records spread over" in why[("tip_std_mm", "open")]
    assert f"q = {res.cfg.plant_noise:g} N^2, V = {res.cfg.sensor_noise:g} V^2" in why[("settling_5pct_s", "LQG-y")]
    assert "switches off at 0.2 s" in why[("settling_10pct_s", "CAVF")]
    assert _reasons(res, dict(extra, builtin=False)) == {}  # another beam: no explanations written for the paper's
    other = _markdown(res, dict(extra, builtin=False))
    assert "would give" not in other and "G = 0.4" not in other and "q = 0.0004" not in other


def test_too_short_records_give_no_fft_estimate(short_study):
    from dataclasses import replace

    from smartbeam.report.study import _markdown
    from smartbeam.studies.study import run_study

    bm, _, extra = short_study
    from smartbeam.control.studyconfig import study_config

    cfg = replace(study_config(bm.case), duration=1e-5, seeds=2)
    res = run_study(bm, cfg, ambiguities=False)
    for name in ("CGVF", "CAVF", "LQG-x"):
        assert res.metrics[name]["first_mode_reduction_db_estimated"] is None
        assert "too coarse" in res.metrics[name]["first_mode_reduction_estimate_note"]
    assert res.metrics["CAVF"]["first_mode_reduction_db"] is None  # its only figure is the estimate
    md = _markdown(res, dict(extra, reduction_sensitivity=None))
    assert "No FFT estimates in this run" in md and "-16.2" not in md


# ---------------------------------------------------------------------------------------------------------------
# 3. A header set is one generation: written whole, checked at compile time
# ---------------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def other_gen(tmp_path_factory):
    from smartbeam.codegen import command as codegen
    from smartbeam.discrete.contract import Options

    p = tmp_path_factory.mktemp("other") / "other.toml"
    from smartbeam.model.case import builtin_case_path

    p.write_text(builtin_case_path().read_text().replace("damping = [0.0171,", "damping = [0.0200,", 1))
    return codegen.generate(p, Options(), ids="lqg_x")


def _syntax_check(folder: Path):
    import shutil

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    return subprocess.run([cc, "-std=c99", "-fsyntax-only", "-x", "c", str(folder / "smartbeam_generated.h")],
                          capture_output=True, text=True, timeout=60)


def test_codegen_replaces_the_whole_set(gen, other_gen, tmp_path):
    from smartbeam.codegen import command as codegen

    d = tmp_path / "D"
    codegen.write(gen, d)
    assert _syntax_check(d).returncode == 0
    status = codegen.write(other_gen, d)
    assert sorted(p.name for p in d.iterdir()) == sorted(other_gen.files)
    assert sorted(f for f, s in status.items() if s == "removed") == sorted(set(gen.files) - set(other_gen.files))
    assert codegen.text_differences(other_gen, d) == []
    assert _syntax_check(d).returncode == 0


def test_a_member_of_another_generation_is_a_compile_error(gen, other_gen, tmp_path):
    from smartbeam.codegen import command as codegen

    d = tmp_path / "D"
    codegen.write(gen, d)
    (d / "smartbeam_plant.h").write_text(other_gen.files["smartbeam_plant.h"])  # another case's plant
    r = _syntax_check(d)
    assert r.returncode != 0
    assert "smartbeam_plant.h is not of this generation" in r.stderr
    import re

    # Only the plant: the controllers are this set's.
    assert re.findall(r'error: #error "(smartbeam_\w+\.h) is not', r.stderr) == ["smartbeam_plant.h"]


def test_codegen_refuses_a_folder_of_other_files(tmp_path, capsys):
    from smartbeam.codegen import command as codegen

    d = tmp_path / "src"
    d.mkdir()
    (d / "main.c").write_text("int main(void) { return 0; }\n")
    assert codegen.main(["--out", str(d), "--controllers", "lqg_x"]) == 2
    assert "files this command did not write (main.c)" in capsys.readouterr().err
    assert [p.name for p in d.iterdir()] == ["main.c"]


# ---------------------------------------------------------------------------------------------------------------
# 10, 11, 12. Firmware: refused specs and bad arguments, the saturation watchdog against the Python reference
# ---------------------------------------------------------------------------------------------------------------
def _committed_controller(cid):
    from smartbeam.codegen import headers
    from smartbeam.ids import ID_PARTS

    name, scenario = ID_PARTS[cid]
    return headers.controller_from_header((COMMITTED / f"smartbeam_{cid}.h").read_text(), cid, name, scenario)


def test_watchdog_steps_are_in_the_header_and_the_reference(shipped):
    """SAT_WATCHDOG_STEPS as the committed header writes it (read from its text here, not through the header
    parser) is SAT_WATCHDOG_S at the header's rate; the parsed controller, the Python reference built from it and
    the set codegen builds today all use that number."""
    import re

    from smartbeam.discrete.contract import SAT_WATCHDOG_S
    from smartbeam.discrete.reference import ReferenceController

    text = (COMMITTED / "smartbeam_cgvf_initial.h").read_text()
    steps = int(re.search(r"^#define SB_CGVF_INITIAL_SAT_WATCHDOG_STEPS (\d+)L\b", text, re.M).group(1))
    rate = float(re.search(r"^#define SB_CGVF_INITIAL_RATE_HZ ([0-9.]+)\b", text, re.M).group(1))
    assert steps == round(SAT_WATCHDOG_S * rate) == 500          # 50 ms at 10 kHz
    c = _committed_controller("cgvf_initial")
    assert c.sat_watchdog_steps == steps and ReferenceController(c).watchdog == steps
    assert shipped.controllers["cgvf_initial"].watchdog_steps == steps


@pytest.fixture(scope="module")
def paper_cgvf():
    """The paper's CGVF (differentiated sensor) on the statically corrected truth plant: its spillover is a limit
    cycle at the voltage limit (the shipped CGVF, on the estimated velocity, has none)."""
    from smartbeam.model.build import build
    from smartbeam.control.studyconfig import study_config

    bm = build()
    return discretise(bm, study_config(bm.case), Options(designs="paper"), ids=("cgvf_initial",))


def test_reference_watchdog_trips_on_cgvfs_limit_cycle_and_not_on_a_transient(paper_cgvf):
    """The paper's CGVF on the truth plant sits at the voltage limit: fault 4 once the watchdog's leaky count
    reaches SAT_WATCHDOG_STEPS (at least that many clipped steps, most of the steps before it clipped), 0 V from
    then on; without the watchdog the same loop goes on at the limit.  A clipped transient shorter than the
    watchdog (the shipped LQG-x white-noise design released from 1.5 times the initial field on the compiled truth
    plant: clipped for 313 steps in a row, 569 in all, against the watchdog's 500) runs on."""
    from dataclasses import replace

    from smartbeam.discrete.reference import FAULT_SATURATED, ReferenceController, run_loop, run_scenario

    ds = paper_cgvf
    c = ds.controllers["cgvf_initial"]
    r = run_scenario(ds, "cgvf_initial", "initial", 2000)
    k = int(np.argmax(r.fault != 0))
    assert r.fault[k] == FAULT_SATURATED and np.all(r.fault[k:] == FAULT_SATURATED)
    clipped = np.abs(r.u[:k]) == c.u_max_v
    assert clipped.sum() >= c.watchdog_steps - 1 and clipped[-c.watchdog_steps:].mean() > 0.5  # (+ the faulting step)
    assert r.u[k] == 0.0 and np.all(r.u[k:] == 0.0)
    free = run_loop(ds.truth, ReferenceController(replace(c, sat_watchdog_steps=0)), 2000, x0=ds.x0_truth,
                    held_force_n=ds.initial_force_n)
    assert not free.fault.any() and np.mean(np.abs(free.u[k:]) == c.u_max_v) > 0.9
    from smartbeam.codegen.headers import parse_header

    shipped = _committed_controller("lqg_x_white_noise")
    h = parse_header((COMMITTED / "smartbeam_plant.h").read_text())
    run = run_loop(plant_from_header_committed(), ReferenceController(shipped), 20000,
                   x0=1.5 * h["arrays"]["sb_plant_x0_initial"],
                   held_force_n=1.5 * h["macros"]["SB_PLANT_INITIAL_FORCE_N"])
    clipped = np.abs(run.u) == shipped.u_max_v
    longest = max(len(r) for r in "".join("1" if v else "0" for v in clipped).split("0"))
    assert not run.fault.any() and 0 < longest < shipped.watchdog_steps    # clipped for a while, runs on


def plant_from_header_committed():
    from smartbeam.codegen.headers import plant_from_header

    return plant_from_header((COMMITTED / "smartbeam_plant.h").read_text())


def test_firmware_watchdog_matches_the_reference(paper_cgvf):
    """The same limit cycle in the compiled firmware (the paper's CGVF as a user controller, the truth plant as a
    user plant): the watchdog trips at the same step as the reference's, both scenarios."""
    fw = pytest.importorskip("smartbeam._firmware")
    from smartbeam.discrete.reference import run_scenario

    ds = paper_cgvf
    c = ds.controllers["cgvf_initial"]
    for scenario, kw in (("initial", {}), ("white-noise", {"seed": 3})):
        k = fw.user_controller(c.F, c.G, c.H, c.J, c.P, c.Q, c.S, c.z0, u_max_v=c.u_max_v, y_max_v=c.y_max_v,
                               rate_hz=c.rate_hz, sat_watchdog_steps=c.watchdog_steps,
                               sat_watchdog_leak=c.watchdog_leak)
        p = fw.user_plant(ds.truth.blocks_A, ds.truth.blocks_B, ds.truth.C, ds.truth.D, rate_hz=ds.truth.rate_hz)
        ref = run_scenario(ds, "cgvf_initial", scenario, 3000, **kw)
        if scenario == "initial":
            p.reset(ds.x0_truth, held_f=ds.initial_force_n)
            t, tip, sensor, u, fault = fw.user_closed_loop(k, p, 3000)
        else:
            from smartbeam.control.noise import held_force

            p.reset()
            f = held_force(3, 3000, ds.noise_hold_steps, ds.noise_std_n)
            t, tip, sensor, u, fault = fw.user_closed_loop(k, p, 3000, forces=f)
        assert np.array_equal(fault, ref.fault), scenario  # the same step trips, in both
        assert fault.max() == 4
        assert np.abs(u - ref.u).max() <= 1e-9 * c.u_max_v  # double arithmetic in another order


def test_bindings_refuse_bad_arguments_with_a_value_error():
    fw = pytest.importorskip("smartbeam._firmware")
    for bad in (-1, 2 ** 64, 1.5, True):
        with pytest.raises(ValueError, match="seed must be (an integer|a whole number)"):
            fw.closed_loop("CGVF", "white-noise", seed=bad, n_steps=10)
    for y in (math.nan, 0.0, -1.0):
        with pytest.raises(ValueError, match="y_max_v"):
            fw.Open_f64(y)
        with pytest.raises(ValueError, match="y_max_v"):
            fw.Open_f32(y)
    assert fw.closed_loop("CGVF", "white-noise", seed=2 ** 64 - 1, n_steps=10)[0].size == 10


def test_reference_refuses_what_the_firmware_refuses():
    from dataclasses import replace

    from smartbeam.discrete.reference import OpenReference, ReferenceController

    c = _committed_controller("lqg_x_initial")
    for bad in (dict(law=2), dict(y_max_v=math.nan), dict(u_max_v=0.0), dict(G=np.zeros(3)),
                dict(sat_watchdog_steps=-1)):
        with pytest.raises(ValueError):
            ReferenceController(replace(c, **bad))
    with pytest.raises(ValueError):
        OpenReference(math.nan)
