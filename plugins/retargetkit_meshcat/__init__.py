"""meshcat viewer and HTML report: ``retargetkit compare`` and ``retargetkit report``.

``compare PIPELINE.yaml`` runs a pipeline's retargeters on its source and
shows the human and one robot per retargeter side by side in meshcat (live,
served on 127.0.0.1 only, or ``--static FILE.html``); ``report RUN_DIR``
turns a run's output folder into an HTML and markdown report with tables and
plots. See docs/viewer.md.
"""

from retargetkit.hookspecs import hookimpl


@hookimpl
def retargetkit_register_commands(subparsers):
    from . import compare, report

    compare.add_parser(subparsers)
    report.add_parser(subparsers)
