"""smartbeam robustness: the Monte Carlo over as-built beams (a handful of samples; the 200-beam timing is a
benchmark, tools/bench_robustness.py, not a test)."""

import json
import math

import numpy as np
import pytest

from smartbeam.blas import single_thread
from smartbeam.studies import robustness as R
from smartbeam.model.case import load_case
from smartbeam.cli.app import main
from smartbeam.analysis.margins import batch_margins, loop_margins


@pytest.fixture(scope="module")
def nominal():
    with single_thread():
        return R.nominal_set()


def _loops_json(res):
    return json.dumps([r for r in res.samples], sort_keys=True)


def test_deterministic_for_a_seed_independent_of_jobs(nominal):
    serial = R.run(samples=3, seed=7, jobs=1, nominal=nominal)
    pooled = R.run(samples=3, seed=7, jobs=2, nominal=nominal)
    # The same draws, the same beams, the same verdicts and margins, bit for bit: each sample is a function of
    # (case, seed, index) alone and BLAS runs on one thread in both.
    assert _loops_json(serial) == _loops_json(pooled)
    assert json.dumps(serial.summary, sort_keys=True) == json.dumps(pooled.summary, sort_keys=True)
    # Any concurrent.futures executor (how a run goes past one machine): a thread pool stands in for a cluster's.
    from concurrent.futures import ThreadPoolExecutor

    with single_thread(), ThreadPoolExecutor(max_workers=2) as ex:
        foreign = R.run(samples=3, seed=7, jobs=2, nominal=nominal, executor=ex)
    assert _loops_json(foreign) == _loops_json(serial)
    other = R.run(samples=3, seed=8, jobs=1, nominal=nominal)
    assert [r["draw"] for r in other.samples] != [r["draw"] for r in serial.samples]
    # The samples really are perturbed beams: their first frequencies differ from each other.
    f1 = [r["f1_hz"] for r in serial.samples]
    assert len(set(f1)) == 3


def test_sample_does_not_depend_on_the_other_samples(nominal):
    """Sample 2 of a 3-sample run is the sample evaluated on its own (how a run is split across machines)."""
    res = R.run(samples=3, seed=7, jobs=1, nominal=nominal)
    payload = R.Payload(case=nominal[0].case, scatter=R.Scatter(), seed=7, opts=nominal[1].options,
                        controllers=nominal[1].controllers)
    with single_thread():
        alone = R.evaluate(payload, 2)
    assert json.dumps(alone, sort_keys=True) == json.dumps(res.samples[2], sort_keys=True)


def test_zero_perturbation_reproduces_the_nominal_verdicts(nominal):
    from smartbeam.analysis.stability import check

    bm, dset = nominal
    # the rig designs' samples are judged on the full rig truth (the gate's), not on the compiled plant
    truth = dset.gate_truth if dset.gate_truth is not None else dset.truth
    res = R.run(samples=2, seed=3, jobs=1, scatter=R.Scatter.zero(), nominal=nominal)
    assert res.settings["run_elements"] == bm.case.elements     # no position scatter: the case's own mesh
    for rec in res.samples:
        assert rec["truth_modes"] == truth.n_modes
        d = rec["draw"]
        assert d["core"] == {"E": 1.0, "rho": 1.0, "thickness": 1.0}
        assert all(p["offset_m"] == 0.0 for p in d["patches"].values())
        assert d["damping"] == [1.0] * (truth.n_modes - 2 if dset.gate_truth is not None else truth.n_modes)
        for cid, ctrl in dset.controllers.items():
            truth_check = check(truth, ctrl)
            loop = rec["loops"][cid]
            assert loop["stable"] == truth_check.stable, cid
            # The same case rebuilt from scratch: the same FE model and plant, so the same poles (to rounding).
            assert loop["max_radius"] == pytest.approx(truth_check.max_radius, rel=1e-12, abs=0)
            nom = res.nominal["design_mesh"][cid]
            if nom.get("disk_alpha") is not None:
                assert loop["disk_alpha"] == pytest.approx(nom["disk_alpha"], rel=1e-9, abs=1e-12)


