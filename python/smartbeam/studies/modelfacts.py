"""What the report says about the model before any controller: materials as read, reduced constants, mesh
convergence, static checks, mode shapes, open-loop and loop frequency responses.  Plain data (SI units)."""

from __future__ import annotations

import numpy as np

from ..errors import CaseError
from ..model.materials import Isotropic, Piezo, reduce_to_beam

# The mesh-convergence table: the case's element count times these (a mesh whose nodes miss a patch edge is
# left out: the case refuses it).
MESH_FACTORS = (0.5, 1, 2, 4)
# Table 1's raw digits of PXE-5 and how they are read (case-study.md): one order of magnitude too small for a
# PZT as printed; cE66 = (cE11 - cE12) / 2 = 25.6 GPa confirms the reading.
PXE5_READINGS = (("cE12", "7.984e9", 79.84e9), ("cE13", "8.439e9", 84.39e9), ("cE33", "12.31e9", 123.1e9),
                 ("cE44", "2.564e9", 25.64e9), ("cE66", "2.564e9", 25.64e9))


def _material_row(mat) -> dict:
    if isinstance(mat, Isotropic):
        return {"name": mat.name, "kind": "isotropic", "E_pa": mat.E, "nu": mat.nu, "rho": mat.rho}
    if isinstance(mat, Piezo):
        c = mat.cE
        return {"name": mat.name, "kind": "piezoelectric", "c11_pa": c[0, 0], "c12_pa": c[0, 1], "c13_pa": c[0, 2],
                "c33_pa": c[2, 2], "c44_pa": c[3, 3], "c66_pa": c[5, 5], "d31_m_per_v": mat.d[2, 0],
                "d33_m_per_v": mat.d[2, 2], "d15_m_per_v": mat.d[0, 4], "epsT11_f_per_m": mat.epsT[0, 0],
                "epsT33_f_per_m": mat.epsT[2, 2], "rho": mat.rho}
    return {"name": getattr(mat, "name", "?"), "kind": type(mat).__name__}


def model_facts(bm) -> dict:
    """Materials (and the readings of the garbled digits), beam-reduced constants of every layer for both
    reductions, frequencies by mesh, FE and modal statics, and the flexural mode shapes along the beam."""
    from ..model.assembly import assemble
    from ..model.element import W0
    from ..model.modal import flexural_modes
    from ..model.statics import fe_statics, modal_statics

    case = bm.case
    mats = {case.core_material.name: case.core_material}
    for p in case.patches:
        mats.setdefault(p.material.name, p.material)
    reduced = []
    for name, mat in mats.items():
        for red in ("narrow", "wide"):
            lc = reduce_to_beam(mat, red)
            reduced.append({"material": name, "reduction": red, "c11_pa": lc.c11, "c55_pa": lc.c55,
                            "e31_c_per_m2": lc.e31, "e15_c_per_m2": lc.e15, "eps33_f_per_m": lc.eps33,
                            "eps11_f_per_m": lc.eps11})
    mesh = []
    r = min(case.modes, 4)
    for fac in MESH_FACTORS:
        ne = int(round(fac * case.elements))
        if ne == case.elements:
            f = bm.modal.frequencies_hz[:r]
        else:
            try:
                f = flexural_modes(assemble(case.with_changes(elements=ne)), r).frequencies_hz
            except CaseError:
                continue
        mesh.append({"elements": ne, "frequencies_hz": [float(v) for v in f]})
    fe_st, md_st = fe_statics(bm.fe), modal_statics(bm.modal)
    idx = bm.fe.dof_index[:, W0]
    shapes = []
    for i in range(bm.modal.n_modes):
        w = np.where(idx >= 0, bm.modal.shapes[np.maximum(idx, 0), i], 0.0)
        shapes.append((w / np.max(np.abs(w))).tolist())
    return {
        "materials": [_material_row(m) for m in mats.values()],
        "pxe5_readings": [{"constant": c, "printed_pa": p, "read_pa": v} for c, p, v in PXE5_READINGS]
        if any(getattr(m, "name", "") == "PXE-5" for m in mats.values()) else [],
        "reduced": reduced, "mesh": mesh,
        "statics": {k: {"tip_compliance_m_per_n": s.tip_compliance, "sensor_v_per_mm": s.sensor_v_per_mm,
                        "tip_m_per_v": s.tip_per_volt} for k, s in (("fe", fe_st), ("modal", md_st))},
        "geometry": {"length_m": case.length, "width_m": case.width, "core_thickness_m": case.core_thickness,
                     "elements": case.elements, "width_to_thickness": case.width / case.core_thickness,
                     "patches": [{"name": p.name, "role": p.role, "face": p.face, "start_m": p.start,
                                  "end_m": p.end, "thickness_m": p.thickness} for p in case.patches]},
        "x_nodes_m": bm.fe.x_nodes.tolist(), "mode_shapes": shapes,
    }


def frequency_responses(ss, ctrls: dict, f_hz: np.ndarray) -> dict:
    """Open-loop receptance force -> tip [m/N] and actuator -> sensor [V/V]; the loop gain at the actuator
    |L(j w)| = |K(j w) P(j w)| of each linear design (the loop broken at the plant input, P to the design's
    measurement z = C_z x).  Complex values as (abs, phase [rad])."""
    s = 2j * np.pi * np.asarray(f_hz)
    n = ss.n_states
    lam, V = np.linalg.eig(ss.A)
    Vi = np.linalg.inv(V)

    def tf(C, B):   # C (sI - A)^-1 B by the modal sum, (f, p, m)
        return np.einsum("pi,fi,im->fpm", C @ V, 1.0 / (s[:, None] - lam[None, :]), Vi @ B)

    out = {"f_hz": np.asarray(f_hz).tolist(),
           "tip_per_force": np.abs(tf(ss.C_tip, ss.B_u)[:, 0, 0]).tolist(),
           "sensor_per_actuator": np.abs(tf(ss.C[0:1], ss.B_phi)[:, 0, 0]).tolist(), "loops": {}}
    for name, c in ctrls.items():
        if not hasattr(c, "C_z"):
            continue
        P = tf(c.C_z, ss.B_phi)                               # (f, nz, 1)
        if c.n_states:
            Kc = np.stack([c.C_c @ np.linalg.solve(si * np.eye(c.n_states) - c.A_c, c.B_c) for si in s]) + c.D_c
        else:
            Kc = np.broadcast_to(c.D_c, (s.size,) + c.D_c.shape)
        L = np.einsum("fuz,fzm->fum", Kc, P)[:, 0, 0]
        out["loops"][name] = np.abs(L).tolist()
    del n
    return out
