"""Static figures of a model: tip compliance, sensor voltage per tip deflection, tip deflection per volt.

All from the full FE model (sensor open-circuit, actuator voltage-driven; conventions of
:mod:`smartbeam.model.assembly`), and the same three from a truncated modal model for comparison (a truncated model
misses the static flexibility of the modes it drops).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from .assembly import FEModel
from .modal import ModalModel


@dataclass(frozen=True)
class StaticFigures:
    """The three static figures of a model.

    Parameters
    ----------
    tip_compliance : float
        Tip deflection per tip force [m/N].
    sensor_v_per_mm : float
        Sensor voltage per mm of tip deflection under a tip force [V/mm].
    tip_per_volt : float
        Tip deflection per actuator volt [m/V].
    """

    tip_compliance: float
    sensor_v_per_mm: float
    tip_per_volt: float


def fe_statics(fe: FEModel) -> StaticFigures:
    """The static figures of the full FE model (static solves with K).

    Parameters
    ----------
    fe : FEModel
        The FE model.

    Returns
    -------
    StaticFigures
        Exact for the FE model.
    """
    lu = spla.splu(fe.K.tocsc())
    e = fe.force_vector()
    q_f = lu.solve(e)
    q_v = lu.solve(-fe.electrode("actuator").g)
    w_f = e @ q_f
    return StaticFigures(tip_compliance=float(w_f),
                         sensor_v_per_mm=float(fe.electrode("sensor").c @ q_f / (w_f * 1e3)),
                         tip_per_volt=float(e @ q_v))


def modal_statics(mm: ModalModel) -> StaticFigures:
    """The static figures of a truncated modal model: the sums over its modes of t_i f_i / omega_i^2 etc.

    Parameters
    ----------
    mm : ModalModel
        The modal model.

    Returns
    -------
    StaticFigures
        Without the static flexibility of the modes ``mm`` drops.
    """
    w2 = mm.omega ** 2
    wf = float(np.sum(mm.t_tip * mm.f_tip / w2))
    return StaticFigures(tip_compliance=wf,
                         sensor_v_per_mm=float(np.sum(mm.c_sens * mm.f_tip / w2) / (wf * 1e3)),
                         tip_per_volt=float(np.sum(mm.t_tip * -mm.b_act / w2)))


def static_tip_force_shape(fe: FEModel, tip_displacement: float) -> tuple[np.ndarray, float]:
    """The static DoF vector under the tip force that gives a tip displacement, and that force.

    Parameters
    ----------
    fe : FEModel
        The FE model.
    tip_displacement : float
        The tip displacement [m].

    Returns
    -------
    q : numpy.ndarray
        The static DoF vector (FE DoFs).
    force : float
        The tip force [N].
    """
    e = fe.force_vector()
    q = spla.splu(fe.K.tocsc()).solve(e)
    F = tip_displacement / (e @ q)
    return q * F, float(F)


def fe_static_gains(fe: FEModel) -> np.ndarray:
    """The full FE model's static gains (sensor open-circuit, conventions of :mod:`smartbeam.model.assembly`).

    Parameters
    ----------
    fe : FEModel
        The FE model.

    Returns
    -------
    numpy.ndarray
        (2, 2): rows sensor voltage [V], tip displacement [m]; columns actuator voltage phi_a [V], tip force F [N].
    """
    lu = spla.splu(fe.K.tocsc())
    e = fe.force_vector()
    q_v = lu.solve(-fe.electrode("actuator").g)
    q_f = lu.solve(e)
    c = fe.electrode("sensor").c
    return np.array([[c @ q_v, c @ q_f], [e @ q_v, e @ q_f]], dtype=float)


def modal_static_gains(mm: ModalModel) -> np.ndarray:
    """The static gains of a truncated modal model, in the layout of :func:`fe_static_gains`.

    The sum over its modes of each mode's static contribution, [c_i, t_i]^T [-b_i, f_i] / omega_i^2.

    Parameters
    ----------
    mm : ModalModel
        The modal model.

    Returns
    -------
    numpy.ndarray
        (2, 2) as :func:`fe_static_gains`.
    """
    out = np.vstack([mm.c_sens, mm.t_tip]) / mm.omega ** 2
    inp = np.vstack([-mm.b_act, mm.f_tip])
    return out @ inp.T


def static_correction(fe: FEModel, mm: ModalModel) -> np.ndarray:
    """The static correction of the modes that a modal model truncates: the feedthrough of the truncated model.

    D = G_FE(0) - sum over the retained modes of their static contribution, for every input/output pair
    (Moheimani & Fleming 2006, Clark, Saunders & Gibbs 1998).  The modes above the cut-off respond
    quasi-statically in the band of interest, so their whole contribution is this constant; with it the modal
    model's static gains are the FE static solve's, whatever the cut-off.

    Parameters
    ----------
    fe : FEModel
        The FE model.
    mm : ModalModel
        The truncated modal model of ``fe``.

    Returns
    -------
    numpy.ndarray
        D, (2, 2) as :func:`fe_static_gains`.
    """
    return fe_static_gains(fe) - modal_static_gains(mm)