def _perturbed_plant(nominal, index=3):
    from smartbeam.model.build import build

    bm, dset = nominal
    sc = R.Scatter()
    pert = R.draw(sc, 1, index, len(bm.case.patches))
    b = build(R.apply(bm.case, pert, sc))
    return b, R.perturbed_truth_plant(b, dset.options, lambda n: pert.damping_factors(n, sc))


def test_perturbed_truth_plant_is_discretise_truth_plant(nominal):
    """The one-solve truth plant of a perturbed beam is smartbeam.discrete.plants.truth_plant's, array for array."""
    from smartbeam.discrete.plants import truth_plant

    from dataclasses import replace

    bm, dset = nominal
    opts = replace(dset.options, designs="ladder")       # the ladder's truth plant (the rig's: test_rig.py)
    sc = R.Scatter()
    pert = R.draw(sc, 1, 3, len(bm.case.patches))
    from smartbeam.model.build import build

    b = build(R.apply(bm.case, pert, sc))
    mine = R.perturbed_truth_plant(b, opts, lambda n: pert.damping_factors(n, sc))
    with single_thread():
        nominal_zeta = truth_plant(b, opts).zeta
        ref = truth_plant(b, opts, damping=mine.zeta)
        plain = R.perturbed_truth_plant(b, opts)
    assert not np.array_equal(mine.zeta, nominal_zeta)          # the damping really was perturbed
    for name in ("blocks_A", "blocks_B", "C", "D", "freq_hz", "zeta", "design_index", "omega"):
        assert np.array_equal(getattr(mine, name), getattr(ref, name)), name
    assert np.array_equal(plain.zeta, nominal_zeta)
    with single_thread():   # the set was built on one BLAS thread: bit-equality needs the same
        rig_plant = R.perturbed_truth_plant(bm, dset.options)
    assert np.array_equal(rig_plant.blocks_A, dset.gate_truth.blocks_A)


def test_frequency_responses_are_the_state_space_ones(nominal):
    """The fast responses the margins use (smartbeam.analysis.loops.plant_fr: closed-form 2x2 blocks, einsum;
    controller_fr: back substitution on the balanced Schur form) against a plain solve per frequency of the
    state-space matrices (margins.plant_matrices: the augmented plant with the feedthrough on the held input;
    margins.controller_response: the controller's (zI - Ak)^-1 Bk): the plant to 1e-11 (the same rational
    function, another order of operations), the controllers to 1e-9 (both backward stable; the controllers'
    (zI - A) are ill-conditioned near their lightly damped poles, observed 8e-11)."""
    from smartbeam.analysis.loops import controller_fr, controller_response, plant_fr, plant_matrices

    _, dset = nominal
    _, pert = _perturbed_plant(nominal)
    theta = np.concatenate([[1e-9], np.linspace(1e-4, np.pi, 3000)])
    z = np.exp(1j * theta)
    # zI - A as (z - 1) I - (A - I), z - 1 = -2 sin^2(theta/2) + j sin(theta) and A - I exact (Sterbenz: the
    # diagonal is within a factor 2 of 1): near DC, z - A computed directly loses the digits of 1 - a_ii, which
    # made the reference, not plant_fr, the less accurate of the two (tests/test_rig_gate.py checks plant_fr
    # against extended precision)
    zm1 = -2.0 * np.sin(theta / 2) ** 2 + 1j * np.sin(theta)
    for plant in (dset.truth, pert):
        A, B, C = plant_matrices(plant)
        eye = np.eye(A.shape[0])
        M = zm1[:, None, None] * eye[None] - (A - eye)[None]
        ref = (C[0][None, None, :] @ np.linalg.solve(M, np.broadcast_to(B[:, 0:1].astype(complex),
                                                                        (z.size, A.shape[0], 1))))[:, 0, 0]
        # the rig truth's DC block puts a zero at z = 1: at theta = 1e-9 its response is 1e-7 of the band's and
        # both evaluations lose digits to that cancellation; relative to 1e-6 of the largest value there. And 1e-10
        # (measured 4.4e-11 at theta = 1e-9, 7e-14 above it): the cascade basis folds the filters' states into every mode's block, so both
        # evaluations sum terms larger than the response (the old block-diagonal truth: 1e-11)
        assert np.max(np.abs(plant_fr(plant)(theta) - ref) / (np.abs(ref) + 1e-6 * np.max(np.abs(ref)))) < 1e-10
    for cid, ctrl in dset.controllers.items():
        ref = controller_response(ctrl, theta)
        # relative to 1e-4 of the largest value too: the rig designs' washout is a zero of K at z = 1, where |K|
        # is 4e-7 of its peak and the Schur back substitution is 1.5e-9 V/V (2e-11 of the peak) off a solve
        err = np.max(np.abs(controller_fr(ctrl)(theta) - ref) / (np.abs(ref) + 1e-4 * np.max(np.abs(ref))))
        # 1e-6 (observed 4.8e-7 in the band, LQG-x initial): the rig designs' states mix modal coordinates (1e-5 m sqrt(kg)),
        # the electronics' volts and the shaping filter's, so (zI - A) is worse conditioned than the ladder's (8e-11);
        # the margins they give are checked against python-control and a complex-gain eigenvalue check to 1e-6
        # (tests/test_rig_gate.py)
        assert err < 1e-6, (cid, err)


