"""The ``gan`` retargeter: the paper's CycleGAN of skeleton-aware networks (Yagi et al.), and its tools.

Registers retargeter ``gan`` and the commands ``retargetkit robot-data``
and ``retargetkit train``. See ``docs/gan.md`` and this folder's README.
"""

from __future__ import annotations

from retargetkit.hookspecs import hookimpl


def build_gan_retargeter(config, context):
    from .retargeter import build_gan_retargeter as build

    return build(config, context)


@hookimpl
def retargetkit_register_retargeters(register):
    from .config import GANConfig

    register("gan", build_gan_retargeter, config=GANConfig,
             description="CycleGAN of skeleton-aware networks (Yagi et al.), offline and streaming")


def validate_robot_section(section, where):
    """robot.yaml ``plugins: {gan: {checkpoint: models/x.safetensors}}``: the bundle's default model."""
    from retargetkit.config import Checker

    c = Checker(section, where, "")
    c.mapping()
    c.only(("checkpoint",))
    return {"checkpoint": c.get("checkpoint", types=str)} if "checkpoint" in section else {}


@hookimpl
def retargetkit_register_robot_sections(register):
    register("gan", validate_robot_section, description="the bundle's default gan model (checkpoint: path in the bundle)")


@hookimpl
def retargetkit_register_commands(subparsers):
    from .commands import add_commands

    add_commands(subparsers)
