"""What the study writes and prints: results.json says what made it (schema version, generator version, input
hash that follows the inputs), the console table labels every column as exact or estimated, and the
comparison chart's titles fit their panels without overlapping."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

# Every test here reads the one study run (tests/conftest.py): on one xdist worker (--dist loadgroup), so that
# the other does not wait for it.
pytestmark = pytest.mark.xdist_group("study-run")


def test_results_json_says_what_made_it(study_run):
    from smartbeam._version import __version__
    from smartbeam.report.study import SCHEMA_VERSION

    from dataclasses import replace

    from smartbeam import build, study_config
    from smartbeam.model.case import case_source
    from smartbeam.report.study import study_input_hash

    a = study_run.results
    assert study_run.args[:5] == ("study", "--duration", "0.3", "--seeds", "2")  # the inputs hashed below
    assert a["schema_version"] == SCHEMA_VERSION == 1
    assert a["generator"] == "smartbeam" and a["generator_version"] == __version__
    assert a["input_hash"].startswith("sha256:") and len(a["input_hash"]) == 7 + 64
    # the hash of the run's inputs (built-in case file, --duration 0.3 --seeds 2), recomputed here
    cfg = replace(study_config(build().case).with_duration(0.3), seeds=2)
    data = case_source(None)[0]
    assert study_input_hash(data, cfg) == a["input_hash"]
    assert study_input_hash(data, replace(cfg, saturate=True)) != a["input_hash"]     # an option changes it
    assert study_input_hash(data + b"\n# comment", cfg) != a["input_hash"]           # so does the case file


def test_console_table_labels_exact_and_estimated(study_run):
    out, res = study_run.stdout, study_run.results
    lines = out.splitlines()
    assert "reduction [dB]" in lines[0] and "exact" in lines[1] and "estimated" in lines[1]
    rows = {l.split()[0]: l for l in lines[2:] if l.split() and l.split()[0] in res["loops"]}
    assert set(rows) == set(res["loops"])
    for name, row in rows.items():
        m = res["loops"][name]
        if name == "open":
            continue
        est = m["first_mode_reduction_db_estimated"]
        assert f"{est:.1f}" == row.split()[-1]             # the last column is the estimate (the chart's)
        if m["first_mode_reduction_method"] == "exact":
            assert f"{m['first_mode_reduction_db']:.1f}" == row.split()[-2]
        else:                                               # CAVF: no exact value, and its stds are marked
            assert "*" in row and "estimated only" in out


def test_comparison_chart_titles_fit_and_do_not_overlap(study_run, tmp_path, monkeypatch):
    """The chart of the study's own metrics (the shared run's results.json), drawn as the report draws it: every
    title, unit and tick label inside the figure, no two titles overlapping.  The figure is taken at the report's
    ``figstyle.save`` (monkeypatched, so restored whatever happens, and still writing the file); the metrics go in
    as a plain namespace, the one attribute comparison_figure reads, so the test does not depend on how a
    StudyResult is built."""
    from smartbeam.report import figstyle
    from smartbeam.report import study as report

    metrics = {n: {k: (float("nan") if v is None else v) for k, v in m.items()}
               for n, m in study_run.results["loops"].items()}
    captured = []
    real_save = figstyle.save

    def save(fig, path):
        captured.append(fig)
        real_save(fig, path)

    monkeypatch.setattr(figstyle, "save", save)
    report.comparison_figure(SimpleNamespace(metrics=metrics), tmp_path / "chart.png")
    assert len(captured) == 1 and (tmp_path / "chart.png").is_file()
    fig = captured[0]
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    boxes = []
    for ax in fig.axes:
        if not ax.axison:       # the legend's panel
            continue
        for t in (ax.title, ax.yaxis.label, *ax.get_xticklabels()):
            if not t.get_text():
                continue
            bb = t.get_window_extent(r)
            # inside the figure; half a pixel for the rounding of the text's extent
            assert bb.x0 >= -0.5 and bb.y0 >= -0.5 and bb.x1 <= W + 0.5 and bb.y1 <= H + 0.5, \
                f"cut off: {t.get_text()!r}"
        if ax.title.get_text():
            boxes.append((ax.title.get_text(), ax.title.get_window_extent(r)))
        assert ax.yaxis.label.get_text().startswith("[")   # the unit
    assert len(boxes) == len(report.LABELS)
    for i, (ta, a) in enumerate(boxes):
        for tb, b in boxes[i + 1:]:
            assert not a.overlaps(b), f"titles overlap: {ta!r} / {tb!r}"