def test_margins_agree_with_the_gate_s_loop_margins(nominal):
    """margins.batch_margins (one shared plant response, local-grid refinement) against margins.loop_margins
    (the gate's: its own grid, golden-section and bisection refinement) on the nominal and a perturbed truth
    plant, and on the paper's designs (unstable there)."""
    from smartbeam.ids import LAW_SIGN

    _, dset = nominal
    _, pert = _perturbed_plant(nominal)
    cases = [(dset.truth, dset.controllers), (pert, dset.controllers), (dset.truth, dset.paper)]
    seen_unstable = False
    for plant, ctrls in cases:
        lin = {k: c for k, c in ctrls.items() if c.law != LAW_SIGN}
        mine = R.close_loops(plant, lin)        # the records: batch_margins on the beam's linear loops together
        batch = batch_margins(plant, lin)
        for cid, c in lin.items():
            ref = loop_margins(plant, c)
            m = mine[cid]
            assert m["disk_alpha"] == batch[cid].disk_alpha and m["stable"] == batch[cid].stable
            assert m["stable"] == ref.stable, cid
            if not ref.stable:
                seen_unstable = True
                assert m["disk_alpha"] == 0.0 and m["delay_margin_samples"] == 0.0
                continue
            # alpha is 2 / a supremum over frequency: the shared grid holds margins' grid for this controller (and
            # the other controllers' poles), so it is never above the gate's value, and equal to it to the
            # refinement's accuracy (a local grid to 3e-5 of a grid step against 30 golden-section steps).
            # (3e-7: the rig designs' peaks near 9 Hz are broad, observed 1.006e-7)
            assert m["disk_alpha"] <= ref.disk_alpha * (1 + 3e-7), cid
            assert m["disk_alpha"] == pytest.approx(ref.disk_alpha, rel=3e-7), cid
            if ref.disk_freq_hz > 1e-3:
                # where a flat peak lies is ill-determined (a 1e-7 change of the value moves it by ~1e-3): 1 %
                assert m["disk_freq_hz"] == pytest.approx(ref.disk_freq_hz, rel=1e-2), cid
            else:                                             # at 0 Hz (theta = 1e-9 on both grids)
                assert m["disk_freq_hz"] < 1e-3, cid
            # delay margin: both refine the same crossing to ~1e-12 rad
            assert m["delay_margin_samples"] == pytest.approx(ref.delay_margin_samples, rel=1e-8), cid
    assert seen_unstable                                      # the unstable branch was exercised


