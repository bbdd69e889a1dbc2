"""smartbeam sweep: the placement metrics against their closed forms, the design points, the case files, and a
3 x 2 grid run (the paper's placement among its points reproduces the shipped set's gate margins)."""

import csv
import json
import math

import numpy as np
import pytest

from smartbeam.cli.app import main
from smartbeam.model.case import load_case
from smartbeam.studies import sweep as S
from smartbeam.studies.executor import Scheduler
from smartbeam.studies.sweep.report import placed_case_text


@pytest.mark.parametrize("omega, zeta", [(2 * math.pi * 11.6, 0.0171), (2 * math.pi * 372.0, 0.0041),
                                         (2 * math.pi * 3297.0, 0.005)])
def test_modal_norms_match_their_closed_forms(omega, zeta):
    """The Lyapunov solutions against the one-mode closed forms: the H2 norm of -b c / (s^2 + 2 zeta w s + w^2)
    is |b c| / (2 sqrt(zeta w^3)) exactly (to 1e-10, the Lyapunov solver's rounding); Gawronski's diagonal
    Gramians b^2 / (4 zeta w), (c/w)^2 / (4 zeta w) and the Hankel value |b c| / (4 zeta w^2) hold to O(zeta)
    for a lightly damped mode (tolerance 2 zeta)."""
    b, c, t, f = 3.1e-2, -7.3, 0.9, 1.7
    m = S.mode_metrics(omega, zeta, b, c, t, f)
    assert m["h2"] == pytest.approx(abs(b * c) / (2 * math.sqrt(zeta * omega ** 3)), rel=1e-10)
    assert m["h2_force"] == pytest.approx(abs(f * c) / (2 * math.sqrt(zeta * omega ** 3)), rel=1e-10)
    assert m["h2_tip"] == pytest.approx(abs(b * t) / (2 * math.sqrt(zeta * omega ** 3)), rel=1e-10)
    assert m["wc"] == pytest.approx(b ** 2 / (4 * zeta * omega), rel=2 * zeta)
    assert m["wo"] == pytest.approx((c / omega) ** 2 / (4 * zeta * omega), rel=2 * zeta)
    assert m["hankel"] == pytest.approx(abs(b * c) / (4 * zeta * omega ** 2), rel=2 * zeta)


def test_design_points_are_snapped_and_on_the_beam():
    case = load_case()                                            # 0.4 m, 160 elements of 2.5 mm
    assert S.parse_values("--start", "0.005:0.105:3") == pytest.approx([0.005, 0.055, 0.105])
    pts, dropped = S.grid_points(case, [0.0051, 0.3801], [0.03, 0.0301])
    assert [(p.start_m, p.length_m) for p in pts] == [(0.005, 0.03)]   # snapped, duplicates dropped
    assert dropped == [(0.38, 0.03)]                                      # off the tip
    assert S.controller_ids("LQG-x, cgvf") == ("lqg_x_white_noise", "cgvf_white_noise")
    for bad, needle in (("CAVF", "sign law"), ("LQR", "unknown")):
        with pytest.raises(ValueError, match=needle):
            S.controller_ids(bad)
    with pytest.raises(ValueError, match="A:B:N"):
        S.parse_values("--length", "0.01:0.02")


def test_case_file_of_a_point_loads_as_that_point(tmp_path):
    from smartbeam.model.case import builtin_case_path

    text = placed_case_text(builtin_case_path().read_text(), 0.1, 0.045, "made by a test")
    f = tmp_path / "best.toml"
    f.write_text(text)
    got = load_case(f)
    want = S.placed_case(load_case(), 0.1, 0.045)
    assert [(p.name, p.start, p.length, p.face) for p in got.patches] == \
        [(p.name, p.start, p.length, p.face) for p in want.patches]
    assert got.length == 0.4                                      # [beam] length untouched
    with pytest.raises(ValueError):
        placed_case_text("name = 'x'\n", 0.1, 0.02, "")


@pytest.mark.parametrize("argv, needle", [
    (["--start", "a:b:c"], ("--start", "a:b:c", "A:B:N")),
    (["--controllers", "CAVF"], ("--controllers", "sign law")),
    (["--beams", "-1"], ("--beams", "-1")),
    (["--scheduler", "local:0"], ("--scheduler", "local:0")),
])
def test_bad_arguments_are_one_line_errors(argv, needle, capsys, tmp_path):
    rc = main(["sweep", *argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and all(n in err for n in needle), err
    assert not (tmp_path / "out").exists()


def test_a_3x2_sweep_writes_the_table_maps_and_case_files(shipped, tmp_path):
    ids = ("lqg_x_white_noise", "cgvf_white_noise")
    work = tmp_path / "out" / "sweep.chunks"
    res = S.run_sweep(None, [0.005, 0.055, 0.105], [0.03, 0.05], None, ids, scheduler=Scheduler("pool", 2),
                      chunk=2, workdir=work)
    assert res.chunks == {"total": 3, "resumed": 0, "computed": 3, "size": 2}
    again = S.run_sweep(None, [0.005, 0.055, 0.105], [0.03, 0.05], None, ids, chunk=2, workdir=work)
    assert again.chunks["computed"] == 0 and again.records == res.records     # resumed from the chunk files
    recs = res.records
    assert [(r["start_m"], r["length_m"]) for r in recs] == [(a, b) for b in (0.03, 0.05)
                                                             for a in (0.005, 0.055, 0.105)]
    # The paper's placement: the same beam as the shipped set, so the same designs and the same gate margins.
    paper = recs[0]
    for cid in ids:
        assert paper[cid]["disk_alpha"] == shipped.gates[cid].margins.disk_alpha, cid
        assert paper[cid]["gate"] == shipped.gates[cid].passed
        assert paper[cid]["reduction_db"] > 0                      # the loop reduces the tip's std
    # Moving the pair changes the model: other frequencies, couplings and modal norms.
    assert len({r["f1_hz"] for r in recs}) == 6 and len({r["modes"][0]["h2"] for r in recs}) == 6
    out = tmp_path / "out"
    paths = S.write_sweep(res, out, best_k=2)
    names = {p.relative_to(out).as_posix() for p in paths}
    assert {"sweep.csv", "sweep.jsonl", "sweep.json", "sweep.md", "sweep-map-lqg_x_white_noise.png",
            "sweep-map-cgvf_white_noise.png"} <= names
    rows = list(csv.DictReader((out / "sweep.csv").read_text().splitlines()))
    assert len(rows) == 6 and float(rows[0]["lqg_x_white_noise.disk_alpha"]) == paper["lqg_x_white_noise"]["disk_alpha"]
    assert [json.loads(line) for line in (out / "sweep.jsonl").read_text().splitlines()] == recs
    assert (out / "sweep-map-cgvf_white_noise.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / "sweep.json").read_text())
    for cid in ids:
        best = summary["best"][cid]
        assert best and best == sorted(best, key=lambda b: -b["reduction_db"])
        top = best[0]
        assert top["reduction_db"] == max(r[cid]["reduction_db"] for r in recs if r[cid]["gate"])
        case = load_case(out / top["case_file"])                   # a ready case file, at the best placement
        assert all(p.start == top["start_m"] and p.length == top["length_m"] for p in case.patches)
    assert np.isfinite([r["spillover_index"] for r in recs]).all()
