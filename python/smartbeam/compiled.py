"""The compiled firmware module (smartbeam._firmware, built by tools/setup.sh) for the Python stages that use
its loops as fast simulators, or None when it is not built (they then run their numpy loops).

An extension module, not a Python stage: it sits below every layer (it depends on no Python module), so it is
reached through this bottom module rather than through the package, whose __init__ re-exports the top layers.
"""

from __future__ import annotations

import importlib


def firmware():
    """smartbeam._firmware, or None if it is not importable."""
    try:
        return importlib.import_module("smartbeam._firmware")
    except ImportError:
        return None
