"""The ``olearm`` command line: :func:`main` (:mod:`olearm.cli.app`) dispatches to one module
per command."""

from __future__ import annotations

from olearm.cli.app import main

__all__ = ["main"]
