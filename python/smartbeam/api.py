"""The package as a library, in a few calls from a notebook (the README's "As a library" example):

    bm = smartbeam.build()                                  # case -> FE -> modal model -> state space
    ctrls = smartbeam.design(bm, "initial")                # the paper's six controllers of one scenario
    dset = smartbeam.discrete_set(bm, rate_hz=10_000)       # fixed-rate plants, controllers and their checks

Thin wrappers that fill in the defaults the commands use (the case's [study] table, the codegen options); the
work is done by the modules they call (smartbeam.model.build, smartbeam.control.designs, smartbeam.pipeline).
"""

from __future__ import annotations

from .blas import single_thread
from .control.studyconfig import StudyConfig, study_config
from .discrete.contract import Options
from .errors import InputError
from .ids import CONTROLLER_IDS, parse_controllers
from .model.build import BeamModel
from .pipeline import DiscreteSet, discretise


def design(bm: BeamModel, scenario: str = "initial", cfg: StudyConfig | None = None) -> dict:
    """The controllers of one scenario of the study, designed on the continuous modal model.

    Parameters
    ----------
    bm : BeamModel
        The model (:func:`smartbeam.build`).
    scenario : {"initial", "white-noise"}
        Which scenario's design parameters (the case's ``[study]`` table, paper Section 4).
    cfg : StudyConfig, optional
        The study configuration; default ``study_config(bm.case)``.

    Returns
    -------
    dict
        Name -> design: ``"CGVF"``, ``"LQR-y"``, ``"LQG-y"``, ``"LQR-x"``, ``"LQG-x"``
        (:class:`~smartbeam.control.designs.LinearController`, each with ``to_control()``) and ``"CAVF"``
        (:class:`~smartbeam.control.designs.CAVFDesign`, not linear).  Voltages in V, gains in SI units.
    """
    from .control.designs import design_scenario

    cfg = study_config(bm.case) if cfg is None else cfg
    key = scenario.replace("_", "-")
    if key not in cfg.designs:
        raise InputError(f"scenario {scenario!r}: allowed {', '.join(repr(s) for s in cfg.designs)}")
    return design_scenario(bm.ss, cfg.designs[key], cfg)


def discrete_set(bm: BeamModel, rate_hz: float = Options.rate_hz, truth_cutoff_hz: float = Options.truth_cutoff_hz,
                 predictor: bool = False, cgvf_corner_hz: float | None = None, controllers=None,
                 cfg: StudyConfig | None = None, designs: str = "robust") -> DiscreteSet:
    """The fixed-rate plants and controllers that ``smartbeam codegen`` writes, with their stability checks.

    Parameters
    ----------
    bm : BeamModel
        The model (:func:`smartbeam.build`).
    rate_hz : float
        Sample rate [Hz] (default 10 kHz).
    truth_cutoff_hz : float
        The truth plant keeps every FE mode below this frequency [Hz] (default 5 kHz, at most rate/2).
    predictor : bool
        Kalman filter in predictor form x[k+1|k] instead of the current estimator x[k|k].
    cgvf_corner_hz : float, optional
        Corner of CGVF's band-limited differentiator [Hz] (default rate/5).
    controllers : str or sequence of str, optional
        Which controllers: ids (``"lqg_x_initial"``) or names in either spelling (``"lqg_x"``, ``"LQG-x"``:
        both scenarios); default all.
    cfg : StudyConfig, optional
        The study configuration; default ``study_config(bm.case)``.
    designs : {"robust", "paper"}
        The shipped robust designs (default: statically corrected model, estimators tuned to pass the margin
        gate) or the paper's designs discretised.

    Returns
    -------
    DiscreteSet
        ``.design`` and ``.truth`` (:class:`~smartbeam.discrete.contract.DiscretePlant`), ``.controllers[id]``
        (:class:`~smartbeam.discrete.contract.DiscreteController`), ``.checks[id]`` = (design check, truth check)
        (:class:`~smartbeam.analysis.stability.StabilityCheck`: ``.stable``, ``.max_radius``, ``.verdict()``),
        ``.gates[id]`` (:class:`~smartbeam.analysis.gate.GateResult`: margins on the truth plant); every plant and
        controller has ``to_control()``.  No loop is refused here (``smartbeam codegen`` refuses).
    """
    cfg = study_config(bm.case) if cfg is None else cfg
    opts = Options(rate_hz=rate_hz, truth_cutoff_hz=truth_cutoff_hz, predictor=predictor,
                   cgvf_corner_hz=cgvf_corner_hz, designs=designs)
    ids = CONTROLLER_IDS if controllers is None else parse_controllers(controllers)
    with single_thread():  # the same numbers as codegen (deterministic BLAS)
        return discretise(bm, cfg, opts, ids)
