"""The evaluation file of ``retargetkit eval CONFIG.yaml``, read by :class:`EvalConfig`.

An evaluation file names a robot, a set of human BVH clips and retargeters::

    robot: torobo
    human:
      dir: ../shared/data/human/bandai2
      profile: bandai                 # default: detected from the joints
      split: plugins/retargetkit_gan/splits/bandai2.json   # JSON: subset name -> file names
      subset: eval                    # which list of the split (default eval)
      # subsets: [test, unseen]       # or several lists, each summarised on its own (side by side)
      clips: 20                       # that many, spread evenly over the sorted names
      # names: [a.bvh, b.bvh]         # or an explicit list (instead of split)
      # heading: per_frame            # the yaw removed from the human reference (default per_frame;
                                      # low_pass keeps a hip twist in it, see TargetBuilder)
    retargeters: [{type: gan, checkpoint: runs/gan/torobo_bandai2/best.safetensors}, {type: mink}, {type: placo}]

``dir`` may be a list of folders, searched in order for each clip (e.g. both
Bandai datasets for the leave-content-out split, whose ``test`` list is the
in-distribution report and ``unseen`` the motion contents never trained on).
Without ``split`` and ``names`` every ``*.bvh`` of ``dir`` is used. Paths are
taken as typed (relative to the current directory), else relative to the
evaluation file's folder or a folder above it. Retargeters are built through
the registry exactly as in a pipeline (``type`` plus the plugin's own keys,
optional ``name``); they are rebuilt whenever a clip's skeleton differs from
the previous clip's.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from retargetkit import registry
from retargetkit.config import Checker, Config, apply_overrides, bounds, load_yaml
from retargetkit.errors import ConfigError
from retargetkit.evaluation.splits import find_clip, spread
from retargetkit.pipeline.spec import StageSpec, parse_retargeters
from retargetkit.retargeting.targets import HEADINGS

#: how ``retargetkit eval`` runs each retargeter (``mode:``)
EVAL_MODES = ("offline", "stream")


@dataclass
class HumanClips(Config):
    """The ``human:`` section: where the clips are and which of them to use."""

    dir: str | list[str] | None = field(default=None, metadata={"nonempty": True})  # a folder or several, searched in order (required without --human-dir)
    profile: str | None = None  # default: detected from the joints
    split: str | None = None  # a JSON file: subset name -> file names
    subset: str | None = None  # which list of the split (default eval)
    subsets: list[str] | None = None  # or several lists, each summarised on its own
    clips: int | None = field(default=None, metadata=bounds(1))  # that many, spread evenly over the sorted names
    names: list[str] | None = None  # or an explicit list (instead of split)
    heading: str = field(default="per_frame", metadata={"choices": HEADINGS})

    @property
    def dirs(self) -> list[str]:
        """``dir`` as a list (empty when not given)."""
        return [] if self.dir is None else [self.dir] if isinstance(self.dir, str) else list(self.dir)

    def check(self, c: Checker, context: Any = None) -> None:
        if self.names is not None and self.split is not None:
            raise c.error("give either names or split, not both", c.key_of("names"))
        if self.names is not None and not self.names:
            raise c.error("expected a non-empty list of BVH file names", c.key_of("names"))
        if self.subsets is not None:
            if self.subset is not None:
                raise c.error("give either subset or subsets, not both", c.key_of("subsets"))
            if not self.subsets or self.split is None:
                raise c.error("expected a non-empty list of the split's list names (needs split:)", c.key_of("subsets"))


@dataclass(kw_only=True)
class EvalConfig(Config):
    """An evaluation file (the module docstring); ``retargeters`` are pipeline stages."""

    robot: str
    human: HumanClips = field(default_factory=HumanClips)
    retargeters: list[Any]
    name: str | None = None  # default: the file's stem
    description: str = ""
    #: offline: each retargeter's whole-clip retarget(); stream: its step() fed frame by frame, as teleop does
    mode: str = field(default="offline", metadata={"choices": EVAL_MODES})


@dataclass
class EvalSpec:
    """A validated evaluation file (retargeters not yet built)."""

    path: Path | None
    robot: str
    human_dir: Path
    profile: str | None
    clips: list[str]
    retargeters: list[StageSpec]
    name: str = "eval"
    raw: dict[str, Any] = field(default_factory=dict)
    #: subset name -> its clips, when the file asks for several subsets (``human.subsets``)
    subsets: dict[str, list[str]] = field(default_factory=dict)
    #: every folder searched for a clip (``human_dir`` first)
    human_dirs: list[Path] = field(default_factory=list)
    #: the heading removed from the human reference (``human.heading``, see TargetBuilder)
    heading: str = "per_frame"
    #: ``offline`` or ``stream`` (:data:`EVAL_MODES`)
    mode: str = "offline"

    def clip_path(self, name: str) -> Path:
        return find_clip(name, self.human_dirs or [self.human_dir]) or self.human_dir / name


def _resolve(p: str, base: Path | None) -> Path:
    """A path as typed (relative to the current directory), else relative to the
    evaluation file's folder or a folder above it (as the GAN's config files resolve)."""
    q = Path(p).expanduser()
    if q.is_absolute() or q.exists() or base is None:
        return q
    for b in [base.parent, *base.resolve().parent.parents]:
        if (b / q).exists():
            return b / q
    return q


class _Clips:
    """Picks the clips of a :class:`HumanClips` section; errors name ``human.<key>`` in ``path``."""

    def __init__(self, human: HumanClips, path: str | None, dirs: list[Path]):
        self.human, self.path, self.dirs = human, path, dirs
        self.base = Path(path) if path else None

    def error(self, message: str, key: str) -> ConfigError:
        return ConfigError(message, self.path, f"human.{key}")

    def split_names(self, subset: str) -> list[str]:
        path = _resolve(self.human.split, self.base)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise self.error(f"split file {path} not found", "split") from None
        except (OSError, ValueError) as e:
            raise self.error(f"cannot read split file {path}: {e}", "split") from None
        lists = {k: v for k, v in data.items() if isinstance(v, list)} if isinstance(data, dict) else {}
        if subset not in lists:
            raise self.error(f"split {path} has no list {subset!r} (lists: {', '.join(lists) or 'none'})", "subset")
        return [str(n) for n in lists[subset]]

    def names(self, all_files: bool, n_clips: int | None, subset: str | None = None) -> list[str]:
        h = self.human  # names/split/subsets checked by HumanClips.check
        if not all_files and h.names is not None:
            names = list(h.names)
        elif not all_files and h.split is not None:
            names = self.split_names(subset or h.subset or "eval")
        else:
            names = sorted({p.name for d in self.dirs for p in d.glob("*.bvh")})
            if not names:
                raise self.error(f"no *.bvh files in {', '.join(map(str, self.dirs))}", "dir")
        if n_clips is None and not all_files:
            n_clips = h.clips
        names = spread(names, n_clips)
        for n in names:
            if find_clip(n, self.dirs) is None:
                raise self.error(f"clip {n} not found in {', '.join(map(str, self.dirs))}",
                                 "names" if h.names is not None else "split")
        return names

    def subsets(self, n_clips: int | None) -> dict[str, list[str]]:
        return {sub: self.names(False, n_clips, sub) for sub in self.human.subsets or ()}


def _human_dirs(human: HumanClips, human_dir: str | None, path: str | None) -> list[Path]:
    if human_dir is not None:
        hdirs = [Path(human_dir).expanduser()]
        if not hdirs[0].is_dir():
            raise ConfigError(f"--human-dir {hdirs[0]}: not a folder")
        return hdirs
    if human.dir is None:
        raise ConfigError("missing required key", path, "human.dir")
    hdirs = [_resolve(x, Path(path) if path else None) for x in human.dirs]
    for i, x in enumerate(hdirs):
        if not x.is_dir():
            key = "human.dir" if isinstance(human.dir, str) else f"human.dir[{i}]"
            raise ConfigError(f"human clip folder {x} not found", path, key)
    return hdirs


def parse_eval(data: Any, path: str | Path | None = None, human_dir: str | None = None,
               n_clips: int | None = None) -> EvalSpec:
    """Validate an evaluation mapping; ``human_dir`` replaces ``human.dir`` and selects
    all of its BVH files (``n_clips`` then spreads a subset)."""
    p = str(path) if path is not None else None
    if data is None:
        raise ConfigError("evaluation file is empty", p)
    if n_clips is not None and n_clips < 1:
        raise ConfigError(f"--clips {n_clips}: expected at least 1")
    cfg = EvalConfig.from_data(data, p)
    available = sorted(registry.all_registered("robot"))
    if cfg.robot not in available:
        raise ConfigError(f"unknown robot {cfg.robot!r} (installed: {', '.join(available) or 'none'})", p, "robot")
    human = cfg.human
    hdirs = _human_dirs(human, human_dir, p)
    profile = human.profile
    if profile is not None:
        from retargetkit.humans.profiles import is_profile_path

        if is_profile_path(profile):  # a profile YAML next to the evaluation file
            profile = str(_resolve(profile, Path(p) if p else None))
    picker = _Clips(human, p, hdirs)
    subsets: dict[str, list[str]] = {}
    if human_dir is None and human.subsets is not None:
        subsets = picker.subsets(n_clips)
        clips = list(dict.fromkeys(n for v in subsets.values() for n in v))
    else:
        clips = picker.names(human_dir is not None, n_clips)
    stages = parse_retargeters(cfg.retargeters, p)
    name = cfg.name if cfg.name is not None else (Path(p).stem if p else "eval")
    return EvalSpec(Path(p) if p else None, cfg.robot, hdirs[0], profile, clips, stages, name, dict(data), subsets, hdirs,
                    human.heading, cfg.mode)


def load_eval(path: str | Path, overrides: Sequence[str] = (), human_dir: str | None = None,
              n_clips: int | None = None) -> EvalSpec:
    """Read, override (``key=value``) and validate an evaluation file."""
    data = apply_overrides(load_yaml(path), overrides)
    return parse_eval(data, path, human_dir, n_clips)


__all__ = ["EvalConfig", "EvalSpec", "HumanClips", "load_eval", "parse_eval"]
