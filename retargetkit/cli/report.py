"""The ``report`` command: ``retargetkit report RUN_DIR [--out REPORT_DIR]`` (the report itself is
:mod:`retargetkit.evaluation.report`)."""

from __future__ import annotations

import argparse


def cmd_report(args: argparse.Namespace) -> int:
    from retargetkit.evaluation.report.document import write_report

    path = write_report(args.run_dir, args.out)
    print(f"wrote {path} and {path.with_name('report.md')}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="HTML and markdown report of a run's outputs (tables, plots, contact sheets)")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a files sink's output folder, e.g. out/quickstart")
    p.add_argument("--out", metavar="REPORT_DIR", help="where to write index.html and report.md (default RUN_DIR/report)")
    p.set_defaults(func=cmd_report)