def test_perturbation_stays_within_its_documented_bounds():
    case = load_case()
    sc = R.Scatter()
    b = sc.bounds()
    assert b["core_modulus"] == pytest.approx([0.94, 1.06])
    assert b["piezo_modulus"] == pytest.approx([0.85, 1.15])
    assert b["damping_factor"] == pytest.approx([math.exp(-0.9), math.exp(0.9)])
    n = R.mc_elements(case, sc)
    assert n == 1600                                      # 2.5 mm / 10 = 0.25 mm <= 0.5 mm / 2
    h = case.length / n
    keys = [("core_modulus", "piezo_modulus"), ("core_density", "piezo_density"),
            ("core_thickness", "piezo_thickness")]
    draws = [R.draw(sc, 11, i, len(case.patches)) for i in range(4000)]
    core = np.array([d.core for d in draws])
    pat = np.array([d.patches for d in draws])            # (samples, patches, 4)
    for j, (ck, pk) in enumerate(keys):
        lo, hi = b[ck]
        assert lo <= core[:, j].min() and core[:, j].max() <= hi
        lo, hi = b[pk]
        assert lo <= pat[:, :, j].min() and pat[:, :, j].max() <= hi
    # Not degenerate: the spread is the documented one (a normal truncated at 3 sd has sd 0.9865 of the
    # untruncated; 4000 draws give the sample sd to about 1.1 % (1/sqrt(2 n)), so 5 % is a safe tolerance).
    assert np.std(core[:, 0]) == pytest.approx(0.02 * 0.9865, rel=0.05)
    assert np.std(pat[:, :, 0]) == pytest.approx(0.05 * 0.9865, rel=0.05)
    # The offsets: drawn uniform on +-0.5 mm, the two patches independent.
    off = pat[:, :, 3]
    assert np.abs(off).max() <= sc.position_m
    assert np.std(off) == pytest.approx(sc.position_m / math.sqrt(3), rel=0.05)
    assert abs(np.corrcoef(off[:, 0], off[:, 1])[0, 1]) < 0.05
    # Damping factors: within bounds, and the first n of the stream do not depend on how many are asked for.
    zf = np.concatenate([d.damping_factors(20, sc) for d in draws[:500]])
    assert b["damping_factor"][0] <= zf.min() and zf.max() <= b["damping_factor"][1]
    assert np.std(np.log(zf)) == pytest.approx(0.3 * 0.9865, rel=0.05)
    assert np.array_equal(draws[0].damping_factors(10, sc), draws[0].damping_factors(20, sc)[:10])
    # The perturbed case: factors applied, patches moved by whole nodes of the run's mesh within the band.
    for d in draws[:50]:
        pc = R.apply(case, d, sc)
        assert pc.elements == n
        assert pc.core_material.E == case.core_material.E * d.core[0]
        assert pc.core_thickness == case.core_thickness * d.core[2]
        for p0, p1, (fc, fr, ft, o) in zip(case.patches, pc.patches, d.patches):
            assert np.array_equal(p1.material.cE, p0.material.cE * fc)
            assert p1.material.rho == p0.material.rho * fr
            assert p1.thickness == p0.thickness * ft
            assert p1.length == p0.length
            moved = p1.start - p0.start
            assert abs(moved) <= sc.position_m * (1 + 1e-12)
            assert abs(moved / h - round(moved / h)) < 1e-6
            assert abs(moved - o) <= h / 2 * (1 + 1e-9)       # the nearest node to the drawn offset


def test_snap_keeps_a_patch_on_the_beam():
    from dataclasses import replace

    case = load_case()
    p = replace(case.patches[0], start=0.0)
    h = case.length / 1600
    assert R.snap_offset(case, p, -0.4e-3, 1600, 0.5e-3) == 0.0           # cannot move past the clamp
    assert R.snap_offset(case, p, 0.37e-3, 1600, 0.5e-3) == pytest.approx(1 * h)
    assert R.snap_offset(case, case.patches[0], -0.49e-3, 1600, 0.5e-3) == pytest.approx(-2 * h)


