"""The ``retargetkit`` command line: the parser and the entry point.

Commands live by group: :mod:`retargetkit.cli.inspect` (plugins, robots, info, fk, profile),
:mod:`retargetkit.cli.robot` (robot fk/init/check), :mod:`retargetkit.cli.commands` (run, batch,
eval, teleop, report; their code in :mod:`retargetkit.cli.run`, :mod:`retargetkit.cli.teleop` and
:mod:`retargetkit.cli.report`); plugins add theirs through the ``retargetkit_register_commands`` hook.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

from retargetkit import __version__
from retargetkit.errors import RetargetkitError


def _add_plugin_commands(sub: "argparse._SubParsersAction") -> None:
    from retargetkit.plugins import get_plugin_manager

    pm = get_plugin_manager()  # strict mode: a plugin that fails to load is a (one-line) error
    for impl in pm.hook.retargetkit_register_commands.get_hookimpls():
        try:
            impl.function(subparsers=sub)
        except Exception as e:  # a broken plugin command must not break the CLI (or other plugins' commands)
            if os.environ.get("RETARGETKIT_STRICT_PLUGINS") == "1":
                raise RetargetkitError(f"plugin {impl.plugin_name!r} failed to add commands: {type(e).__name__}: {e}") from e
            print(f"warning: plugin {impl.plugin_name!r} failed to add commands: {type(e).__name__}: {e}", file=sys.stderr)


def build_parser() -> argparse.ArgumentParser:
    from retargetkit.cli.commands import add_core_commands
    from retargetkit.cli.inspect import add_inspect_commands
    from retargetkit.cli.robot import add_robot_commands

    parser = argparse.ArgumentParser(prog="retargetkit", description="Human motion capture to humanoid-robot motion.")
    parser.add_argument("--version", action="version", version=f"retargetkit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_inspect_commands(sub)
    add_robot_commands(sub)
    add_core_commands(sub)
    _add_plugin_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: returns the exit code; user errors print one line."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        return int(args.func(args) or 0)
    except RetargetkitError as e:
        message = " ".join(str(e).split("\n"))  # always exactly one line
        print(f"error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
