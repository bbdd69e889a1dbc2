"""The whole model of a case in one call: case -> FE model -> modal model -> state space."""

from __future__ import annotations

from dataclasses import dataclass

from .assembly import FEModel, assemble
from .case import Case, load_case
from .modal import ModalModel, Modes, flexural_modes, modal_model
from .statespace import StateSpace, state_space


@dataclass(frozen=True)
class BeamModel:
    """Everything :func:`build` makes of a case, SI units throughout.

    Parameters
    ----------
    case : Case
        The validated case.
    fe : FEModel
        The FE model (paper Section 2).
    modes : Modes
        Its flexural modes.
    modal : ModalModel
        The modal model (paper Eqs. 6-8).
    ss : StateSpace
        Its state space (paper Eqs. 9-11).
    """

    case: Case
    fe: FEModel
    modes: Modes
    modal: ModalModel
    ss: StateSpace


def build(case: Case | str | None = None) -> BeamModel:
    """Build the whole model of a case: FE assembly, flexural modes, modal model, state space.

    Parameters
    ----------
    case : Case, str, path or None
        A validated :class:`~smartbeam.model.case.Case`, the path of a case file (TOML, schema in smartbeam.model.case), or
        None for the built-in case (the paper's beam, ``smartbeam/cases/paper.toml``).

    Returns
    -------
    BeamModel
        ``.fe`` (sparse K, M [N/m, kg] with electrodes), ``.modes``, ``.modal`` (``frequencies_hz`` [Hz],
        ``zeta`` [-], participations), ``.ss`` (:class:`~smartbeam.model.statespace.StateSpace`: inputs phi_a [V],
        F [N]; outputs phi_s [V], phi_s' [V/s], w_tip [m]; ``to_control()``).

    Raises
    ------
    CaseError
        A field of the case file is missing or out of range (the message names it).
    """
    if not isinstance(case, Case):
        case = load_case(case)
    fe = assemble(case)
    modes = flexural_modes(fe, case.modes)
    mm = modal_model(case, fe, modes)
    return BeamModel(case=case, fe=fe, modes=modes, modal=mm, ss=state_space(mm))
