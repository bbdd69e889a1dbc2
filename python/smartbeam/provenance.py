"""What made an output: the one input hash, and the stamp every JSON output starts with.

The input hash is ``sha256:`` of a tag naming what the inputs feed, the case file's bytes (length-prefixed)
and a configuration in canonical JSON (sorted keys, no spaces, ASCII).  Two outputs of the same tag have the
same hash exactly when their numbers were computed from the same inputs: the header sets
(``smartbeam-codegen-inputs-v1``, the discretisation options), the study's report (``smartbeam-study-inputs-v1``,
the effective [study] configuration), and every JSON output that names the case it was computed from.
"""

from __future__ import annotations

import hashlib
import json

from ._version import __version__

GENERATOR = "smartbeam"


def input_hash(tag: str, case_data: bytes, section: str, config: dict) -> str:
    """The input hash of a tag, a case file's bytes and a configuration (module docstring).

    Parameters
    ----------
    tag : str
        What the inputs feed (``"smartbeam-codegen-inputs-v1"``), ASCII.
    case_data : bytes
        The case file's bytes.
    section : str
        The configuration's name, ASCII.
    config : dict
        The configuration, JSON-serialisable.

    Returns
    -------
    str
        ``"sha256:<hex>"``.
    """
    h = hashlib.sha256()
    h.update(tag.encode("ascii") + b"\0case\0")
    h.update(len(case_data).to_bytes(8, "little"))
    h.update(case_data)
    h.update(b"\0" + section.encode("ascii") + b"\0")
    h.update(json.dumps(config, sort_keys=True, separators=(",", ":")).encode("ascii"))
    return "sha256:" + h.hexdigest()


def stamp(schema_version: int, input_hash_value: str | None) -> dict:
    """The keys every JSON output of smartbeam starts with.

    Parameters
    ----------
    schema_version : int
        The output's schema version.
    input_hash_value : str or None
        The input hash of what it was computed from (:func:`input_hash`).

    Returns
    -------
    dict
        ``schema_version``, ``generator``, ``generator_version``, ``input_hash``.
    """
    return {"schema_version": int(schema_version), "generator": GENERATOR, "generator_version": __version__,
            "input_hash": input_hash_value}
