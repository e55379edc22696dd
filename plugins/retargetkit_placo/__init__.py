"""The ``placo`` retargeter: per-frame IK with placo's KinematicsSolver on a URDF exported from the MJCF.

Registered as retargeter ``placo``. Same configuration keys as ``mink``
(:mod:`retargetkit.ik.config`), except ``solver`` (placo has one QP solver).
"""

from __future__ import annotations

from typing import Any, Mapping

from retargetkit.context import BuildContext
from retargetkit.hookspecs import hookimpl


def build_placo_retargeter(config: Mapping[str, Any] | None, context: BuildContext):
    """Factory: validate ``config`` (key paths under ``context.key``) and build the retargeter."""
    from retargetkit.ik.config import build_with_key, parse_ik_config, require_context

    cfg = parse_ik_config(config, context)
    robot, human = require_context(context, "placo")
    from .retargeter import PlacoRetargeter

    return build_with_key(lambda: PlacoRetargeter(robot, human, cfg, fps=context.fps), context)


@hookimpl
def retargetkit_register_retargeters(register):
    register("placo", build_placo_retargeter,
             description="IK with placo's KinematicsSolver on a URDF exported from the MJCF (same tasks and limits as mink)")
