"""The ``retargetkit`` command line: the parser and entry point (``main``), one module per command group."""

from retargetkit.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
