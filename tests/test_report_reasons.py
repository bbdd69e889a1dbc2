"""Every sentence of the report that compares or explains is chosen by what the run computed (issue 17).

A short study (0.5 s records, 2 seeds) of a case that is not the paper's (a 0.3 m beam) and of the paper's beam
is rendered; every verdict a sentence states is checked against the numbers it quotes:

* "spans a-b U, which brackets / does not reach the paper's p U": a <= p <= b exactly when it says brackets;
* "ranges a-b s (bracketing / not bracketing the paper's p s": likewise;
* "it is v1 V instead of v0 V (nearer / not nearer the paper's p V": |v1 - p| < |v0 - p| when it says nearer;
* the sensitivity table's "paper inside" column against its spread;
* CAVF's "inside the band in k of n runs" against the sweep's rows;
* no "as the paper" for records other than the paper's 2 s, no "exact (analytic receptance)" for CAVF, no
  explanation written for the paper's beam on another beam.
"""

from __future__ import annotations

import re
from dataclasses import replace

import pytest

from smartbeam.control.studyconfig import study_config
from smartbeam.model.build import build
from smartbeam.report.markdown import _markdown
from smartbeam.report.reasons import reasons
from smartbeam.studies.study import reduction_sensitivity, run_study

NUM = r"(-?[0-9.]+(?:e-?[0-9]+)?)"


def _study(case, builtin):
    bm = build(case)
    cfg = replace(study_config(bm.case), duration=0.5, seeds=2)
    res = run_study(bm, cfg)
    extra = {"case_name": "t", "case_source": "t", "reduction": bm.case.reduction, "damping": list(bm.modal.zeta),
             "builtin": builtin, "reduction_sensitivity": reduction_sensitivity(bm, cfg)}
    return res, extra, _markdown(res, extra)


@pytest.fixture(scope="module")
def other():
    return _study(build().case.with_changes(length=0.3, elements=120), False)   # 2.5 mm elements: patch edges on nodes


@pytest.fixture(scope="module")
def paper_short():
    return _study(None, True)


def _check_verdicts(text):
    n = 0
    for a, b, verdict, p in re.findall(NUM + "-" + NUM + r" \S+, which (brackets|does not reach) the paper's " + NUM, text):
        assert (float(a) <= float(p) <= float(b)) == (verdict == "brackets"), (a, b, verdict, p)
        n += 1
    for a, b, verdict, p in re.findall(r"ranges " + NUM + "-" + NUM + r" s \((bracketing|not bracketing) the paper's "
                                       + NUM, text):
        assert (float(a) <= float(p) <= float(b)) == (verdict == "bracketing")
        n += 1
    for v1, v0, verdict, p in re.findall(r"it is " + NUM + " V instead of " + NUM + r" V \((nearer|not nearer) the "
                                         r"paper's " + NUM, text):
        assert (abs(float(v1) - float(p)) < abs(float(v0) - float(p))) == (verdict == "nearer")
        n += 1
    for lo, hi, unit, p, inside in re.findall(r"\| " + NUM + "-" + NUM + r" (\S+) \| " + NUM + r" \S+ \| (yes|no) \|", text):
        # the table prints 3 significant digits: a paper value on the rounded edge is not decided by the text
        lo_, hi_, p_ = float(lo), float(hi), float(p)
        if p_ not in (lo_, hi_):
            assert (lo_ <= p_ <= hi_) == (inside == "yes"), (lo, hi, p, inside)
        n += 1
    return n


def test_other_case_report_states_nothing_its_numbers_do_not_show(other):
    res, extra, md = other
    assert reasons(res, extra) == {}
    assert "FFTs, as the paper" not in md and "0.5 s FFTs" in md and "2 s FFT" not in md
    assert "exact (analytic receptance)" not in md
    assert _check_verdicts(md) >= 5          # the sensitivity table's rows at least
    sw = res.ambiguities["cavf_amplitude"]
    k = sum(1 for r in sw["rows"] if r["tip_at_off_mm"] is not None and r["tip_at_off_mm"] <= r["band_mm"])
    assert f"inside the band in {k} of the {len(sw['rows'])} runs" in md
    lo, hi = sw["settling_5pct_range_s"]
    assert f"settling time ranges {lo:.3g}-{hi:.3g} s" in md
    assert ("ill-conditioned" in md) == ((hi - lo) / hi > 0.25)
    for word in ("coupling", "would give", "G = 0.4", "q = 0.0004"):
        assert word not in md


def test_paper_case_reasons_follow_the_run(paper_short):
    res, extra, md = paper_short
    why = reasons(res, extra)
    assert _check_verdicts(" ".join(why.values())) >= 6
    _check_verdicts(md)
    assert "exact (analytic receptance)" not in " ".join(v for (k, n), v in why.items() if n == "CAVF")
    for (key, name), s in why.items():
        if key == "tip_std_mm" and name != "open":
            r = res.metrics[name]["tip_std_ratio"]
            assert f"is {r:.2f} against" in s
    assert "0.5 s records" in md and "FFTs, as the paper" not in md