@pytest.mark.parametrize("argv, needle", [
    (["--samples", "0"], "--samples 0: must be an integer in [1, 100000]"),
    (["--samples", "many"], "--samples many: must be an integer >= 1"),
    (["--samples", "2.5"], "--samples 2.5"),
    (["--seed", "-1"], "--seed -1"),
    (["--jobs", "0"], "--jobs 0"),
])
def test_bad_arguments_are_one_line_errors(argv, needle, capsys, tmp_path):
    rc = main(["robustness", *argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith("smartbeam: error: ") and needle in err
    assert not (tmp_path / "out").exists()                 # refused before anything was made


def test_out_that_is_a_file_is_refused(capsys, tmp_path):
    f = tmp_path / "afile"
    f.write_text("mine")
    rc = main(["robustness", "--samples", "1", "--out", str(f)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "is a file, not a folder" in err
    assert f.read_text() == "mine"


def test_bad_scatter_is_refused():
    with pytest.raises(ValueError, match="piezo_modulus"):
        R.Scatter(piezo_modulus=0.4).validate()             # 1 - 3 x 0.4 < 0: a negative stiffness
    with pytest.raises(ValueError, match="damping_log"):
        R.Scatter(damping_log=-0.1).validate()


def test_command_writes_table_and_files(capsys, tmp_path):
    out = tmp_path / "rob"
    rc = main(["robustness", "--samples", "2", "--seed", "5", "--jobs", "1", "--out", str(out)])
    o = capsys.readouterr().out
    assert rc == 0
    assert {p.name for p in out.iterdir()} == set(R.FILES)       # the chunk folder removed once written
    data = json.loads((out / "robustness.json").read_text())
    assert data["settings"]["samples"] == 2 and len(data["samples"]) == 2
    assert list(data["summary"]) == [line.split()[0] for line in o.splitlines()[1:9]]
    md = (out / "robustness.md").read_text()
    assert "| lqg_x_initial |" in md and "only the linear parts" in md
    assert (out / "robustness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_failed_write_leaves_the_old_set(nominal, tmp_path, monkeypatch):
    res = R.run(samples=1, seed=2, jobs=1, nominal=nominal)
    out = tmp_path / "rob"
    R.write(res, out)
    before = {n: (out / n).read_bytes() for n in R.FILES}
    res2 = R.run(samples=1, seed=3, jobs=1, nominal=nominal)
    import os

    real = os.fsync
    calls = []

    def flaky(fd):  # the second file of the new set fails (a full disk): the folder is replaced whole or not
        calls.append(fd)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        real(fd)

    monkeypatch.setattr(os, "fsync", flaky)
    with pytest.raises(OSError):
        R.write(res2, out)
    monkeypatch.setattr(os, "fsync", real)
    assert {n: (out / n).read_bytes() for n in R.FILES} == before
    assert sorted(p.name for p in out.iterdir()) == sorted(R.FILES)   # no temporary left behind


def test_streamed_json_is_the_whole_document_s_dump(nominal):
    """robustness.json, streamed record by record, is byte for byte json.dumps(indent=1) of the whole."""
    res = R.run(samples=2, seed=4, jobs=1, nominal=nominal)
    data = {"settings": res.settings, "nominal": res.nominal, "summary": res.summary, "samples": list(res.samples),
            "run": {"elapsed_s": res.elapsed_s, "jobs": res.jobs}}
    assert R.result_json(res) == json.dumps(data, indent=1, allow_nan=False) + "\n"


def test_chunks_and_work_folder_change_no_record(nominal, tmp_path):
    """Chunk sizes 1 and 3, in memory and through the chunk files, give the same records; a second run on the
    same folder computes nothing (every chunk resumed) and reads the same records back."""
    a = R.run(samples=3, seed=9, jobs=1, nominal=nominal, chunk=1)
    b = R.run(samples=3, seed=9, jobs=1, nominal=nominal, chunk=3, workdir=tmp_path / "w")
    assert _loops_json(a) == _loops_json(b)
    assert b.chunks == {"total": 2, "resumed": 0, "computed": 2, "size": 3}
    c = R.run(samples=3, seed=9, jobs=1, nominal=nominal, chunk=3, workdir=tmp_path / "w")
    assert c.chunks["resumed"] == 2 and c.chunks["computed"] == 0
    assert _loops_json(c) == _loops_json(a) and c.summary == a.summary
    # another seed on the same folder is another run: its chunks are not taken for this one's
    d = R.run(samples=3, seed=10, jobs=1, nominal=nominal, chunk=3, workdir=tmp_path / "w")
    assert d.chunks["resumed"] == 0 and _loops_json(d) != _loops_json(a)
