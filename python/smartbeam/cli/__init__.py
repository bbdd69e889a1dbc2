"""The ``smartbeam`` command: argument parsing and dispatch (:mod:`smartbeam.cli.app`)."""

from .app import main

__all__ = ["main"]
