"""Fixtures several test files share: the built-in case's model and its shipped discrete set, built once per
session (the set's detune ladder runs the margin gate some thirty times: seconds a file otherwise repeats)."""

from __future__ import annotations

from smartbeam.blas import pin_kernel

pin_kernel()  # before numpy loads (smartbeam.blas): the generated headers' bytes are the Haswell kernel's

import pytest  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from smartbeam.discrete.contract import Options  # noqa: E402
from smartbeam.pipeline import discretise  # noqa: E402


@pytest.fixture(scope="session")
def model():
    """(BeamModel, StudyConfig) of the built-in case."""
    from smartbeam.model.build import build
    from smartbeam.control.studyconfig import study_config

    bm = build(None)
    return bm, study_config(bm.case)


@pytest.fixture(scope="session")
def shipped(model):
    """The shipped robust designs of the built-in case at the default options (what `smartbeam codegen`
    writes): ``.controllers``, the plants, ``.gates`` and, in ``.paper``, the paper's designs.  BLAS on one
    thread, as codegen builds it (the same numbers)."""

    bm, cfg = model
    with threadpool_limits(limits=1):
        return discretise(bm, cfg, Options())


@pytest.fixture(scope="session")
def ladder(model):
    """The detune-ladder designs (codegen's defaults before issue 15; ``--designs ladder``): the ones rig.md
    measured."""
    from smartbeam.discrete.contract import Options
    from smartbeam.pipeline import discretise

    bm, cfg = model
    with threadpool_limits(limits=1):
        return discretise(bm, cfg, Options(designs="ladder"))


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
