"""The whole model of a case in one call: case -> FE model -> modal model -> state space."""

from __future__ import annotations

from dataclasses import dataclass

from .assembly import FEModel, assemble
from .case import Case, load_case
from .modal import ModalModel, Modes, flexural_modes, modal_model
from .statespace import StateSpace, state_space


@dataclass(frozen=True)
class BeamModel:
    case: Case
    fe: FEModel
    modes: Modes
    modal: ModalModel
    ss: StateSpace


def build(case: Case | str | None = None) -> BeamModel:
    """Build the model of ``case`` (a Case, a case-file path, or None for the built-in case)."""
    if not isinstance(case, Case):
        case = load_case(case)
    fe = assemble(case)
    modes = flexural_modes(fe, case.modes)
    mm = modal_model(case, fe, modes)
    return BeamModel(case=case, fe=fe, modes=modes, modal=mm, ss=state_space(mm))
