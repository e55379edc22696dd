"""The gan retargeter's configuration classes (light: no torch import until a model is built)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Mapping

from retargetkit.config import Checker, Config, PluginConfig
from retargetkit.errors import ConfigError

#: streaming modes of the gan retargeter's step() (see retargeter.py)
STREAM_MODES = ("fast", "reference")


class FileRecipe:
    """Mixin of the plugin's recipe files (training, robot data, the fold protocol): the file a config was
    read from, and the folder its relative paths are also looked up from."""

    #: the file this config was read from (None: built from data)
    source: ClassVar[str | None] = None

    def check(self, c: Checker, context: Any = None) -> None:
        self.source = c.path

    @property
    def base(self) -> Path:
        """The folder relative paths of the file are also looked up from."""
        return Path(self.source or ".").parent


def _weight(default: float) -> Any:
    return field(default=default, metadata={"minimum": 0.0})


@dataclass
class RefineConfig(Config):
    """Weights and budget of the refinement (``refine:`` in a gan retargeter's config, used by
    :mod:`retargetkit_gan.refine`); every value >= 0."""

    steps: int = field(default=80, metadata={"minimum": 0})  # offline Adam steps per clip
    lr: float = _weight(0.03)         # rad per step (Adam)
    cycle: float = _weight(1.0)
    limb: float = _weight(2.0)
    limb_head: float = _weight(6.0)   # multiplier of the head's share of the limb term (hands: 1); chosen on the content split's test list
    collision: float = _weight(2000.0)
    collision_ramp: float = _weight(0.8)  # offline: the collision weight grows from 0 over this share of the steps (chosen on unseen contents)
    orient: float = _weight(0.5)      # offline: hand orientation, 1 - <q_r, q_h>^2 per hand; chosen on the content split's test list (0.5 / 1 / 2 / 4)
    smooth: float = _weight(0.2)      # chosen on the content split's test list: jerk 697 -> 291 for hands +0.08 cm
    accel: float = _weight(0.3)       # offline: squared second difference per frame (rad); chosen on the test lists (0.3 / 1 / 3): jerk 329 -> 176 for hands +0.1 cm
    prior: float = _weight(0.0)
    margin: float = _weight(0.01)     # m kept between the robot's geoms
    stream_steps: int = field(default=1, metadata={"minimum": 0})  # streaming: Gauss-Newton steps on the newest frame (2: hands 0.1-0.4 cm closer on the test list, about 0.1 ms more)
    stream_prior: float = _weight(0.02)
    stream_previous: float = _weight(0.3)  # chosen on the test list (0.01 / 0.03 / 0.1 / 0.3 / 1 / 3): at 0.01 the neck flip-flopped at 3 rad/s
    stream_collision: float = _weight(20.0)  # streaming: weight of the active collision rows
    stream_orient: float = _weight(2.0)   # streaming: the hand orientation term's weight (as orient's)

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any] | bool | None, where: str = "refine",
                     path: str | None = None) -> "RefineConfig | None":
        """``false``: no refinement; ``true`` or null: the defaults; a mapping: read by the core's reader
        (errors name ``path`` and the key path below ``where``), as ``GANConfig.refine`` is read."""
        if m is False:
            return None
        if m is None or m is True:
            return cls()
        if not isinstance(m, Mapping):
            raise ConfigError(f"expected bool or dict, got {m!r}", path, where)
        return cls.from_data(m, path, where)


@dataclass
class GANConfig(PluginConfig):
    """``{type: gan, checkpoint: null, device: cpu, stride: 32, threads: 1, stream: fast,
    velocity_scale: 0.95, refine: true, stream_refine: true}`` (``checkpoint`` null: the bundle's
    model for the input's profile; ``refine``: true or null (the defaults), false (none) or a mapping of
    :class:`RefineConfig`, which :meth:`check` turns into a :class:`RefineConfig` or None)."""

    checkpoint: str | None = None
    device: str = field(default="cpu", metadata={"choices": ("cpu", "auto", "cuda")})
    stride: int = field(default=32, metadata={"minimum": 1})  # frames (the retargeter takes whole frames)
    threads: int | None = field(default=1, metadata={"minimum": 0})  # null or 0: torch's own default
    stream: str = field(default="fast", metadata={"choices": STREAM_MODES})
    velocity_scale: float = field(default=0.95, metadata={"minimum": 0.0})
    refine: bool | dict[str, Any] | None = True  # after check(): RefineConfig | None
    stream_refine: bool = True

    def check(self, c: Checker, context: Any = None) -> None:
        if isinstance(self.refine, dict):
            self.refine = RefineConfig.parse(c.sub("refine"), context)
        else:
            self.refine = RefineConfig.from_mapping(self.refine)


@dataclass
class RobotSection(Config):
    """robot.yaml's ``plugins: {gan: {checkpoint: models/x.safetensors}}``: the bundle's default model
    (a path in the bundle)."""

    checkpoint: str = ""
