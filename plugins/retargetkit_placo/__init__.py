"""The ``placo`` retargeter: per-frame IK with placo's KinematicsSolver on a URDF exported from the MJCF.

Registered as retargeter ``placo``. Same configuration keys as ``mink``
(:mod:`retargetkit.retargeting.ik.config`), except ``solver`` (placo has one QP solver).
"""

from __future__ import annotations

from retargetkit.context import BuildContext
from retargetkit.hookspecs import hookimpl
from retargetkit.retargeting.ik.config import IKConfig


def build_placo_retargeter(cfg: IKConfig, context: BuildContext):
    """Factory: the retargeter from its checked config."""
    from retargetkit.retargeting.ik.config import build_with_key, require_context

    robot, human = require_context(context, "placo")
    from .retargeter import PlacoRetargeter

    return build_with_key(lambda: PlacoRetargeter(robot, human, cfg, fps=context.fps), context)


@hookimpl
def retargetkit_register_retargeters(register):
    register("placo", build_placo_retargeter, config=IKConfig,
             description="IK with placo's KinematicsSolver on a URDF exported from the MJCF (same tasks and limits as mink)")
