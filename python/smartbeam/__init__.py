"""smartbeam: active vibration control of smart piezoelectric beams (Vasques & Dias Rodrigues 2006).

As a library (the README's "As a library" section)::

    import smartbeam
    bm = smartbeam.build()                    # the paper's beam; or build("my_case.toml")
    ctrls = smartbeam.design(bm, "initial")  # CGVF, CAVF, LQR-y, LQG-y, LQR-x, LQG-x
    dset = smartbeam.discrete_set(bm)         # 10 kHz plants, controllers, stability checks
    loop = smartbeam.closed_loop(dset.truth, dset.controllers["lqg_x_initial"])   # a python-control system

The names below are imported on first use, so that ``import smartbeam`` (and the command) stays fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

__version__ = "0.4.0"

# public name -> module that defines it
_EXPORTS = {
    "build": "model", "BeamModel": "model",
    "load_case": "case", "Case": "case", "CaseError": "case",
    "study_config": "studyconfig", "StudyConfig": "studyconfig",
    "design": "api", "discrete_set": "api",
    "run_study": "study", "StudyResult": "study",
    "Options": "discretise", "DiscreteSet": "discretise", "DiscretePlant": "discretise",
    "DiscreteController": "discretise", "StabilityCheck": "margins", "CONTROLLER_IDS": "discretise",
    "loop_margins": "margins", "LoopMargins": "margins", "gate": "margins",
    "run_loop": "discrete_loop", "run_scenario": "discrete_loop", "ReferenceController": "discrete_loop",
    "closed_loop": "interop", "plant_state": "interop",
}
__all__ = ["__version__", *_EXPORTS]

if TYPE_CHECKING:
    from .api import design, discrete_set
    from .case import Case, CaseError, load_case
    from .discrete_loop import ReferenceController, run_loop, run_scenario
    from .discretise import CONTROLLER_IDS, DiscreteController, DiscretePlant, DiscreteSet, Options
    from .margins import LoopMargins, StabilityCheck, gate, loop_margins
    from .interop import closed_loop, plant_state
    from .model import BeamModel, build
    from .study import StudyResult, run_study
    from .studyconfig import StudyConfig, study_config


def __getattr__(name: str):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'smartbeam' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
