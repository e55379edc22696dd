"""The protocol file of ``retargetkit gan-folds CONFIG.yaml`` (``examples/gan/folds.yaml``).

::

    run_root: runs/gan/folds              # <run_root>/<fold>/ per fold; summary.json and summary.md here
    splits: plugins/retargetkit_gan/splits/folds   # <fold>.json per fold (python -m retargetkit_gan.folds.splits)
    folds: null                           # null: every fold of the family table; or a list (may name 'all')
    training:
      recipe: examples/gan/train_content.yaml      # the base training recipe
      overrides: {}                       # merged over it (nested or dotted keys), e.g. {train.steps: 20}
    robot_data:
      recipe: examples/gan/robot_data_content.yaml
      overrides: {}                       # e.g. {random.clips: 4, ik.max_clips: 3}
    evaluation:
      lists: [test, unseen, unseen_external, external]   # lists of the fold's split (empty ones skipped)
      clips: 20                           # per list, spread evenly (null: all)
      external_dir: ../shared/data/human/external    # where the external clips are
      checkpoint: model.safetensors       # of the fold's run folder, given to every gan retargeter
      retargeters: [{type: gan}, {type: mink}]
      baseline: mink                      # the retargeter the gan's ratios are taken to (its name)

Per fold, the recipes get the fold's split, ``run_dir`` ``<run_root>/<fold>``, robot data
``<run_root>/<fold>/robot_data`` (the recipe's ``name`` + ``_<fold>``); every other key is the
recipe's. Paths are taken as typed (relative to the current directory), else relative to the file's
folder or a folder above it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from retargetkit.config import Config, bounds

from ..config import FileRecipe

LISTS = ("test", "unseen", "unseen_external", "external", "validation", "eval")


@dataclass
class Recipe(Config):
    """A base recipe (``recipe``: a YAML file) and what is merged over it (``overrides``)."""

    recipe: str
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass
class Evaluation(Config):
    """``evaluation:`` what each fold's model is measured on (module docstring)."""

    lists: list[str] = field(default_factory=lambda: ["test", "unseen", "unseen_external", "external"],
                             metadata={"nonempty": True, "choices": LISTS})
    clips: int | None = field(default=20, metadata=bounds(1))
    external_dir: str = "../shared/data/human/external"
    checkpoint: str = "model.safetensors"
    retargeters: list[Any] = field(default_factory=lambda: [{"type": "gan"}, {"type": "mink"}],
                                   metadata={"nonempty": True})
    baseline: str = "mink"


@dataclass
class FoldsConfig(FileRecipe, Config):
    """A ``retargetkit gan-folds`` file (the module docstring)."""

    name: str = "gan_folds"
    run_root: str = "runs/gan/folds"
    splits: str = "plugins/retargetkit_gan/splits/folds"
    folds: list[str] | None = field(default=None, metadata={"nonempty": True})
    training: Recipe = field(default_factory=lambda: Recipe("examples/gan/train_content.yaml"))
    robot_data: Recipe = field(default_factory=lambda: Recipe("examples/gan/robot_data_content.yaml"))
    evaluation: Evaluation = field(default_factory=Evaluation)


def load_folds_config(path: str | Path, overrides: Sequence[str] = ()) -> FoldsConfig:
    """Read and check a protocol file after ``--set`` ``overrides``."""
    return FoldsConfig.load(path, overrides)
