"""Fixtures several test files share: the built-in case's model, its shipped discrete set and one whole
``smartbeam study`` run, each built once per test run.

Under pytest-xdist (the test command runs ``-n 2``) a session fixture is per worker; the expensive ones are made
by the first worker that asks, under a file lock in the run's own temporary folder, and the others read its
pickle (`_once_per_run`): the shipped set's detune ladder runs the margin gate some thirty times (8 s), the study
about 50 s.  The run's temporary folder is new for every run, so nothing is reused across runs."""

from __future__ import annotations

from smartbeam.blas import pin_kernel

pin_kernel()  # before numpy loads (smartbeam.blas): the generated headers' bytes are the Haswell kernel's

import json  # noqa: E402
import os  # noqa: E402
import pickle  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
from filelock import FileLock  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from smartbeam.discrete.contract import Options  # noqa: E402
from smartbeam.pipeline import discretise  # noqa: E402


def _once_per_run(tmp_path_factory, name: str, make):
    """``make()`` once per test run.  Without xdist, directly (a session fixture is already once per run).  Under
    xdist, by the first worker to take the lock; it pickles the value into the folder the workers of this run
    share (the parent of each worker's basetemp, new for every run), the others unpickle it."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return make()
    path = tmp_path_factory.getbasetemp().parent / f"{name}.pickle"
    with FileLock(str(path) + ".lock"):
        if path.is_file():
            return pickle.loads(path.read_bytes())
        value = make()
        path.write_bytes(pickle.dumps(value))  # readers only read under the lock: never a half-written file
        return value


def _model_and_shipped():
    from smartbeam.control.studyconfig import study_config
    from smartbeam.model.build import build

    bm = build(None)
    cfg = study_config(bm.case)
    with threadpool_limits(limits=1):  # BLAS on one thread, as codegen builds it (the same numbers)
        return bm, cfg, discretise(bm, cfg, Options())


@pytest.fixture(scope="session")
def _built(tmp_path_factory):
    # the model and the set in one pickle, so that the set's references into the model stay shared
    return _once_per_run(tmp_path_factory, "model-and-shipped", _model_and_shipped)


@pytest.fixture(scope="session")
def model(_built):
    """(BeamModel, StudyConfig) of the built-in case."""
    bm, cfg, _ = _built
    return bm, cfg


@pytest.fixture(scope="session")
def shipped(_built):
    """The shipped robust designs of the built-in case at the default options (what `smartbeam codegen`
    writes): ``.controllers``, the plants, ``.gates`` and, in ``.paper``, the paper's designs."""
    return _built[2]


def _ladder_set():
    from smartbeam.control.studyconfig import study_config
    from smartbeam.model.build import build

    bm = build(None)
    with threadpool_limits(limits=1):
        return discretise(bm, study_config(bm.case), Options(designs="ladder"))


@pytest.fixture(scope="session")
def ladder(tmp_path_factory):
    """The detune-ladder designs (codegen's defaults before issue 15; ``--designs ladder``): the ones rig.md
    measured.  Built once per run as the shipped set is."""
    return _once_per_run(tmp_path_factory, "ladder", _ladder_set)


@pytest.fixture(autouse=True, scope="session")
def python_control_reference_by_solve():
    """python-control's frequency responses (the tests' independent reference) by its solve per point, as without
    slycot: with slycot installed (a dependency since issue 15) StateSpace.__call__ goes through SLICOT's TB05AD
    (Laub's Hessenberg method, unbalanced), which on these controllers (eigenvector condition numbers to 1e10) is
    1e-6 relative off the solve, above the tests' 1e-9 tolerances.  Its own fallback path is kept."""
    import control

    def _no_laub(self, x):
        raise ImportError("tests: python-control's solve path")

    saved = control.StateSpace.slycot_laub
    control.StateSpace.slycot_laub = _no_laub
    yield
    control.StateSpace.slycot_laub = saved


@dataclass(frozen=True)
class StudyRun:
    """One ``smartbeam study --out DIR --duration 0.3 --seeds 2`` of the built-in case (the command line, as a
    user runs it).  Read-only for the tests: copy ``out`` before changing anything in it."""

    out: Path        # the report folder
    stdout: str
    stderr: str
    results: dict    # results.json
    args: tuple      # the command line after ``smartbeam``


STUDY_ARGS = ("study", "--duration", "0.3", "--seeds", "2")


def _run_study(root: Path) -> StudyRun:
    out = root / "study-report"
    args = (*STUDY_ARGS, "--out", str(out))
    p = subprocess.run([sys.executable, "-m", "smartbeam", *args], capture_output=True, text=True, timeout=600,
                       cwd=root)
    assert p.returncode == 0, p.stderr
    return StudyRun(out, p.stdout, p.stderr, json.loads((out / "results.json").read_text()), args)


@pytest.fixture(scope="session")
def study_run(tmp_path_factory) -> StudyRun:
    """The one whole-study run of the test run, shared by tests/test_study.py and tests/test_outputs.py."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the folder the workers share: the report stays where the pickle points
    return _once_per_run(tmp_path_factory, "study-run", lambda: _run_study(root))


@pytest.fixture
def python_control_own_response(monkeypatch):
    """python-control's frequency response by its own solve per point, as without slycot.

    With slycot installed (issue 15 needs it) ``StateSpace.__call__`` goes through slycot's tb05ad (Laub's
    Hessenberg method), which loses about six digits on these controllers (eigenvector condition numbers up to
    1e10): the 1e-9 comparisons against python-control then fail on slycot's rounding, not on ours.  Raising in
    ``slycot_laub`` takes python-control's documented fall-back, a linear solve per frequency."""
    import control

    def no_slycot(self, x):
        raise ImportError("slycot's tb05ad left out on purpose (tests/conftest.py)")

    monkeypatch.setattr(control.StateSpace, "slycot_laub", no_slycot)
