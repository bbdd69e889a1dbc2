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

from ._version import __version__

# public name -> module that defines it
_EXPORTS = {
    "build": "model.build", "BeamModel": "model.build",
    "load_case": "model.case", "Case": "model.case", "CaseError": "errors",
    "SmartbeamError": "errors", "InputError": "errors", "RefusedError": "errors",
    "study_config": "control.studyconfig", "StudyConfig": "control.studyconfig",
    "design": "api", "discrete_set": "api",
    "run_study": "studies.study", "StudyResult": "studies.study",
    "Options": "discrete.contract", "DiscreteSet": "pipeline", "DiscretePlant": "discrete.contract",
    "DiscreteController": "discrete.contract", "StabilityCheck": "analysis.stability", "CONTROLLER_IDS": "ids",
    "loop_margins": "analysis.margins", "LoopMargins": "analysis.margins", "gate": "analysis.gate",
    "run_loop": "discrete.reference", "run_scenario": "discrete.reference", "ReferenceController": "discrete.reference",
    "closed_loop": "interop", "plant_state": "interop",
    "held_force": "control.noise", "controller_id": "ids", "parse_controllers": "ids",
}
__all__ = ["__version__", *_EXPORTS]

if TYPE_CHECKING:
    from .api import design, discrete_set
    from .model.case import Case, load_case
    from .errors import CaseError, InputError, RefusedError, SmartbeamError
    from .discrete.reference import ReferenceController, run_loop, run_scenario
    from .ids import CONTROLLER_IDS
    from .discrete.contract import DiscreteController, DiscretePlant, Options
    from .pipeline import DiscreteSet
    from .analysis.margins import LoopMargins, loop_margins
    from .analysis.stability import StabilityCheck
    from .analysis.gate import gate
    from .interop import closed_loop, plant_state
    from .control.noise import held_force
    from .ids import controller_id, parse_controllers
    from .model.build import BeamModel, build
    from .studies.study import StudyResult, run_study
    from .control.studyconfig import StudyConfig, study_config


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
