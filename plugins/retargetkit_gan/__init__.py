"""The ``gan`` retargeter: the paper's CycleGAN of skeleton-aware networks (Yagi et al.), and its tools.

Registers retargeter ``gan`` and the commands ``retargetkit robot-data``
and ``retargetkit train``. See ``docs/gan.md`` and this folder's README.
"""

from __future__ import annotations

from retargetkit.hookspecs import hookimpl


def build_gan_retargeter(cfg, context):
    """Factory registered as retargeter ``gan`` (with :class:`~.config.GANConfig`): the checkpoint given,
    else the bundle's shipped model for the input's profile (:func:`.retargeter.default_checkpoint`)."""
    from retargetkit.errors import CheckpointError, ConfigError

    if context.robot is None or context.human is None:
        raise ConfigError("the gan retargeter needs the robot and the human skeleton", key=context.key or None)
    positions_only = context.extra.get("positions_only")  # set by a source whose motion has no bone rotations
    if positions_only:
        raise ConfigError(f"the gan retargeter needs joint rotations; {positions_only}: use mink or placo, or a "
                          "source with rotations (bvh, smplx)", str(context.config_path) if context.config_path else None,
                          context.key or None)
    import torch

    from .retargeter import SHIPPED_MODEL, GANRetargeter, default_checkpoint

    if cfg.checkpoint is None:
        p = default_checkpoint(context.robot, context.human)
        if p is None:
            raise CheckpointError(
                f"no checkpoint given and robot bundle {context.robot.name!r} ships no GAN model "
                f"({'/'.join(SHIPPED_MODEL)}); train one with 'retargetkit train' and set checkpoint:"
            )
    else:
        p = context.resolve(cfg.checkpoint)
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    return GANRetargeter(context.robot, context.human, p, device=cfg.device, stride=int(cfg.stride), stream=cfg.stream,
                         velocity_scale=float(cfg.velocity_scale), refine=cfg.refine, stream_refine=cfg.stream_refine)


@hookimpl
def retargetkit_register_retargeters(register):
    from .config import GANConfig

    register("gan", build_gan_retargeter, config=GANConfig,
             description="CycleGAN of skeleton-aware networks (Yagi et al.), offline and streaming")


def validate_robot_section(section, where):
    """robot.yaml ``plugins: {gan: {checkpoint: models/x.safetensors}}``: the bundle's default model."""
    from retargetkit.config import Checker

    from .config import RobotSection

    cfg = RobotSection.parse(Checker(section, where))
    return {"checkpoint": cfg.checkpoint} if "checkpoint" in section else {}


@hookimpl
def retargetkit_register_robot_sections(register):
    register("gan", validate_robot_section, description="the bundle's default gan model (checkpoint: path in the bundle)")


@hookimpl
def retargetkit_register_commands(subparsers):
    from .commands import add_commands

    add_commands(subparsers)
