"""Case files: every bad field is rejected with a CaseError naming the field and the value; the built-in case
loads; the ``smartbeam modes`` command prints JSON and reports a bad case as one line on stderr, exit status 2."""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

from smartbeam.errors import CaseError
from smartbeam.model.case import builtin_case_path, case_from_dict, load_case
from smartbeam.model.materials import Isotropic, Piezo

BASE = tomllib.loads(builtin_case_path().read_text())

PXE5_TABLE = {"kind": "piezo", "c11": 131.1e9, "c12": 79.84e9, "c13": 84.39e9, "c33": 123.1e9, "c44": 25.64e9,
              "c66": 25.64e9, "d31": -215e-12, "d33": 500e-12, "d15": 515e-12, "epsT11_rel": 1800.0,
              "epsT33_rel": 2100.0, "rho": 7800.0}


def _variant(edit):
    d = copy.deepcopy(BASE)
    edit(d)
    return d


def _set(path, value):
    """An edit that sets d[path[0]][path[1]]... = value (integers index arrays)."""
    def edit(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return edit


def _add_material(name, table, use_at=("beam", "core", "material")):
    def edit(d):
        d.setdefault("materials", {})[name] = table
        _set(use_at, name)(d)
    return edit


# (id, edit, field named in the error, value named in the error)
BAD = [
    ("core thickness zero", _set(("beam", "core", "thickness"), 0.0), "beam.core.thickness", 0.0),
    ("core thickness negative", _set(("beam", "core", "thickness"), -0.002), "beam.core.thickness", -0.002),
    ("patch thickness negative", _set(("patches", 0, "thickness"), -0.001), "patches[0].thickness", -0.001),
    ("patch thickness zero", _set(("patches", 1, "thickness"), 0.0), "patches[1].thickness", 0.0),
    ("beam length zero", _set(("beam", "length"), 0.0), "beam.length", 0.0),
    ("beam width negative", _set(("beam", "width"), -0.015), "beam.width", -0.015),
    ("patch length zero", _set(("patches", 0, "length"), 0.0), "patches[0].length", 0.0),
    ("patch past the tip", _set(("patches", 0, "start"), 0.39), "patches[0].length", 0.03),
    ("patch before the clamp", _set(("patches", 1, "start"), -0.005), "patches[1].start", -0.005),
    ("overlap on one face", lambda d: d["patches"].append(dict(d["patches"][0], name="second", start=0.030)),
     "patches[2].start", 0.03),
    ("unknown core material", _set(("beam", "core", "material"), "steel"), "beam.core.material", "steel"),
    ("unknown patch material", _set(("patches", 0, "material"), "PZT-9"), "patches[0].material", "PZT-9"),
    ("elastic patch material", _set(("patches", 0, "material"), "aluminium"), "patches[0].material", "aluminium"),
    ("fewer damping ratios", _set(("modal", "damping"), [0.0171, 0.0072]), "modal.damping", [0.0171, 0.0072]),
    ("damping ratio negative", _set(("modal", "damping"), [0.0171, -0.0072, 0.0042, 0.0041]),
     "modal.damping[1]", -0.0072),
    ("damping ratio one", _set(("modal", "damping"), [1.0, 0.0072, 0.0042, 0.0041]), "modal.damping[0]", 1.0),
    ("residual damping", _set(("modal", "residual_damping"), 1.5), "modal.residual_damping", 1.5),
    ("isotropic nu 0.6", _add_material("soft", {"kind": "isotropic", "E": 70e9, "nu": 0.6, "rho": 2710.0}),
     "materials.soft", "soft"),
    ("isotropic E negative", _add_material("neg", {"kind": "isotropic", "E": -70e9, "nu": 0.3, "rho": 2710.0}),
     "materials.neg.E", -70e9),
    ("piezo cE indefinite (c12 > c11)", _set(("patches", 0, "material"), dict(PXE5_TABLE, c12=179.84e9)),
     "patches[0].material", dict(PXE5_TABLE, c12=179.84e9)),
    ("piezo coupling above one (d31 x 10)", _set(("patches", 1, "material"), dict(PXE5_TABLE, d31=-2150e-12)),
     "patches[1].material", dict(PXE5_TABLE, d31=-2150e-12)),
    ("patch start off the mesh", _set(("patches", 0, "start"), 0.006), "patches[0].start", 0.006),
    ("patch end off the mesh", _set(("patches", 1, "length"), 0.031), "patches[1].length", 0.031),
    ("mesh too coarse for the patches", _set(("mesh", "elements"), 40), "patches[0].start", 0.005),
    ("elements not an integer", _set(("mesh", "elements"), 160.0), "mesh.elements", 160.0),
    ("elements zero", _set(("mesh", "elements"), 0), "mesh.elements", 0),
    ("elements beyond 1e6", _set(("mesh", "elements"), 100_000_000), "mesh.elements", 100_000_000),
    ("modes zero", _set(("modal", "modes"), 0), "modal.modes", 0),
    ("shear correction above one", _set(("beam", "shear_correction"), 1.2), "beam.shear_correction", 1.2),
    ("role", _set(("patches", 0, "role"), "driver"), "patches[0].role", "driver"),
    ("face", _set(("patches", 0, "face"), "left"), "patches[0].face", "left"),
    ("poling", _set(("patches", 1, "poling"), "sideways"), "patches[1].poling", "sideways"),
    ("electrode", _set(("patches", 1, "electrode"), "floating"), "patches[1].electrode", "floating"),
    ("electrode on an actuator", _set(("patches", 0, "electrode"), "equipotential"),
     "patches[0].electrode", "equipotential"),
    ("reduction", _set(("reduction",), "medium"), "reduction", "medium"),
    ("boundary", _set(("beam", "boundary"), "pinned-pinned"), "beam.boundary", "pinned-pinned"),
    ("material kind", _add_material("x", {"kind": "ceramic", "E": 1e9, "nu": 0.3, "rho": 1e3}),
     "materials.x.kind", "ceramic"),
    ("unknown field in beam", _set(("beam", "lenght"), 0.4), "beam.lenght", 0.4),
    ("unknown field in core", _set(("beam", "core", "density"), 2710.0), "beam.core.density", 2710.0),
    ("unknown field in a patch", _set(("patches", 0, "colour"), "red"), "patches[0].colour", "red"),
    ("unknown field in mesh", _set(("mesh", "grading"), 1.1), "mesh.grading", 1.1),
    ("unknown field in modal", _set(("modal", "modes_kept"), 4), "modal.modes_kept", 4),
    ("unknown field in a material", _add_material("al2", {"kind": "isotropic", "E": 70e9, "nu": 0.3,
                                                           "rho": 2710.0, "G": 26e9}), "materials.al2.G", 26e9),
    ("misspelt top-level key", _set(("reductoin",), "wide"), "reductoin", "wide"),
    ("length not a number", _set(("beam", "length"), "400 mm"), "beam.length", "400 mm"),
    ("length a boolean", _set(("beam", "length"), True), "beam.length", True),
    ("damping not numbers", _set(("modal", "damping"), ["a", "b", "c", "d"]), "modal.damping",
     ["a", "b", "c", "d"]),
    ("duplicate patch names", _set(("patches", 1, "name"), "actuator"), "patches.name", "actuator"),
    ("missing mesh", lambda d: d.pop("mesh"), "mesh", None),
    ("missing core thickness", lambda d: d["beam"]["core"].pop("thickness"), "beam.core.thickness", None),
]


@pytest.mark.parametrize("edit, field, value", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_field_is_rejected_naming_field_and_value(edit, field, value):
    with pytest.raises(CaseError) as info:
        case_from_dict(_variant(edit))
    err = info.value
    assert err.field == field
    assert err.value == value
    msg = str(err)
    assert f"'{field}'" in msg and repr(value) in msg


def test_overlap_message_names_both_patches():
    d = _variant(lambda d: d["patches"].append(dict(d["patches"][0], name="second", start=0.030)))
    with pytest.raises(CaseError, match=r"'second' overlaps patch 'actuator' \(patches\[0\]\) on the top face"):
        case_from_dict(d)


def test_patches_on_opposite_faces_or_abutting_are_accepted():
    # The paper's pair overlaps in x on opposite faces; two patches touching end to end on one face share a node.
    d = _variant(lambda d: d["patches"].append(dict(d["patches"][0], name="next", start=0.035)))
    case = case_from_dict(d)
    assert [p.name for p in case.patches] == ["actuator", "sensor", "next"]


def test_other_stages_tables_are_kept():
    d = _variant(_set(("study",), {"controller": "CGVF", "gain": 0.4}))
    case = case_from_dict(d)
    # the built-in case's [rig] table (discrete.rig validates it) is kept beside the replaced [study]
    assert case.extra["study"] == {"controller": "CGVF", "gain": 0.4} and set(case.extra) == {"study", "rig"}


def test_builtin_case_loads_with_the_papers_data():
    case = load_case()
    assert case.length == 0.400 and case.width == 0.015 and case.core_thickness == 0.002
    assert case.elements == 160 and case.modes == 4
    assert case.damping == (0.0171, 0.0072, 0.0042, 0.0041)
    assert case.shear_correction == pytest.approx(5.0 / 6.0, rel=1e-15)
    assert case.reduction == "narrow"
    assert isinstance(case.core_material, Isotropic)
    act, sens = case.patch("actuator"), case.patch("sensor")
    assert (act.face, sens.face) == ("top", "bottom")
    assert act.start == sens.start == 0.005 and act.end == pytest.approx(0.035, abs=1e-15)
    assert isinstance(act.material, Piezo) and act.material.name == "PXE-5"
    assert sens.electrode == "element-average"
    # The same file by its path is the same case (cases compare by value; only the recorded source differs).
    from_path = load_case(builtin_case_path())
    assert from_path.source == str(builtin_case_path())
    assert from_path.with_changes(source=case.source) == case


def test_missing_and_non_toml_files(tmp_path):
    with pytest.raises(CaseError) as info:
        load_case(tmp_path / "absent.toml")
    assert info.value.field == "<file>" and "absent.toml" in str(info.value)
    bad = tmp_path / "bad.toml"
    bad.write_text("this is [not TOML\n")
    with pytest.raises(CaseError) as info:
        load_case(bad)
    assert info.value.field == "<file>" and str(bad) in str(info.value) and "not valid TOML" in str(info.value)


def test_with_changes_revalidates_geometry():
    case = load_case()
    with pytest.raises(CaseError) as info:
        case.with_changes(elements=40)  # 10 mm elements: the 5 mm patch start is not a node
    assert info.value.field == "patches[0].start" and info.value.value == 0.005
    assert case.with_changes(elements=320).elements == 320


# ---------------------------------------------------------------------------------------------------- the CLI

def _smartbeam():
    """The installed console script (next to this interpreter, or on PATH)."""
    here = Path(sys.executable).with_name("smartbeam")
    exe = str(here) if here.exists() else shutil.which("smartbeam")
    assert exe, "the smartbeam console script is not installed (bash tools/setup.sh)"
    return exe


def _run(*args, cwd=None):
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    return subprocess.run([_smartbeam(), *args], capture_output=True, text=True, timeout=120, cwd=cwd, env=env)


def test_cli_modes_json(tmp_path):
    res = _run("modes", "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    rep = json.loads(res.stdout)  # one JSON object and nothing else on stdout
    assert isinstance(rep, dict)
    f = rep["frequencies_hz"]
    assert len(f) == 4 and all(a < b for a, b in zip(f, f[1:])) and f[0] > 0
    assert rep["elements"] == 160


def test_cli_modes_electrode_override(tmp_path):
    """--electrode swaps the sensor's electrode model: the equipotential electrode is a single rank-one
    condensation, softer than one per element, so no frequency rises (and they differ: the option acts)."""
    runs = {}
    for el in ("element-average", "equipotential"):
        res = _run("modes", "--json", "--electrode", el, cwd=tmp_path)
        assert res.returncode == 0, res.stderr
        rep = json.loads(res.stdout)
        assert rep["sensor_electrode"] == [el]
        runs[el] = rep["frequencies_hz"]
    # 1e-12 relative: the two solves share everything but the condensation; equal frequencies may differ by
    # eigensolver rounding only.
    assert all(e <= a * (1 + 1e-12) for e, a in zip(runs["equipotential"], runs["element-average"]))
    assert runs["equipotential"] != runs["element-average"]


def test_cli_bad_case_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(builtin_case_path().read_text().replace("thickness = 0.002", "thickness = -0.002"))
    res = _run("modes", "--case", str(bad), cwd=tmp_path)
    assert res.returncode == 2
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "beam.core.thickness" in lines[0] and "-0.002" in lines[0]


def test_cli_case_without_sensor_exits_2(tmp_path):
    # A bare beam is a valid case for the FE model but not for the modal model (no actuator, no sensor).
    text = builtin_case_path().read_text()
    bare = tmp_path / "bare.toml"
    bare.write_text(text[:text.index("[[patches]]")] + text[text.index("[mesh]"):])
    res = _run("modes", "--case", str(bare), cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "actuator" in lines[0]
