"""The case fields `smartbeam identify` fits (issue 13): `patches[].coupling_scale` and `beam.tip_mass`, validated
like the others, changing nothing at their defaults, and doing what their physics says."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from smartbeam.model.build import build
from smartbeam.model.case import (
    CaseError,
    builtin_case_path,
    case_from_dict,
    load_case,
    parse_case_bytes,
)
from smartbeam.model.statics import fe_statics


def _raw():
    return parse_case_bytes(builtin_case_path().read_bytes(), "paper.toml")


def test_defaults_change_nothing():
    d = _raw()
    d["beam"]["tip_mass"] = 0.0
    for p in d["patches"]:
        p["coupling_scale"] = 1.0
    a, b = build(None), build(case_from_dict(d))
    np.testing.assert_array_equal(a.modal.omega, b.modal.omega)
    np.testing.assert_array_equal(a.modal.b_act, b.modal.b_act)
    np.testing.assert_array_equal(a.modal.c_sens, b.modal.c_sens)


@pytest.mark.parametrize("where, value, match", [
    ("coupling_scale", 0.0, r"patches\[0\].coupling_scale' = 0.0: must lie in \[0.1, 10\]"),
    ("coupling_scale", -1.0, r"patches\[0\].coupling_scale' = -1.0: must be > 0"),
    ("coupling_scale", 20.0, r"patches\[0\].coupling_scale' = 20.0: must lie in"),
    ("coupling_scale", "big", r"patches\[0\].coupling_scale' = 'big': must be a finite number"),
    ("tip_mass", -0.001, r"'beam.tip_mass' = -0.001: must be >= 0"),
    ("tip_mass", float("nan"), r"'beam.tip_mass' = nan: must be a finite number"),
])
def test_bad_values_are_refused_with_their_field(where, value, match):
    d = _raw()
    (d["patches"][0] if where == "coupling_scale" else d["beam"])[where] = value
    with pytest.raises(CaseError, match=match):
        case_from_dict(d)


def test_tip_mass_lowers_the_first_frequency_as_rayleigh_says():
    """A point mass m on the tip adds m t_1^2 to mode 1's unit modal mass (t_1 its tip participation): to first
    order f_1(m) = f_1(0) / sqrt(1 + m t_1^2).  m = 0.1 g gives m t_1^2 = 0.013; the second-order term (the mode
    shape's change) is below 1e-4 of f_1."""
    c = load_case()
    b0 = build(c)
    m = 1e-4
    b1 = build(c.with_changes(tip_mass=m))
    expect = b0.modal.frequencies_hz[0] / np.sqrt(1 + m * b0.modal.t_tip[0] ** 2)
    assert abs(b1.modal.frequencies_hz[0] / expect - 1) < 1e-4
    assert b1.modal.frequencies_hz[0] < b0.modal.frequencies_hz[0] * 0.995  # the effect is there at all


def test_coupling_scale_scales_the_actuators_static_authority():
    """Scaling the actuator's e31 and e15 by s scales its coupling vector g by s: the static tip deflection per
    volt by s, but for the patch's own bending stiffening (e31^2/eps33, of order its k31^2 ~ 0.1 over a layer
    that carries a few % of the bending stiffness): within 0.5 %."""
    c = load_case()
    s = 1.1
    scaled = c.with_changes(patches=tuple(replace(p, coupling_scale=s) if p.role == "actuator" else p
                                          for p in c.patches))
    r = fe_statics(build(scaled).fe).tip_per_volt / fe_statics(build(c).fe).tip_per_volt
    assert abs(r / s - 1) < 0.005 and r != s
