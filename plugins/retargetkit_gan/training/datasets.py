"""The training data: human windows (split clips + ``human.extra``, on the model's human skeleton,
augmented), robot windows (``robot_data``) and the validation clips.

Clips of another skeleton layout than the model's are re-expressed on it by the
skeleton adapter (:mod:`retargetkit.humans.adapter`). The human features are
cached in ``cache_dir`` (``gan_human_<hash>.npz``, keyed by the clips, variants,
upper body and model settings).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from retargetkit.errors import ConfigError

from ..data import (DEFAULT_SPLIT, WindowSet, human_features, load_arrays, load_split, read_human_clip,
                    robot_clip_features, save_arrays, validation_subset)
from ..domain import make_domain
from ..human import build_upper_body
from ..robot_data import load_robot_trajectories, resolve_config_path
from .config import TrainConfig


@dataclass
class TrainingData:
    upper: Any  # the model's human upper body (:class:`~retargetkit_gan.human.HumanUpperBody`)
    human_train: WindowSet
    robot_train: WindowSet
    val: list[tuple[str, np.ndarray]]  # (clip name, raw features (T, C))
    #: the skeleton (with its profile) the upper body was built from: its profile's T-pose anchors the
    #: hand orientation term (``loss.orient``); None: no such term
    source: Any = None

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any]) -> "TrainingData":
        """From ``{"upper", "human_train", "robot_train", "val"[, "source"]}`` (data built in memory, e.g. by tests)."""
        return cls(m["upper"], m["human_train"], m["robot_train"], m["val"], m.get("source"))


def load_training_data(cfg: TrainConfig, robot, meta: Mapping | None = None, progress: bool = True,
                       writer: bool = True) -> TrainingData:
    """Read (or take from the cache) every window. ``meta``: a checkpoint's metadata when resuming (its
    upper body's rest rotations are kept); ``writer``: this process writes the cache."""
    from retargetkit.evaluation.splits import find_clip
    from retargetkit.humans.adapter import SkeletonAdapter

    hc = cfg.human
    model = cfg.model
    base = cfg.base
    where = cfg.source
    split = load_split(resolve_config_path(hc.split, base) if hc.split else DEFAULT_SPLIT)
    dirs = [resolve_config_path(d, base) for d in hc.dirs]
    for d in dirs:
        if not d.is_dir():
            raise ConfigError(f"human clip folder {d} not found", where, "human.dir")

    def locate(name: str) -> Path:
        found = find_clip(name, dirs)
        if found is None:
            raise ConfigError(f"clip {name} of the split is in none of {', '.join(map(str, dirs))}", where, "human.dir")
        return found

    train_names = split["human_train"]
    if hc.max_clips:
        train_names = validation_subset(train_names, int(hc.max_clips))
    val_names = split.get("validation") or validation_subset(split["eval"], int(cfg.validate.clips))
    extra = []  # (path, profile): always trained on
    for i, e in enumerate(hc.extra):
        ep = resolve_config_path(str(e.path), base)
        if not ep.is_file():
            raise ConfigError(f"{ep} not found", where, f"human.extra[{i}].path")
        extra.append((ep, e.profile if e.profile is not None else hc.profile))
    sk = hc.skeleton
    if sk:
        ref_path = resolve_config_path(str(sk.path), base)
        if not ref_path.is_file():
            raise ConfigError(f"{ref_path} not found", where, "human.skeleton.path")
        ref = read_human_clip(ref_path, sk.profile if sk.profile is not None else hc.profile)
    else:
        ref = read_human_clip(locate(train_names[0]), hc.profile)
    if meta is not None:
        rest = np.array(meta["human_skeleton"]["upper_body"]["rest_rotations"])
        upper = build_upper_body(ref.skeleton, rest_rotations=rest, legs=model.whole)
    else:
        upper = build_upper_body(ref.skeleton, None if sk else ref, legs=model.whole)
    dom_h = make_domain("human", upper.skeleton, model.pools, root_mode=model.root, feet=model.whole)
    variants = [(False, 1.0)]
    if hc.augment.mirror:
        variants.append((True, 1.0))
    for f in hc.augment.time_scale:
        variants.append((False, float(f)))
    adapters: dict[str, Any] = {}

    def features(path: Path, profile: str, mirror: bool, speed: float) -> np.ndarray:
        m = read_human_clip(path, profile)
        if m.skeleton != ref.skeleton:
            if profile not in adapters:
                adapters[profile] = SkeletonAdapter(m.skeleton, ref.skeleton)
            m = adapters[profile](m)
        return human_features(m, upper, dom_h, model.fps, mirror, speed).astype(np.float32)

    items = [(n, locate(n), hc.profile, v) for n in train_names for v in variants]
    items += [(p.name, p, prof, v) for p, prof in extra for v in variants]
    keys = [f"{n}|{int(mi)}|{sp:g}" for n, _, _, (mi, sp) in items]
    val_items = [(n, locate(n), hc.profile, (False, 1.0)) for n in val_names]
    key = hashlib.sha256(json.dumps([keys, sorted(val_names), upper.metadata(), [str(p) for p, _ in extra],
                                     model.root, model.fps]).encode()).hexdigest()[:12]
    cache = resolve_config_path(cfg.cache_dir, base) / f"gan_human_{key}.npz"
    all_items = items + val_items
    all_keys = keys + [f"val|{n}" for n in val_names]
    if cache.is_file():
        arr = load_arrays(cache)
        feats = [arr[f"clip_{i}"] for i in range(len(all_keys))]
    else:
        feats = []
        from tqdm import tqdm

        for n, path, prof, (mi, sp) in tqdm(all_items, desc="reading human clips",
                                            disable=not (progress and writer), mininterval=5):
            feats.append(features(path, prof, mi, sp))
        if writer:
            save_arrays(cache, names=np.array(all_keys), **{f"clip_{i}": f for i, f in enumerate(feats)})
    W = model.window
    human_train = WindowSet.from_clips(feats[:len(items)], keys, W, dom_h.n_slots, True, model.whole)
    val = [(n, f) for n, f in zip(val_names, feats[len(items):])]
    rdir = resolve_config_path(cfg.robot_data, base)
    trajs, rnames = load_robot_trajectories(rdir, robot)
    if not trajs:
        raise ConfigError(f"no robot clips (*/*/joints.csv) under {rdir}; run 'retargetkit robot-data' first",
                          where, "robot_data")
    if model.whole and not any(t.has_root for t in trajs):
        raise ConfigError(f"model.body: whole needs robot clips with a root pose (a floating-base IK); those under "
                          f"{rdir} have none", where, "robot_data")
    dom_r = make_domain("robot", robot.intermediate.skeleton, model.pools, axes=robot.intermediate.axis,
                        root_mode=model.root if model.whole else "none", feet=model.whole)
    rfeats = [robot_clip_features(t.q, robot.joint_names, robot, dom_r, t.root_pos, t.root_quat,
                                  t.fps or model.fps).astype(np.float32) for t in trajs]
    robot_train = WindowSet.from_clips(rfeats, rnames, W, dom_r.n_slots, False, model.whole)
    return TrainingData(upper, human_train, robot_train, val, ref.skeleton)
