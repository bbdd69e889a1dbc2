"""Case files: the TOML description of a smart beam, validated in full before anything is computed.

Schema (SI units; x from the clamp, z up, the top face is the paper's layer b and the bottom face layer a)::

    name = "..."                     # optional
    reduction = "narrow" | "wide" | "wide-faces"  # beam reduction (smartbeam.model.materials), default "narrow"
    [beam]
    length, width                    # m, > 0
    boundary = "clamped-free"        # the only boundary supported
    shear_correction                 # [0.1, 1], default 5/6
    tip_mass                         # kg, a point mass on the free tip (an accelerometer, a bond lump), >= 0, default 0
    core = { material = NAME | {inline}, thickness = m }
    [[patches]]                      # one table per piezoelectric patch
    name, role = "actuator" | "sensor", face = "top" | "bottom", start, length, thickness (m),
    material = NAME | {inline}, poling = "up" | "down" (default "up", along +z),
    electrode = "element-average" | "equipotential"   (sensors only; default "element-average"),
    coupling_scale                   # factor on the patch's beam-reduced e31 and e15 (a bond's or poling's loss
                                     # of coupling, fitted by `smartbeam identify`), in [0.1, 10], default 1
    [mesh]
    elements                         # equal elements; every patch edge must fall on a node
    [modal]
    modes                            # flexural modes kept (r)
    damping = [zeta_1, ..., zeta_r]  # modal damping ratios, at least `modes` of them, each in [0, 1)
    residual_damping                 # ratio for the modes beyond r (truth plants), default 0.005
    [materials.NAME]                 # optional user materials, same fields as the inline form
    kind = "isotropic": E, nu, rho
    kind = "piezo": c11, c12, c13, c33, c44, c66 [Pa], d31, d33, d15 [m/V], epsT11_rel, epsT33_rel, rho
                    (optional mm2 extras c22, c23, c55, d32, d24, epsT22_rel)

Any other top-level table (the control study's ``[study]``, for instance) is kept as raw data in
``Case.extra`` for the stage that owns it to validate.

Every problem is reported as a :class:`CaseError` naming the field, the value and what is allowed.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

from ..errors import CaseError
# Reading the file and the field readers are their own modules (issue 19: one job per module, 500 lines at most);
# the names stay importable from here, where the case's callers have always found them.
from .casefields import _choice, _integer, _is_number, _number, _positive, _table, _unknown, _within
from .casefile import (  # noqa: F401
    MAX_CASE_BYTES,
    builtin_case_path,
    case_source,
    parse_case_bytes,
    read_case_bytes,
    tomllib,
)
from .materials import (
    REDUCTIONS,
    Isotropic,
    Piezo,
    builtin_materials,
    check_positive_definite,
)

FACES = ("top", "bottom")
ROLES = ("actuator", "sensor")
ELECTRODES = ("element-average", "equipotential")
POLINGS = ("up", "down")

# Node positions and patch edges are compared with this relative tolerance of the beam length: edges written in
# millimetres as decimal fractions of metres carry float rounding of order 1e-16.
_EDGE_RTOL = 1e-9


MAX_ELEMENTS = 1_000_000
MIN_SHEAR_CORRECTION = 0.1  # Timoshenko's factor: 5/6 for a rectangle; 1e-300 gave modes at 1e-146 Hz

# Physical ranges (lo, hi, unit, why) of the dimensions and material constants.  Far outside them the model's
# matrices span more decades than double precision resolves (E = 1e300 or a 1e-9 m core give negative
# stiffness eigenvalues from rounding, so flexural modes at 0 Hz and infinite statics): such a case is refused
# here with its field instead of giving a result that is not physical.  The bounds are wide: the PVDF bimorph
# of the tests has a 1 um core, soft polymers have E ~ 1e6 Pa, diamond 1.2e12 Pa.
RANGES = {
    "length": (1e-3, 100.0, "m", "a beam from a millimetre to 100 m"),
    "width": (1e-5, 10.0, "m", "from 10 um to 10 m"),
    "thickness": (1e-6, 1.0, "m", "a layer from 1 um to 1 m"),
    "modulus": (1e5, 1e13, "Pa", "from soft polymers to above diamond"),
    "density": (10.0, 1e5, "kg/m^3", "from foams to above osmium"),
    "piezo_d": (0.0, 1e-6, "m/V", "the strongest piezoelectrics are near 1e-9"),
    "permittivity": (1.0, 1e6, "relative", "vacuum is 1, relaxors reach 1e5"),
    "coupling_scale": (0.1, 10.0, "", "a measured patch couples within a factor of ten of its data sheet"),
    "tip_mass": (0.0, 1e3, "kg", "up to a tonne on the tip"),
}


@dataclass(frozen=True)
class Patch:
    """A piezoelectric patch bonded on one face, occupying [start, start + length].

    Parameters
    ----------
    name : str
        The patch's name.
    role : str
        ``"actuator"`` or ``"sensor"``.
    face : str
        ``"top"`` (the paper's layer b) or ``"bottom"`` (layer a).
    start : float
        Its first point, from the clamp [m].
    length : float
        Its length [m].
    thickness : float
        Its thickness [m].
    material : Piezo
        Its material (smartbeam.model.materials).
    poling : str, optional
        ``"up"`` (along +z) or ``"down"``.
    electrode : str, optional
        A sensor's electrode: ``"element-average"`` or ``"equipotential"`` (smartbeam.model.assembly).
    coupling_scale : float, optional
        The factor on the patch's beam-reduced e31 and e15 (module docstring).
    """

    name: str
    role: str
    face: str
    start: float
    length: float
    thickness: float
    material: Piezo
    poling: str = "up"
    electrode: str = "element-average"
    coupling_scale: float = 1.0

    @property
    def end(self) -> float:
        """Its last point, start + length [m]."""
        return self.start + self.length


@dataclass(frozen=True)
class Case:
    """A validated case: the beam, its patches, the mesh and the modal model's settings (module docstring).

    Parameters
    ----------
    name : str
        The case's name.
    reduction : str
        The beam reduction of the materials, ``"narrow"``, ``"wide"`` or ``"wide-faces"`` (wide for the
        piezoelectric faces, narrow for the core).
    length : float
        The beam's length [m].
    width : float
        Its width [m].
    core_material : Isotropic or Piezo
        The core's material.
    core_thickness : float
        The core's thickness [m].
    shear_correction : float
        The shear correction factor, in (0, 1].
    patches : tuple of Patch
        The piezoelectric patches.
    elements : int
        The number of equal elements.
    modes : int
        The number of flexural modes kept, r.
    damping : tuple of float
        The modal damping ratios (at least r).
    residual_damping : float, optional
        The damping ratio of the modes beyond r (truth plants).
    boundary : str, optional
        ``"clamped-free"``, the only one supported.
    tip_mass : float, optional
        A point mass on the free tip [kg], >= 0.
    source : str, optional
        Where the case came from (a file name), for messages.
    extra : dict, optional
        Other top-level tables (``[study]``), raw, for the stage that owns them to validate.
    """

    name: str
    reduction: str
    length: float
    width: float
    core_material: Isotropic | Piezo
    core_thickness: float
    shear_correction: float
    patches: tuple
    elements: int
    modes: int
    damping: tuple
    residual_damping: float = 0.005
    boundary: str = "clamped-free"
    tip_mass: float = 0.0
    source: str = "<built-in>"
    extra: dict = field(default_factory=dict, compare=False, repr=False)

    def patch(self, role: str) -> Patch:
        """The single patch with a role.

        Parameters
        ----------
        role : str
            ``"actuator"`` or ``"sensor"``.

        Returns
        -------
        Patch
            The patch.

        Raises
        ------
        CaseError
            If there is not exactly one.
        """
        found = [p for p in self.patches if p.role == role]
        if len(found) != 1:
            raise CaseError("patches", [p.name for p in found],
                            f"this stage needs exactly one patch with role '{role}'")
        return found[0]

    def with_changes(self, **changes) -> "Case":
        """A copy with some fields replaced, validated like a file (for meshes and studies of variants).

        Parameters
        ----------
        **changes
            Field name -> new value.

        Returns
        -------
        Case
            The changed case.
        """
        data = {k: getattr(self, k) for k in self.__dataclass_fields__}
        data.update(changes)
        new = Case(**data)
        _check_geometry(new)
        return new


def load_case(path=None) -> Case:
    """Read and validate a case file.

    Parameters
    ----------
    path : str or path, optional
        A TOML case file (schema in this module's docstring; lengths in m, moduli in Pa, densities in kg/m^3);
        None loads the built-in case (the paper's beam, ``smartbeam/cases/paper.toml``).

    Returns
    -------
    Case
        The validated case.

    Raises
    ------
    CaseError
        The file cannot be read, is not TOML, or a field is missing or out of range (the message names it).
    """
    if path is None:
        data, source = builtin_case_path().read_bytes(), "<built-in paper.toml>"
    else:
        data, source = read_case_bytes(path), str(path)
    return case_from_dict(parse_case_bytes(data, source), source=source)


def case_from_dict(data: dict, source: str = "<dict>") -> Case:
    """Validate a parsed case (the TOML's dictionary) and build the :class:`Case`.

    Parameters
    ----------
    data : dict
        The parsed TOML (not changed).
    source : str, optional
        Where it came from, for the case's ``source``.

    Returns
    -------
    Case
        The validated case.

    Raises
    ------
    CaseError
        The first field that is missing, unknown or out of range.
    """
    data = copy.deepcopy(data)
    known = {"name", "reduction", "beam", "patches", "mesh", "modal", "materials"}
    extra = {k: v for k, v in data.items() if k not in known}
    for k, v in extra.items():
        # Other stages' tables ([study], [[runs]]) are theirs to validate; a bare top-level value is no stage's
        # and most likely a misspelt key of this schema (``reductoin = "wide"`` would silently stay narrow).
        if not (isinstance(v, dict) or (isinstance(v, list) and v and all(isinstance(t, dict) for t in v))):
            raise CaseError(k, v, f"unknown top-level field; known: {', '.join(sorted(known))} "
                            "(other top-level entries must be tables, kept for the stage that owns them)")

    library = builtin_materials()
    user_materials = _table(data, "materials", required=False)
    for mname, mdata in user_materials.items():
        if mname in library:
            # Silently replacing a built-in would change a case that names it without saying so.
            raise CaseError(f"materials.{mname}", mdata, f"'{mname}' is a built-in material; give yours a new name "
                            f"(built-in: {', '.join(sorted(library))})")
        library[mname] = _material(mdata, f"materials.{mname}", mname)

    reduction = _choice(data, "reduction", REDUCTIONS, default="narrow")
    beam = _table(data, "beam")
    length = _positive(beam, "beam.length", RANGES["length"])
    width = _positive(beam, "beam.width", RANGES["width"])
    boundary = _choice(beam, "beam.boundary", ("clamped-free",), default="clamped-free")
    ks = _number(beam, "beam.shear_correction", default=5.0 / 6.0)
    if not MIN_SHEAR_CORRECTION <= ks <= 1.0:
        raise CaseError("beam.shear_correction", ks, f"must lie in [{MIN_SHEAR_CORRECTION:g}, 1] (Timoshenko's "
                        "factor, 5/6 for a rectangle; near 0 the shear stiffness vanishes and every mode falls to "
                        "0 Hz)")
    tip_mass = _number(beam, "beam.tip_mass", default=0.0)
    if tip_mass < 0.0:
        raise CaseError("beam.tip_mass", tip_mass, "must be >= 0")
    _within("beam.tip_mass", tip_mass, RANGES["tip_mass"])
    core = _table(beam, "beam.core")
    core_material = _material_ref(core, "beam.core.material", library)
    core_thickness = _positive(core, "beam.core.thickness", RANGES["thickness"])

    raw_patches = data.get("patches", [])
    if not isinstance(raw_patches, list):
        raise CaseError("patches", raw_patches, "must be an array of tables ([[patches]])")
    patches = []
    for i, pd in enumerate(raw_patches):
        where = f"patches[{i}]"
        if not isinstance(pd, dict):
            raise CaseError(where, pd, "must be a table")
        name = str(pd.get("name", f"patch{i}"))
        role = _choice(pd, f"{where}.role", ROLES)
        face = _choice(pd, f"{where}.face", FACES)
        start = _number(pd, f"{where}.start")
        plen = _positive(pd, f"{where}.length")
        thick = _positive(pd, f"{where}.thickness", RANGES["thickness"])
        mat = _material_ref(pd, f"{where}.material", library)
        if not isinstance(mat, Piezo):
            raise CaseError(f"{where}.material", mat.name, "a patch needs a piezoelectric material (kind = \"piezo\")")
        if mat.d[2, 0] == 0.0:
            # Bending strains the patch along x: without d31 it neither acts nor senses (d33, d15 do not enter).
            raise CaseError(f"{where}.material", mat.name, f"has d31 = 0 (d33 = {mat.d[2, 2]:g}, d15 = "
                            f"{mat.d[0, 4]:g} m/V): a patch on a beam in bending acts and senses through d31; it "
                            "needs d31 != 0")
        poling = _choice(pd, f"{where}.poling", POLINGS, default="up")
        electrode = _choice(pd, f"{where}.electrode", ELECTRODES, default="element-average")
        if role == "actuator" and "electrode" in pd:
            raise CaseError(f"{where}.electrode", pd["electrode"], "applies to sensors only: an actuator's "
                            "electrode is driven at one voltage")
        scale = _number(pd, f"{where}.coupling_scale", default=1.0)
        _within(f"{where}.coupling_scale", scale, RANGES["coupling_scale"])
        if scale < 0:
            raise CaseError(f"{where}.coupling_scale", scale, "must be > 0 (reverse the poling instead)")
        _unknown(pd, where, {"name", "role", "face", "start", "length", "thickness", "material", "poling",
                             "electrode", "coupling_scale"})
        patches.append(Patch(name, role, face, start, plen, thick, mat, poling, electrode, scale))
    names = [p.name for p in patches]
    for n in names:
        if names.count(n) > 1:
            raise CaseError("patches.name", n, "patch names must be unique")

    mesh = _table(data, "mesh")
    elements = _integer(mesh, "mesh.elements", minimum=1)
    if elements > MAX_ELEMENTS:
        raise CaseError("mesh.elements", elements, f"must be <= {MAX_ELEMENTS} (the sparse model of 1e6 elements "
                        "already takes about 3e6 DoFs and seconds; a finer mesh changes no frequency that matters)")
    modal = _table(data, "modal")
    modes = _integer(modal, "modal.modes", minimum=1)
    damping = modal.get("damping")
    if not isinstance(damping, list) or not all(_is_number(z) for z in damping):
        raise CaseError("modal.damping", damping, "must be an array of numbers, one damping ratio per mode")
    if len(damping) < modes:
        raise CaseError("modal.damping", damping, f"needs at least modal.modes = {modes} ratios, got {len(damping)}")
    for j, z in enumerate(damping):
        if not 0.0 <= z < 1.0:
            raise CaseError(f"modal.damping[{j}]", z, "a damping ratio must lie in [0, 1)")
    residual = _number(modal, "modal.residual_damping", default=0.005)
    if not 0.0 <= residual < 1.0:
        raise CaseError("modal.residual_damping", residual, "a damping ratio must lie in [0, 1)")
    _unknown(beam, "beam", {"length", "width", "boundary", "shear_correction", "core", "tip_mass"})
    _unknown(core, "beam.core", {"material", "thickness"})
    _unknown(mesh, "mesh", {"elements"})
    _unknown(modal, "modal", {"modes", "damping", "residual_damping"})

    case = Case(
        name=str(data.get("name", "unnamed case")), reduction=reduction, length=length, width=width,
        core_material=core_material, core_thickness=core_thickness, shear_correction=ks,
        patches=tuple(patches), elements=elements, modes=modes, damping=tuple(float(z) for z in damping),
        residual_damping=residual, boundary=boundary, tip_mass=tip_mass, source=source, extra=extra,
    )
    _check_geometry(case)
    return case


def _check_geometry(case: Case) -> None:
    """Patches inside the beam, on mesh nodes, not overlapping on a face; the mesh fine enough."""
    if case.elements < 1:
        raise CaseError("mesh.elements", case.elements, "must be an integer >= 1")
    h = case.length / case.elements
    tol = _EDGE_RTOL * case.length
    for i, p in enumerate(case.patches):
        where = f"patches[{i}]"
        if p.length < h - tol:
            raise CaseError(f"{where}.length", p.length, f"patch '{p.name}' is shorter than one element of the "
                            f"{case.elements}-element mesh ({h:g} m): it would cover no element")
        if p.start < -tol or p.end > case.length + tol:
            bad, value = ("start", p.start) if p.start < -tol else ("length", p.length)
            raise CaseError(f"{where}.{bad}", value, f"patch '{p.name}' spans [{p.start:g}, {p.end:g}] m, "
                            f"outside the beam [0, {case.length:g}] m")
        for field_name, value, edge_name, edge in (("start", p.start, "start", p.start),
                                                   ("length", p.length, "start + length", p.end)):
            k = round(edge / h)
            if abs(k * h - edge) > tol:
                raise CaseError(f"{where}.{field_name}", value,
                                f"patch '{p.name}' {edge_name} = {edge:g} m is not on a node of the "
                                f"{case.elements}-element mesh (spacing {h:g} m; nearest nodes "
                                f"{math.floor(edge / h) * h:g} and {math.ceil(edge / h) * h:g} m)")
    # Overlaps face by face in start order (n log n: a case of 8000 patches took a minute pair by pair): a patch
    # overlaps an earlier one iff it starts before the largest end so far.
    for face in FACES:
        order = sorted((p.start, i) for i, p in enumerate(case.patches) if p.face == face)
        far = None
        for _, i in order:
            p = case.patches[i]
            if far is not None:
                q = case.patches[far]
                if min(p.end, q.end) - max(p.start, q.start) > tol:
                    a, b = max(i, far), min(i, far)
                    pa, pb = case.patches[a], case.patches[b]
                    raise CaseError(f"patches[{a}].start", pa.start, f"patch '{pa.name}' overlaps patch "
                                    f"'{pb.name}' (patches[{b}]) on the {face} face "
                                    f"([{pa.start:g}, {pa.end:g}] and [{pb.start:g}, {pb.end:g}] m)")
            if far is None or p.end > case.patches[far].end:
                far = i


_ISO_FIELDS = ("E", "nu", "rho")
_PIEZO_REQUIRED = ("c11", "c12", "c13", "c33", "c44", "c66", "d31", "d33", "d15", "epsT11_rel", "epsT33_rel", "rho")
_PIEZO_OPTIONAL = ("c22", "c23", "c55", "d32", "d24", "epsT22_rel")


def _material(mdata, where: str, name: str):
    if not isinstance(mdata, dict):
        raise CaseError(where, mdata, "must be a material name or a table")
    kind = _choice(mdata, f"{where}.kind", ("isotropic", "piezo"))
    if kind == "isotropic":
        _unknown(mdata, where, {"kind", *_ISO_FIELDS})
        vals = {k: _number(mdata, f"{where}.{k}") for k in _ISO_FIELDS}
        if vals["E"] <= 0:
            raise CaseError(f"{where}.E", vals["E"], "must be > 0")
        if vals["rho"] <= 0:
            raise CaseError(f"{where}.rho", vals["rho"], "must be > 0")
        _within(f"{where}.E", vals["E"], RANGES["modulus"])
        _within(f"{where}.rho", vals["rho"], RANGES["density"])
        mat = Isotropic(name, **vals)
    else:
        _unknown(mdata, where, {"kind", *_PIEZO_REQUIRED, *_PIEZO_OPTIONAL})
        vals = {k: _number(mdata, f"{where}.{k}") for k in _PIEZO_REQUIRED}
        vals.update({k: _number(mdata, f"{where}.{k}") for k in _PIEZO_OPTIONAL if k in mdata})
        if vals["rho"] <= 0:
            raise CaseError(f"{where}.rho", vals["rho"], "must be > 0")
        _within(f"{where}.rho", vals["rho"], RANGES["density"])
        for k, v in vals.items():
            rng = ("modulus" if k[0] == "c" else "piezo_d" if k[0] == "d" else "permittivity" if k.startswith("eps")
                   else None)
            # Off-diagonal stiffnesses (c12, c13, c23) may be small or zero; the diagonal ones may not.
            if rng == "modulus" and k in ("c12", "c13", "c23"):
                if abs(v) > RANGES["modulus"][1]:
                    _within(f"{where}.{k}", v, (0.0,) + RANGES["modulus"][1:])
            elif rng is not None:
                _within(f"{where}.{k}", v, RANGES[rng])
        mat = Piezo.from_constants(name, **vals)
    try:
        check_positive_definite(mat)
    except ValueError as exc:
        # A named material is reported by its name, an inline one by its table (its name is the field's).
        raise CaseError(where, name if name != where else mdata, str(exc)) from None
    return mat


def _material_ref(d: dict, key: str, library: dict):
    leaf = key.split(".")[-1]
    if leaf not in d:
        raise CaseError(key, None, "is missing (a material name or an inline table)")
    v = d[leaf]
    if isinstance(v, str):
        if v not in library:
            raise CaseError(key, v, f"unknown material; known: {', '.join(sorted(library))}")
        return library[v]
    return _material(v, key, key)
