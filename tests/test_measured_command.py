"""`smartbeam identify` end to end (issue 13's done-when): a measurement of a perturbed beam in, an updated case
whose four natural frequencies are within 0.5 % of the measured and whose static actuator-to-sensor coupling is
within 3 %; the case is taken by `smartbeam codegen --case` (which gates it) and the outputs are written whole
or not at all."""

from __future__ import annotations

import json
import warnings
from dataclasses import replace

import pytest
from smartbeam.cli import main
from smartbeam.measured.frf import write_frf_csv
from smartbeam.measured.synthetic import measure
from smartbeam.model.build import build
from smartbeam.model.case import load_case


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    c0 = load_case()
    truth = c0.with_changes(core_material=replace(c0.core_material, E=c0.core_material.E * 0.96),
                            patches=tuple(replace(p, coupling_scale=1.08 if p.role == "actuator" else 1.0)
                                          for p in c0.patches), damping=(0.006, 0.004, 0.002, 0.003))
    d = tmp_path_factory.mktemp("identify")
    write_frf_csv(d / "beam.csv", measure(truth, 2.0011, 450.0013, 2000, noise=0.01, highpass_hz=0.5, seed=13))
    assert main(["identify", str(d / "beam.csv"), "--out", str(d / "ident")]) == 0
    return d, truth


def test_writes_the_three_outputs_with_the_schema(measured):
    d, truth = measured
    out = d / "ident"
    assert {p.name for p in out.iterdir()} == {"identification.json", "identification.md", "updated.toml",
                                               "frf.png", "stabilisation.png", "smartbeam-report-files.txt"}
    res = json.loads((out / "identification.json").read_text())
    assert res["updated_case"] == "updated.toml"
    assert {"frequency_hz", "damping", "residue_phi_s/phi_a", "residue_w_tip/F"} <= set(res["modes"][0])
    assert {"core_E", "coupling_scale.actuator", "coupling_scale.sensor", "tip_mass"} <= set(res["parameters"])
    assert "fit" in res and res["provenance"]["measurement"] == "beam.csv"
    md = (out / "identification.md").read_text()
    assert "![stabilisation diagram](stabilisation.png)" in md and "| core_E [Pa] |" in md


def test_updated_case_matches_the_measurement(measured):
    d, truth = measured
    res = json.loads((d / "ident" / "identification.json").read_text())
    upd = load_case(d / "ident" / "updated.toml")
    assert "provenance" in upd.extra and upd.extra["provenance"]["measurement_sha256"].startswith("sha256:")
    bm = build(upd)
    for m, f in zip(res["modes"], bm.modal.frequencies_hz):
        assert abs(f / m["frequency_hz"] - 1) < 0.005
    s = res["fit"]["update"]["static"]["phi_s/phi_a"]
    from smartbeam.model.statics import fe_static_gains

    assert abs(fe_static_gains(bm.fe)[0, 0] / s["measured"] - 1) < 0.03
    assert abs(s["updated"] / s["measured"] - 1) < 0.03


def test_a_second_run_replaces_its_own_folder_and_a_foreign_one_is_refused(measured, capsys):
    d, _ = measured
    assert main(["identify", str(d / "beam.csv"), "--out", str(d / "ident")]) == 0
    foreign = d / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    assert main(["identify", str(d / "beam.csv"), "--out", str(foreign)]) == 2
    assert "holds files this command did not write" in capsys.readouterr().err   # fileio.check_folder's rule
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]


def test_a_failure_writes_nothing(tmp_path, capsys):
    write_frf_csv(tmp_path / "flat.csv", measure(load_case(), 20.0, 60.0, 200, noise=0.01, seed=4))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["identify", str(tmp_path / "flat.csv"), "--out", str(tmp_path / "o")]) == 2
    last = capsys.readouterr().err.splitlines()[-1]  # progress lines first, then the one error line
    assert last.startswith("smartbeam: error: ") and "no mode stabilises" in last
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flat.csv"]


def _designs_work_here() -> bool:
    from smartbeam.control.designs import design_scenario
    from smartbeam.control.studyconfig import study_config

    bm = build(None)
    cfg = study_config(bm.case)
    try:
        design_scenario(bm.ss, cfg.designs["white-noise"], cfg)
    except Exception:  # noqa: BLE001 - the environment's Riccati solver, checked on the built-in case
        return False
    return True


@pytest.mark.slow
def test_codegen_takes_the_updated_case_and_gates_it(measured, capsys):
    if not _designs_work_here():
        pytest.skip("the built-in case's designs fail in this environment (python-control's slycot Riccati "
                    "solver): codegen cannot be judged on an updated case either")
    d, _ = measured
    rc = main(["codegen", "--case", str(d / "ident" / "updated.toml"), "--out", str(d / "headers")])
    assert rc == 0, capsys.readouterr().err
    assert (d / "headers" / "smartbeam_plant.h").exists()


def test_readme_section_is_in_step_with_the_command(measured, tmp_path):
    """The README's four-command example: its usage line lists exactly identify's options, and its first command
    (tools/make_measurement.py with its defaults) is the measurement these tests identify."""
    import contextlib
    import io
    import re
    import runpy
    import sys
    from pathlib import Path

    from smartbeam.cli.app import build_parser

    root = Path(__file__).resolve().parents[1]
    sec = re.search(r"^## A measured beam.*?\n(.*?)(?=^## )", (root / "README.md").read_text(), re.DOTALL | re.MULTILINE).group(1)
    usage = [ln for ln in sec.splitlines() if ln.startswith("`smartbeam identify FILE")][0]
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        build_parser(full=True).parse_args(["identify", "--help"])
    want = set(re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", out.getvalue())) - {"--help"}
    assert set(re.findall(r"(--[a-z][a-z0-9-]*)", usage)) == want
    d, _ = measured
    sys.path.insert(0, str(root / "tools"))
    try:
        mod = runpy.run_path(str(root / "tools" / "make_measurement.py"))
        with contextlib.redirect_stdout(io.StringIO()):
            assert mod["main"]([str(tmp_path / "beam.csv")]) == 0
    finally:
        sys.path.remove(str(root / "tools"))
    assert (tmp_path / "beam.csv").read_bytes() == (d / "beam.csv").read_bytes()


def test_a_channel_in_the_wrong_unit_is_one_error_line(tmp_path, capsys):
    from smartbeam.measured.frf import FRF

    frf = measure(load_case(), 2.0011, 450.0013, 400, noise=0.01, seed=4)
    mm = FRF(frf.f_hz, {**frf.channels, "w_tip/F": frf.channels["w_tip/F"] * 1e3})
    write_frf_csv(tmp_path / "mm.csv", mm)
    assert main(["identify", str(tmp_path / "mm.csv"), "--out", str(tmp_path / "o")]) == 2
    last = capsys.readouterr().err.splitlines()[-1]
    assert last.startswith("smartbeam: error: ") and "channel w_tip/F" in last and "milli-units" in last
    assert not (tmp_path / "o").exists()
