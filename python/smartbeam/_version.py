"""The package version (one place: pyproject.toml reads the same number in its tests)."""

__version__ = "0.4.0"
