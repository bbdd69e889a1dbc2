"""The study's report folder: figures in the manner of the paper's Figs. 3-9, report.md with every figure of
case-study.md beside the paper's, and results.json with every number.

Written into a temporary folder that replaces ``out`` as a whole at the end (smartbeam.fileio), so an interrupted run
never leaves a half-written report.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ..control.studyconfig import LOOPS
from ..fileio import atomic_write_text
from ..studies.study import PAPER, StudyResult
from .figures import LABELS, comparison_figure, paper_figures  # noqa: F401  (the report's public names)
from .modelfigs import extra_figures
from .folder import MANIFEST, MARKER, _MANIFEST_HEAD, check_output_folder, new_report_folder, replace_folder  # noqa: F401
from .markdown import _fmt, _markdown, _reasons  # noqa: F401

# results.json: SCHEMA_VERSION counts incompatible changes of its layout (a key renamed, moved or given another
# meaning or unit); adding keys does not change it. Version 1: the layout of smartbeam 0.2.
SCHEMA_VERSION = 1


def study_input_hash(case_data: bytes, cfg) -> str:
    """``sha256:`` of what a study's numbers depend on (:func:`smartbeam.provenance.input_hash`): the case file's
    bytes and the effective study configuration (after the command-line overrides)."""
    from .. import provenance

    return provenance.input_hash("smartbeam-study-inputs-v1", case_data, "config", _clean(dict(cfg.__dict__)))


def results_json(res: StudyResult, extra: dict) -> dict:
    """The content of results.json: first what made it (``schema_version``, ``generator``,
    ``generator_version``, ``input_hash``), then every number of the report (SI units, or the unit in the key:
    ``_mm``, ``_db``, ``_hz``)."""
    from .._version import __version__

    loops = {}
    for name in LOOPS:
        m = dict(res.metrics[name])
        if name == "open":
            m.pop("first_mode_reduction_db", None)
        loops[name] = m  # infinities (a record too short to settle) become null in _clean
    return {
        "schema_version": SCHEMA_VERSION,
        "generator": "smartbeam",
        "generator_version": __version__,
        "input_hash": extra.get("input_hash"),
        "frequencies_hz": res.frequencies_hz,
        "loops": loops,
        "paper": PAPER,
        "initial_field": {"tip_force_n": res.initial_force, "tip_of_modal_projection_m": res.x0_tip,
                          "requested_tip_m": res.cfg.initial_tip},
        "closed_loop_poles": res.poles,
        "ambiguities": res.ambiguities,
        "model": res.model,
        "config": {k: v for k, v in res.cfg.__dict__.items() if k != "designs"} | {"designs": res.cfg.designs},
        **extra,
    }


def _clean(o):
    """JSON has no infinity: a settling time beyond the record becomes null."""
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def write_report(res: StudyResult, out, extra: dict, progress) -> Path:
    """Write the report into ``out`` (check_output_folder's rules), replaced as a whole at the end (made in a
    sibling folder under the folder's lock, swapped in with one rename: smartbeam.folders.replace_folder)."""
    out = check_output_folder(out)
    with new_report_folder(out) as tmp:
        paper_figures(res, tmp)
        extra_figures(res, tmp)
        progress("figures written")
        if extra.get("real_beam"):
            from .realbeam import FIGURE
            from .realbeam import plot as real_beam_plot

            real_beam_plot(extra["real_beam"], tmp / FIGURE)
            if extra["real_beam"].get("rig"):
                from .realbeam import BODE_FIGURE, bode_plot

                bode_plot(extra["real_beam"]["rig"], tmp / BODE_FIGURE)
        extra = dict(extra)
        if "t0" in extra:
            extra["total_s"] = time.perf_counter() - extra.pop("t0")
        atomic_write_text(tmp / "report.md", _markdown(res, extra))
        atomic_write_text(tmp / MARKER, json.dumps(_clean(results_json(res, extra)), indent=1, allow_nan=False) + "\n")
    return out
