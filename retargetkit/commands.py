"""Core sub-commands beyond inspection (pipeline runner and friends)."""

from __future__ import annotations

import argparse


def add_core_commands(sub: "argparse._SubParsersAction") -> None:
    """Add the pipeline commands to the CLI."""
