"""What the command modules share: JSON output, command groups and a pipeline's output folder."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2, sort_keys=False)
    sys.stdout.write("\n")


def command_group(sub: "argparse._SubParsersAction", name: str, help: str, dest: str,
                  metavar: str) -> "argparse._SubParsersAction":
    """A command with sub-commands (``retargetkit robot fk``); alone it prints its help and exits 2."""
    p = sub.add_parser(name, help=help)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
    return p.add_subparsers(dest=dest, metavar=metavar)


def output_folder(spec: Any) -> Path | None:
    """A pipeline's output folder: the ``dir`` of its first sink that has one (None without)."""
    for sink in (spec.raw.get("sinks") or []) if isinstance(spec.raw, dict) else []:
        folder = sink.get("dir") if isinstance(sink, dict) else None
        if isinstance(folder, str) and folder:
            return Path(folder).expanduser()
    return None
