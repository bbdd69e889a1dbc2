"""The study's configuration ([study] of a case file), saturation, the study's metrics and the report's
results.json written by ``smartbeam study --out DIR``."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

from smartbeam.errors import CaseError
from smartbeam.model.case import builtin_case_path, case_from_dict
from smartbeam.control.closedloop import LinearLoop, SwitchedLoop, linear_loop
from smartbeam.model.build import build
from smartbeam.control.noise import held_force
from smartbeam.control.simulate import simulate_switched
from smartbeam.studies.study import design_scenario, initial_field, loops_of, run_study
from smartbeam.control.studyconfig import LOOPS, SCENARIOS, study_config

METRIC_KEYS = ("settling_5pct_s", "settling_10pct_s", "tip_std_mm", "tip_std_mm_mc", "voltage_std_v",
               "peak_voltage_v")


@pytest.fixture(scope="module")
def raw():
    return tomllib.loads(builtin_case_path().read_text())


@pytest.fixture(scope="module")
def bm():
    return build()


def _config(raw, edit):
    d = copy.deepcopy(raw)
    edit(d["study"])
    return study_config(case_from_dict(d))


# ---------------------------------------------------------------------------------------------------------------
# Validation of [study]
# ---------------------------------------------------------------------------------------------------------------
def test_builtin_study_config_is_valid(raw):
    cfg = study_config(case_from_dict(copy.deepcopy(raw)))
    assert set(cfg.designs) == set(SCENARIOS)
    for sc in SCENARIOS:
        assert set(cfg.designs[sc]) == {"CGVF", "CAVF", "LQR-y", "LQR-x"}
    # The hold is a whole number of steps, equal to the file's ratio.
    assert cfg.hold_steps * cfg.dt == pytest.approx(raw["study"]["noise_hold"], rel=1e-12)  # float rounding only
    assert cfg.steps(cfg.duration) % cfg.hold_steps == 0


def _set(path, value):
    def edit(st):
        d = st
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value
    return edit


def _del(path):
    def edit(st):
        d = st
        for k in path[:-1]:
            d = d[k]
        del d[path[-1]]
    return edit


BAD = [
    # (edit of the [study] table, the field the CaseError must name)
    (_set(("initial", "CGVF", "gain"), -0.4), "study.initial.CGVF.gain"),
    (_set(("white-noise", "CGVF", "gain"), 0.0), "study.white-noise.CGVF.gain"),
    (_set(("initial", "CAVF", "amplitude"), -250.0), "study.initial.CAVF.amplitude"),
    (_set(("initial", "CAVF", "off"), 0.0), "study.initial.CAVF.off"),
    (_set(("initial", "CAVF", "filter"), "perfect"), "study.initial.CAVF.filter"),
    (_set(("initial", "LQR-y", "R"), 0.0), "study.initial.LQR-y.R"),
    (_set(("white-noise", "LQR-x", "R"), -1.0), "study.white-noise.LQR-x.R"),
    (_set(("initial", "LQR-y", "qy"), [-1.0, 1.0]), "study.initial.LQR-y.qy"),
    (_set(("white-noise", "LQR-x", "modes"), [1, 2, 3, 5]), "study.white-noise.LQR-x.modes"),
    (_set(("initial", "LQR-x", "modes"), [0]), "study.initial.LQR-x.modes"),
    (_set(("initial", "LQR-x", "modes"), []), "study.initial.LQR-x.modes"),
    (_set(("noise_hold",), 1.05e-3), "study.noise_hold"),
    (_set(("noise_hold",), 0.5e-4), "study.noise_hold"),
    (_set(("dt",), 1e-3), "study.dt"),
    (_set(("seeds",), 1), "study.seeds"),
    (_set(("saturate",), "yes"), "study.saturate"),
    (_set(("duration",), -2.0), "study.duration"),
    (_set(("kalman", "sensor_noise"), 0.0), "study.kalman.sensor_noise"),
    (_del(("initial", "LQR-x")), "study.initial.LQR-x"),
    (_del(("white-noise", "CAVF")), "study.white-noise.CAVF"),
    (_del(("initial", "CGVF", "gain")), "study.initial.CGVF.gain"),
    (_del(("white-noise",)), "study.white-noise"),
    (_set(("foo",), 1.0), "study.foo"),
    (_set(("initial", "CGVF", "gian"), 0.4), "study.initial.CGVF.gian"),
    (_set(("initial", "PID"), {"kp": 1.0}), "study.initial.PID"),
    (_set(("kalman", "process_noise"), 1.0), "study.kalman.process_noise"),
]


@pytest.mark.parametrize("edit,field", BAD, ids=[f for _, f in BAD])
def test_bad_study_field_is_rejected_naming_the_field(raw, edit, field):
    with pytest.raises(CaseError) as exc:
        _config(raw, edit)
    assert exc.value.field == field
    assert f"'{field}'" in str(exc.value)


def test_records_too_large_for_memory_are_refused_before_any_work(raw):
    # 20 records of 1e6 s at 1e-4 s are 2e11 samples: refused by the size check, not by a MemoryError later.
    with pytest.raises(CaseError) as exc:
        _config(raw, _set(("duration",), 1e6))
    assert exc.value.field == "study.duration" and "samples" in str(exc.value)


def test_cli_refuses_an_out_folder_that_is_not_a_report(tmp_path):
    """The report replaces its folder as a whole: a folder holding anything else is refused, untouched."""
    user = tmp_path / "thesis"
    user.mkdir()
    (user / "chapter1.tex").write_text("irreplaceable")
    p = subprocess.run([sys.executable, "-m", "smartbeam.cli", "study", "--out", str(user)], capture_output=True,
                       text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 2 and "files this command did not write (chapter1.tex)" in p.stderr and "Traceback" not in p.stderr
    assert sorted(q.name for q in user.iterdir()) == ["chapter1.tex"]
    assert (user / "chapter1.tex").read_text() == "irreplaceable"
    p = subprocess.run([sys.executable, "-m", "smartbeam.cli", "study", "--seeds", "1", "--out", str(tmp_path / "r")],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 2 and "--seeds 1" in p.stderr and "Traceback" not in p.stderr


def test_missing_study_table_is_rejected(raw):
    d = copy.deepcopy(raw)
    del d["study"]
    with pytest.raises(CaseError) as exc:
        study_config(case_from_dict(d))
    assert exc.value.field == "study"


def test_modes_outside_the_model_are_rejected_against_the_case_modes(raw):
    """The weighted modes are checked against the case's own number of modes, not a fixed 4."""
    d = copy.deepcopy(raw)
    d["modal"]["modes"] = 3
    d["study"]["white-noise"]["LQR-x"]["modes"] = [1, 2, 3, 4]
    with pytest.raises(CaseError) as exc:
        study_config(case_from_dict(d))
    assert exc.value.field == "study.white-noise.LQR-x.modes"
    d["study"]["white-noise"]["LQR-x"]["modes"] = [1, 2, 3]
    assert study_config(case_from_dict(d)).designs["white-noise"]["LQR-x"]["modes"] == [1, 2, 3]


