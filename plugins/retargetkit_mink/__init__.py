"""The ``mink`` retargeter: per-frame differential IK on the robot's MJCF model (mink + MuJoCo).

Registered as retargeter ``mink``. Its configuration is documented in
:mod:`retargetkit.retargeting.ik.config` (shared with placo); the solver in :mod:`retargetkit_mink.retargeter`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from retargetkit.context import BuildContext
from retargetkit.hookspecs import hookimpl
from retargetkit.retargeting.ik.config import COMMON_KEYS, IKConfig


@dataclass
class MinkConfig(IKConfig):
    """The IK settings (:mod:`retargetkit.retargeting.ik.config`) plus mink's QP ``solver``."""

    YAML_KEYS: ClassVar[tuple[str, ...] | None] = COMMON_KEYS + ("solver",)

    @classmethod
    def solvers(cls) -> tuple[str, ...]:
        from .retargeter import available_solvers

        return available_solvers()


def build_mink_retargeter(cfg: MinkConfig, context: BuildContext):
    """Factory: the retargeter from its checked config."""
    from retargetkit.retargeting.ik.config import build_with_key, require_context

    from .retargeter import MinkRetargeter

    robot, human = require_context(context, "mink")
    return build_with_key(lambda: MinkRetargeter(robot, human, cfg, fps=context.fps), context)


@hookimpl
def retargetkit_register_retargeters(register):
    register("mink", build_mink_retargeter, config=MinkConfig,
             description="differential IK with mink on the MJCF model (position, torso, posture tasks; joint and velocity limits)")
