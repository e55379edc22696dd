"""The training configuration (``retargetkit train CONFIG.yaml``, see ``examples/gan/train.yaml``).

Every key, its default and its bounds are the dataclass fields below, read by
:class:`retargetkit.config.Config`; errors name the file and the key path
(``train.yaml: train.lr: expected a number in [1e-12, None], got 'x'``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from retargetkit.config import Checker, Config

from ..config import FileRecipe

from ..losses import LossConfig
from ..model import ModelConfig


@dataclass
class ClipFile(Config):
    """A BVH file and its profile (``human.skeleton``, each ``human.extra`` item; profile: ``human.profile``)."""

    path: str
    profile: str | None = None


@dataclass
class Augment(Config):
    """``human.augment``: ``mirror`` adds every training clip mirrored left/right, ``time_scale`` adds it
    played at each listed speed factor."""

    mirror: bool = False
    time_scale: list[float] = field(default_factory=list, metadata={"minimum": 0.1, "maximum": 10})


@dataclass
class HumanData(Config):
    """``human:`` the human training clips.

    ``dir`` is a folder or a list of folders searched in order for each clip of
    the split (default split: the bundled ``splits/bandai2.json``); ``skeleton``
    names a BVH file whose skeleton the model is trained on (default: the first
    training clip's); ``extra`` files are always trained on; ``max_clips`` caps
    the training clips (evenly spread)."""

    dir: str | list[str] = field(default="../shared/data/human/bandai2", metadata={"nonempty": True})
    profile: str = "bandai"
    split: str | None = None
    max_clips: int | None = None
    extra: list[ClipFile] = field(default_factory=list)
    skeleton: ClipFile | None = None
    augment: Augment = field(default_factory=Augment)

    @property
    def dirs(self) -> list[str]:
        return [self.dir] if isinstance(self.dir, str) else list(self.dir)


@dataclass
class Schedule(Config):
    """``train:`` optimisation. ``batch``: windows per domain per step (per process); ``ema``: decay of
    the moving average of G's weights used by validation and the exported models (0: off);
    ``lr_decay_start``: from this fraction of ``steps``, the rate falls linearly to ``lr_final`` x lr;
    ``threads``: torch threads (null: torch's setting); ``max_minutes``: stop after this long."""

    steps: int = field(default=100000, metadata={"minimum": 1})
    batch: int = field(default=32, metadata={"minimum": 1})
    lr: float = field(default=2e-4, metadata={"minimum": 1e-12})
    betas: tuple[float, ...] = field(default=(0.9, 0.999), metadata={"length": 2})
    seed: int = field(default=0, metadata={"minimum": 0})
    reverse_p: float = field(default=0.5, metadata={"minimum": 0.0, "maximum": 1.0})
    history: int = field(default=50, metadata={"minimum": 0})
    threads: int | None = field(default=1, metadata={"minimum": 0})
    device: str = "auto"
    max_minutes: float | None = field(default=None, metadata={"minimum": 0.0})
    ema: float = field(default=0.0, metadata={"minimum": 0.0, "maximum": 0.999999})
    lr_decay_start: float | None = field(default=None, metadata={"minimum": 0.0, "maximum": 1.0})
    lr_final: float = field(default=0.1, metadata={"minimum": 0.0, "maximum": 1.0})

    def check(self, c: Checker, context: Any = None) -> None:
        if not all(0.0 <= b < 1.0 for b in self.betas):
            raise c.error(f"expected two numbers in [0, 1), got {list(self.betas)!r}", c.key_of("betas"))


@dataclass
class Validation(Config):
    """``validate:`` every ``every`` steps on ``clips`` held-out clips (the split's ``validation`` list
    when it has one)."""

    every: int = field(default=500, metadata={"minimum": 1})
    clips: int = 20


@dataclass
class Checkpoints(Config):
    """``checkpoint:`` saved every ``every`` steps; the last ``keep`` numbered ones are kept."""

    every: int = field(default=1000, metadata={"minimum": 1})
    keep: int = 3


@dataclass
class Logging(Config):
    """``log:`` a ``train.csv`` row (losses averaged since the last row) every ``every`` steps."""

    every: int = field(default=25, metadata={"minimum": 1})


@dataclass
class TrainConfig(FileRecipe, Config):
    """The whole training file. Relative paths resolve from the current directory, else from the
    file's folder or a folder above it (:func:`~retargetkit_gan.robot_data.resolve_config_path`)."""

    name: str = "gan"
    run_dir: str | None = None  # null: runs/<name>
    robot: str = "torobo"
    human: HumanData = field(default_factory=HumanData)
    robot_data: str = "runs/robot_data/torobo"
    cache_dir: str = "runs/cache"
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: Schedule = field(default_factory=Schedule)
    validate: Validation = field(default_factory=Validation)
    checkpoint: Checkpoints = field(default_factory=Checkpoints)
    log: Logging = field(default_factory=Logging)

    def check(self, c: Checker, context: Any = None) -> None:
        if self.run_dir is None:
            self.run_dir = f"runs/{self.name}"
        super().check(c, context)


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> TrainConfig:
    """Read a training YAML after ``--set`` ``overrides``."""
    return TrainConfig.load(path, overrides)
