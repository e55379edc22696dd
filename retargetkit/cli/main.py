"""The ``retargetkit`` command line: the parser and the entry point.

Commands live by group: :mod:`retargetkit.cli.inspect` (plugins, robots, info, fk, profile),
:mod:`retargetkit.cli.robot` (robot fk/init/check), :mod:`retargetkit.cli.commands` (run, batch,
eval, teleop, report; their code in :mod:`retargetkit.cli.run`, :mod:`retargetkit.cli.teleop` and
:mod:`retargetkit.cli.report`); plugins add theirs through the ``retargetkit_register_commands`` hook.

Global flags (before or after the command): ``-v``/``-vv`` (info, debug on the terminal), ``-q``
(errors only, and the command's own ``--quiet``), ``--log FILE``. Logging is set up once, here
(:mod:`retargetkit.cli.logs`): ``run`` and ``teleop`` log to ``<output folder>/retargetkit.log``.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from typing import Sequence

from retargetkit import __version__
from retargetkit.cli import logs
from retargetkit.errors import RetargetkitError

log = logging.getLogger("retargetkit.cli")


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


def _add_log_flags(parser: argparse.ArgumentParser, top: bool) -> None:
    """``-v``, ``-q`` and ``--log``; on a command (not ``top``) they leave the values given before it alone."""
    keep = {} if top else {"default": argparse.SUPPRESS}
    parser.add_argument("-v", "--verbose", action="count", help="more on the terminal: -v info, -vv debug",
                        **({"default": 0} if top else keep))
    parser.add_argument("-q", dest="log_quiet", action="store_true",
                        help="only errors on the terminal (and no progress or status lines)", **keep)
    parser.add_argument("--log", dest="log_file", metavar="FILE",
                        help=f"log file (default for run and teleop: <output folder>/{logs.LOG_NAME})", **keep)


def _with_log_flags(sub: "argparse._SubParsersAction") -> None:
    """The global flags on every command and sub-command, so that they may also follow it."""
    for p in {id(p): p for p in sub.choices.values()}.values():
        _add_log_flags(p, top=False)
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                _with_log_flags(action)


def build_parser() -> argparse.ArgumentParser:
    from retargetkit.cli.commands import add_core_commands
    from retargetkit.cli.inspect import add_inspect_commands
    from retargetkit.cli.robot import add_robot_commands

    parser = argparse.ArgumentParser(prog="retargetkit", description="Human motion capture to humanoid-robot motion.")
    parser.add_argument("--version", action="version", version=f"retargetkit {__version__}")
    _add_log_flags(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_inspect_commands(sub)
    add_robot_commands(sub)
    add_core_commands(sub)
    _add_plugin_commands(sub)
    _with_log_flags(sub)
    return parser


def _default_log_file(args: argparse.Namespace) -> str | None:
    """``--log``, else ``run``'s output folder's ``retargetkit.log`` (``teleop`` picks its own, once it knows
    its recording)."""
    if args.log_file:
        return args.log_file
    if args.command == "run":
        from retargetkit.cli.common import output_folder
        from retargetkit.pipeline import load_pipeline

        folder = output_folder(load_pipeline(args.pipeline, args.set or []))
        return str(folder / logs.LOG_NAME) if folder is not None else None
    return None


def _run(argv: list[str], session: logs.LogSession) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        session.set_levels(args.verbose or 0, args.log_quiet)
        if args.log_quiet and hasattr(args, "quiet"):
            args.quiet = True
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        log_file = _default_log_file(args)
        if log_file:
            session.use_file(log_file)
        return int(args.func(args) or 0)
    except RetargetkitError as e:
        message = " ".join(str(e).split("\n"))  # always exactly one line
        log.error("%s", message, extra=logs.TERMINAL_OFF)
        print(f"error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as e:  # a bug: one line here, the traceback in the log
        where = session.crashed(e)
        message = " ".join(str(e).split("\n"))
        print(f"error: unexpected {type(e).__name__}: {message} (traceback in {where})", file=sys.stderr)
        return 1


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: returns the exit code; user errors print one line, tracebacks go to the log file."""
    args = list(sys.argv[1:] if argv is None else argv)
    session = logs.start(command=" ".join(args))
    try:
        return _run(args, session)
    finally:
        logs.stop()
