"""meshcat viewer: ``retargetkit compare``.

``compare PIPELINE.yaml`` runs a pipeline's retargeters on its source and
shows the human and one robot per retargeter side by side in meshcat (live,
served on 127.0.0.1 only, or ``--static FILE.html``). See docs/viewer.md.
The HTML and markdown report of a run folder (``retargetkit report``) uses no
meshcat and is the core's (:mod:`retargetkit.evaluation.report`).
"""

from retargetkit.hookspecs import hookimpl


@hookimpl
def retargetkit_register_commands(subparsers):
    from . import compare

    compare.add_parser(subparsers)