def test_cli_reports_a_bad_study_field(tmp_path):
    bad = tmp_path / "bad.toml"
    text = builtin_case_path().read_text().replace("CGVF = { gain = 0.4 }", "CGVF = { gain = -0.4 }", 1)
    assert text != builtin_case_path().read_text()
    bad.write_text(text)
    p = subprocess.run([sys.executable, "-m", "smartbeam.cli", "study", "--case", str(bad), "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 2
    assert "study.initial.CGVF.gain" in p.stderr
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------------------------------------------
# Saturation
# ---------------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def saturated(raw):
    d = copy.deepcopy(raw)
    d["study"].update(saturate=True, settling_record=0.4, duration=0.3, seeds=3)
    bm = build(case_from_dict(d))
    cfg = study_config(bm.case)
    assert cfg.saturate
    return bm, cfg


def test_saturation_is_never_exceeded_when_on(saturated):
    bm, cfg = saturated
    ss, lim = bm.ss, cfg.voltage_limit
    x0, _, _ = initial_field(bm, cfg)
    n = cfg.steps(cfg.settling_record)
    # A tip force 3x the study's std so that the white-noise loops hit the limit as well.
    std = 3 * math.sqrt(cfg.noise_variance)
    force = np.stack([held_force(s, cfg.steps(cfg.duration), cfg.hold_steps, std) for s in range(cfg.seeds)])
    reached = set()
    for sc in SCENARIOS:
        loops = loops_of(ss, design_scenario(ss, cfg.designs[sc], cfg), cfg)
        for name, loop in loops.items():
            if name == "open":
                assert isinstance(loop, LinearLoop)
                continue
            assert isinstance(loop, SwitchedLoop)
            assert loop.law == ("sign" if name == "CAVF" else "linear")
            if name != "CAVF":
                assert loop.limit == lim
            for rec in (simulate_switched(loop, cfg.dt, n, x0=x0),
                        simulate_switched(loop, cfg.dt, force.shape[1], force=force)):
                peak = np.abs(rec.voltage).max(axis=1)
                # Clipping is exact (np.clip returns the limit itself): no tolerance.
                assert np.all(peak <= lim), (sc, name, peak)
                if np.any(peak == lim):
                    reached.add((sc, name))
    # The test is not vacuous: the unsaturated study needs more than 300 V in LQG-y's initial field, and the
    # stronger noise drives several loops into the limit.
    assert ("initial", "LQG-y") in reached
    assert len(reached) >= 4


def test_saturated_study_flags_no_over_voltage(saturated):
    bm, cfg = saturated
    res = run_study(bm, cfg, ambiguities=False)
    for name in LOOPS:
        m = res.metrics[name]
        assert m["peak_voltage_v"] <= cfg.voltage_limit
        assert m["peak_voltage_white_noise_v"] <= cfg.voltage_limit
        assert m["over_voltage_limit"] is False
        if name != "open":
            for sc in SCENARIOS:
                assert isinstance(res.loops[sc][name], SwitchedLoop)


# ---------------------------------------------------------------------------------------------------------------
# The study's metrics and results.json
# ---------------------------------------------------------------------------------------------------------------
def _check_loop_metrics(loops: dict):
    assert set(loops) >= set(LOOPS)
    for name in LOOPS:
        m = loops[name]
        for k in METRIC_KEYS:
            assert k in m, (name, k)
            v = m[k]
            # Every loop settles within the 5 s record of the built-in case: finite, non-negative numbers.
            assert isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0, (name, k, v)
        if name == "open":
            assert "first_mode_reduction_db" not in m or m["first_mode_reduction_db"] is None
            assert m["voltage_std_v"] == 0.0 and m["peak_voltage_v"] == 0.0
        else:
            v = m["first_mode_reduction_db"]
            assert isinstance(v, float) and math.isfinite(v)
            # Every controller damps the first mode: a positive reduction, and a lower tip std than the open loop.
            assert v > 0
            assert m["tip_std_mm"] < loops["open"]["tip_std_mm"]
            assert m["voltage_std_v"] > 0 and m["peak_voltage_v"] > 0
        assert m["settling_10pct_s"] <= m["settling_5pct_s"]


def test_run_study_metrics(bm):
    cfg = replace(study_config(bm.case).with_duration(0.5), seeds=2)
    res = run_study(bm, cfg, ambiguities=False)
    metrics = {k: dict(v) for k, v in res.metrics.items()}
    metrics["open"].pop("first_mode_reduction_db", None)
    _check_loop_metrics(metrics)
    assert res.frequencies_hz == bm.modal.frequencies_hz.tolist()
    # The Lyapunov std of a linear loop does not depend on the records (0.5 s here): recomputed independently of
    # smartbeam.control.simulate from the full-length configuration.  The force is held over h = hold_steps
    # steps: at the interval starts x+ = Phi(h dt) x + Gam(h dt) F, so X_0 = Phi X_0 Phi^T + q Gam Gam^T
    # (scipy's discrete Lyapunov solver), and j steps into the interval X_j = Phi(j dt) X_0 Phi(j dt)^T
    # + q Gam(j dt) Gam(j dt)^T (the ZOH by one matrix exponential each); the study's std averages the
    # variance over the h sub-steps.
    import scipy.linalg as sla

    full = study_config(bm.case)
    loop = linear_loop(bm.ss, design_scenario(bm.ss, full.designs["white-noise"], full)["CGVF"])
    n, q, h = loop.A.shape[0], full.noise_variance, full.hold_steps
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n:] = loop.A, loop.B_F

    def zoh_over(t):
        E = sla.expm(aug * t)
        return E[:n, :n], E[:n, n:]

    Phi_h, Gam_h = zoh_over(h * full.dt)
    X0 = sla.solve_discrete_lyapunov(Phi_h, q * Gam_h @ Gam_h.T)
    c = loop.C_out[0]
    var = np.mean([c @ (Pj @ X0 @ Pj.T + q * Gj @ Gj.T) @ c for Pj, Gj in (zoh_over(j * full.dt) for j in range(h))])
    assert h > 1  # the average over the hold is exercised
    # two exact routes: they differ by the rounding of the Lyapunov solves (condition ~1/zeta), far below 1e-7
    assert metrics["CGVF"]["tip_std_mm"] == pytest.approx(math.sqrt(var) * 1e3, rel=1e-7)


@pytest.mark.xdist_group("study-run")  # with tests/test_outputs.py, on the worker that makes the run
def test_study_command_writes_results_json(study_run):
    """`smartbeam study --out DIR` (the shared run, tests/conftest.py) writes results.json with every loop's
    metrics and the report beside it, and prints where."""
    data, out = study_run.results, study_run.out
    assert "frequencies_hz" in data and "loops" in data
    f = data["frequencies_hz"]
    assert len(f) == 4 and all(isinstance(x, float) for x in f) and f == sorted(f)
    _check_loop_metrics(data["loops"])
    assert "report.md" in {q.name for q in out.iterdir()}
    assert str(out / "report.md") in study_run.stdout
