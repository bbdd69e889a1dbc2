"""numpydoc on the public surface (issue 19, item 5): numpydoc's own validator over every public function,
class, method and property of the modules converted so far, and no error of the codes that matter.

CONVERTED grows module by module until it is the whole package (a module joins it once its docstrings pass)."""

from __future__ import annotations

import importlib
import inspect

import pytest
from numpydoc.validate import validate


# The codes that matter, and why (numpydoc.validate.ERROR_MSGS has the texts):
CODES = {
    "GL08": "no docstring at all",
    # the summary: present, a sentence, on one line (what a listing, a tooltip and the API page show)
    "SS01": "no summary",
    "SS02": "summary does not start with a capital",
    "SS03": "summary does not end with a period",
    "SS04": "summary has leading whitespace",
    "SS06": "summary longer than one line",
    # parameters: every argument documented, nothing documented that is not an argument, in the signature's
    # order, each with a type and a description, the 'name : type' form
    "PR01": "an argument not documented",
    "PR02": "a documented argument that does not exist",
    "PR03": "arguments out of the signature's order",
    "PR04": "an argument without a type",
    "PR06": "a type written in words numpydoc reserves ('integer', 'boolean', 'string')",
    "PR07": "an argument without a description",
    "PR10": "'name:type' without the space before the colon",
    # returns: a function that returns something says what, as a type then a description
    "RT01": "no Returns section where the function returns something",
    "RT02": "the Returns line is not the type (or 'name : type')",
    "RT03": "a returned value without a description",
}
# Left out on purpose: SS05 (third-person verbs: most summaries here are noun phrases, "The truth plant ..."),
# PR08/PR09 (a description starting with a capital and ending with a period: many start with a symbol, ``x0``,
# or a unit), RT04/RT05 (the same for Returns), ES01/SA01/EX01 (an extended summary, See Also and Examples on
# every object: wanted where they help, not as a count), GL01/GL02/GL03 (blank-line layout).

# The modules whose docstrings are numpydoc (grows to the whole package).
CONVERTED = [
    "smartbeam.errors", "smartbeam.ids", "smartbeam.blas", "smartbeam.fileio", "smartbeam.folders", "smartbeam.interop", "smartbeam.api",
    "smartbeam.model.case", "smartbeam.model.casefile", "smartbeam.model.materials", "smartbeam.model.element", "smartbeam.model.assembly",
    "smartbeam.model.modal", "smartbeam.model.statics", "smartbeam.model.statespace", "smartbeam.model.build",
    "smartbeam.progress", "smartbeam.provenance",
    "smartbeam.discrete.contract", "smartbeam.discrete.plants", "smartbeam.discrete.riccati",
    "smartbeam.discrete.estimators", "smartbeam.discrete.paper", "smartbeam.discrete.robust",
    "smartbeam.control.studyconfig", "smartbeam.control.designs", "smartbeam.control.closedloop",
    "smartbeam.control.simulate", "smartbeam.control.metrics", "smartbeam.control.lti", "smartbeam.control.noise",
    "smartbeam.analysis.loops", "smartbeam.analysis.stability", "smartbeam.analysis.margins", "smartbeam.pipeline",
]


def _public_objects(modname: str) -> list[str]:
    """Qualified names of the public functions and classes defined in ``modname`` and of the public methods and
    properties defined in those classes (not the ones dataclasses generate, not inherited ones)."""
    mod = importlib.import_module(modname)
    names = []
    for name, obj in vars(mod).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != modname:
            continue
        if inspect.isfunction(obj):
            names.append(f"{modname}.{name}")
        elif inspect.isclass(obj):
            names.append(f"{modname}.{name}")
            for attr, value in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(value, (staticmethod, classmethod)):
                    value = value.__func__
                if inspect.isfunction(value) or isinstance(value, property):
                    names.append(f"{modname}.{name}.{attr}")
    return names


@pytest.mark.parametrize("modname", CONVERTED)
def test_numpydoc_sections_that_matter(modname):
    objs = _public_objects(modname)
    assert objs, f"{modname} has no public objects: it does not belong in CONVERTED"
    errors = []
    for qual in objs:
        for code, msg in validate(qual)["errors"]:
            if code in CODES:
                errors.append(f"{qual}: {code} {msg}")
    assert not errors, f"{len(errors)} numpydoc errors:\n" + "\n".join(errors)

