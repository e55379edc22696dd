"""The ``mink`` retargeter: per-frame differential IK on the robot's MJCF model (mink + MuJoCo).

Registered as retargeter ``mink``. Its configuration is documented in
:mod:`retargetkit.ik.config` (shared with placo); the solver in :mod:`retargetkit_mink.retargeter`.
"""

from __future__ import annotations

from typing import Any, Mapping

from retargetkit.context import BuildContext
from retargetkit.hookspecs import hookimpl


def build_mink_retargeter(config: Mapping[str, Any] | None, context: BuildContext):
    """Factory: validate ``config`` (key paths under ``context.key``) and build the retargeter."""
    from retargetkit.ik.config import build_with_key, parse_ik_config, require_context
    from .retargeter import available_solvers

    cfg = parse_ik_config(config, context, extra_keys=("solver",), solvers=available_solvers())
    robot, human = require_context(context, "mink")
    from .retargeter import MinkRetargeter

    return build_with_key(lambda: MinkRetargeter(robot, human, cfg, fps=context.fps), context)


@hookimpl
def retargetkit_register_retargeters(register):
    register("mink", build_mink_retargeter,
             description="differential IK with mink on the MJCF model (position, torso, posture tasks; joint and velocity limits)")
