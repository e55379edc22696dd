"""The ``mink`` retargeter: per-frame differential IK on the robot's MJCF model (mink + MuJoCo).

Registered as retargeter ``mink``. Its configuration is documented in
:mod:`retargetkit.retargeting.ik.config` (shared with placo); the solver in :mod:`retargetkit_mink.retargeter`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from retargetkit.context import BuildContext
from retargetkit.hookspecs import hookimpl
from retargetkit.retargeting.ik.config import IKConfig, build_ik_retargeter


def _solvers() -> tuple[str, ...]:
    from .retargeter import available_solvers

    return available_solvers()


@dataclass
class MinkConfig(IKConfig):
    """The IK settings (:mod:`retargetkit.retargeting.ik.config`) plus mink's QP ``solver``
    (one of the qpsolvers back ends installed)."""

    solver: str = field(default="daqp", metadata={"choices": _solvers})


def _retargeter_class():
    from .retargeter import MinkRetargeter

    return MinkRetargeter


def build_mink_retargeter(cfg: MinkConfig, context: BuildContext):
    """Factory: the retargeter from its checked config."""
    return build_ik_retargeter("mink", _retargeter_class, cfg, context)


@hookimpl
def retargetkit_register_retargeters(register):
    register("mink", build_mink_retargeter, config=MinkConfig,
             description="differential IK with mink on the MJCF model (position, torso, posture tasks; joint and velocity limits)")
