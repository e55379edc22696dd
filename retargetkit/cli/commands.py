"""The pipeline commands' parsers: ``batch``, ``teleop``, ``run`` and ``eval`` (their code in
:mod:`retargetkit.cli.run` and :mod:`retargetkit.cli.teleop`), and ``report`` (parser and code in
:mod:`retargetkit.cli.report`)."""

from __future__ import annotations

import argparse

from retargetkit.cli.report import add_parser as add_report_parser
from retargetkit.cli.report import cmd_report
from retargetkit.cli.run import cmd_batch, cmd_eval, cmd_run
from retargetkit.cli.teleop import cmd_teleop
from retargetkit.formats.exports import EXPORTS

__all__ = ["add_core_commands", "cmd_batch", "cmd_eval", "cmd_report", "cmd_run", "cmd_teleop"]


def add_core_commands(sub: "argparse._SubParsersAction") -> None:
    """Add the pipeline commands to the CLI."""
    p = sub.add_parser("batch", help="retarget a folder of clips: resumable, in parallel (processes or Ray), "
                                     "with a manifest and dataset exports (docs/batch.md)")
    p.add_argument("pipeline", help="pipeline YAML; its source.path is replaced per clip, its sinks by one run folder per clip")
    p.add_argument("--inputs", required=True, metavar="DIR_OR_GLOB", help="a folder (searched recursively) or a glob")
    p.add_argument("--out", required=True, metavar="DIR", help="DIR/<clip stem>/<retargeter>/, DIR/manifest.jsonl")
    p.add_argument("--workers", type=int, default=1, help="worker processes (or Ray actors), one thread each")
    p.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="run on Ray: the cluster at ADDRESS; without one, the cluster RAY_ADDRESS names, else a "
                        "local Ray of its own (pip install 'retargetkit[ray]')")
    p.add_argument("--export", action="append", metavar="NAME",
                   help=f"also write a dataset export under DIR/export/, repeatable: {', '.join(sorted(EXPORTS))} "
                        "or one a plugin registers (retargetkit plugins; layouts: docs/batch.md)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key of the pipeline")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="progress bar even when not on a terminal")
    p.set_defaults(func=cmd_batch)
    p = sub.add_parser("teleop", help="run a pipeline live: source -> retargeters -> safety -> sinks at the command rate")
    p.add_argument("pipeline")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key of the pipeline")
    p.add_argument("--rate", type=float, help="command rate in Hz (default: teleop.rate or 25)")
    p.add_argument("--duration", type=float, help="stop after this many seconds (default: until Ctrl-C)")
    p.add_argument("--record", help="recording file (default recordings/teleop-<time>.jsonl)")
    p.add_argument("--no-record", action="store_true", help="do not record")
    p.add_argument("--quiet", action="store_true", help="no live stats line")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_teleop)
    p = sub.add_parser("run", help="run a pipeline file offline (source -> retargeters -> sinks)")
    p.add_argument("pipeline", help="pipeline YAML, e.g. examples/quickstart.yaml")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a key, e.g. --set source.path=clip.bvh --set retargeters[0].iterations=4")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="progress bar even when not on a terminal")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("eval", help="compare retargeters on held-out human clips (end-effector, cycle, limits, jerk)")
    p.add_argument("config", help="evaluation YAML, e.g. examples/gan/eval.yaml (docs/evaluation.md)")
    p.add_argument("--human-dir", metavar="DIR", help="evaluate every *.bvh of DIR instead of the file's clip set")
    p.add_argument("--clips", type=int, metavar="N", help="only N clips, spread evenly over the sorted names")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a key, e.g. --set retargeters[0].checkpoint=runs/gan/x/best.safetensors")
    p.add_argument("--json", action="store_true", help="print the full result as JSON on stdout (instead of the table)")
    p.add_argument("--out", metavar="FILE", help="also write the JSON result to FILE")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--progress", action="store_true", help="progress line even when not on a terminal")
    p.set_defaults(func=cmd_eval)
    add_report_parser(sub)
