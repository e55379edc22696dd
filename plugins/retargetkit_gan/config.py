"""The gan retargeter's configuration classes (light: no torch import until a model is built)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from retargetkit.config import Checker, Config, PluginConfig, join_key

#: streaming modes of the gan retargeter's step() (see retargeter.py)
STREAM_MODES = ("fast", "reference")


@dataclass
class GANConfig(PluginConfig):
    """``{type: gan, checkpoint: null, device: cpu, stride: 32, threads: 1, stream: fast,
    velocity_scale: 0.95, refine: true, stream_refine: true}`` (``checkpoint`` null: the bundle's
    model for the input's profile; ``refine``: true, false or a mapping of :class:`RefineConfig`)."""

    checkpoint: str | None = None
    device: str = field(default="cpu", metadata={"choices": ("cpu", "auto", "cuda")})
    stride: float = field(default=32, metadata={"minimum": 1})
    threads: int | None = 1
    stream: str = field(default="fast", metadata={"choices": STREAM_MODES})
    velocity_scale: float = field(default=0.95, metadata={"minimum": 0.0})
    refine: Any = True
    stream_refine: bool = True

    def check(self, c: Checker, context: Any = None) -> None:
        if not isinstance(self.refine, (bool, dict)):
            raise c.error(f"expected bool or dict, got {self.refine!r}", join_key(c.key, "refine"))
        from .refine import RefineConfig

        self.refine = RefineConfig.from_mapping(self.refine, join_key(c.key, "refine"), c.path)


@dataclass
class RobotSection(Config):
    """robot.yaml's ``plugins: {gan: {checkpoint: models/x.safetensors}}``: the bundle's default model
    (a path in the bundle)."""

    checkpoint: str = ""
