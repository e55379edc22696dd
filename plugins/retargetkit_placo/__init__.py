"""The ``placo`` retargeter: per-frame IK with placo's KinematicsSolver on a URDF exported from the MJCF.

Registered as retargeter ``placo``. Same configuration keys as ``mink``
(:mod:`retargetkit.retargeting.ik.config`), except ``solver`` (placo has one QP solver).
"""

from __future__ import annotations

from retargetkit.context import BuildContext
from retargetkit.hookspecs import hookimpl
from retargetkit.retargeting.ik.config import IKConfig, build_ik_retargeter


def _retargeter_class():
    from .retargeter import PlacoRetargeter

    return PlacoRetargeter


def build_placo_retargeter(cfg: IKConfig, context: BuildContext):
    """Factory: the retargeter from its checked config."""
    return build_ik_retargeter("placo", _retargeter_class, cfg, context)


@hookimpl
def retargetkit_register_retargeters(register):
    register("placo", build_placo_retargeter, config=IKConfig,
             description="IK with placo's KinematicsSolver on a URDF exported from the MJCF (same tasks and limits as mink)")
