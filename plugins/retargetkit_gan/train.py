"""Training: ``retargetkit train CONFIG.yaml [--resume]`` (see ``examples/gan/train.yaml``).

One step: sample a batch of windows per domain, run every translation
(:meth:`Generators.forward`), the G step with the discriminators frozen, then
the D step on detached fakes from a history pool. Periodic validation on
held-out clips: the cycle error h -> r -> h in mm at the human's scale (mean
over the human's real non-root joints, root at the origin) with the robot
motion made feasible in between (twist angles, clamped to the limits), the
human autoencoding error, the limb-relative end-effector disagreement between
the human and its robot motion (cm at the human's scale) and the fraction of
joint-frames beyond the limits before clamping.

Outputs in the run folder: ``train.csv`` (losses), ``val.csv``, ``losses.png``,
``checkpoints/last.safetensors`` (+ numbered ones, + ``.json`` metadata),
``model.safetensors`` (inference copy of the last) and ``best.safetensors``
(lowest validation cycle error). Deterministic for a fixed seed on one device.

Multi-process: :class:`Trainer` keeps its modules in ``self.G`` / ``self.D``
and calls each once per step (G: one forward; D step: one forward), so both
are wrapped with ``DistributedDataParallel`` by :mod:`.distributed` when the
command runs under torchrun (``torchrun --standalone --nproc_per_node=N -m
retargetkit.cli train CONFIG.yaml``): per-rank seeds, rank 0 validates, logs
and saves, every rank runs the same steps.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import hashlib
import json
import math
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from retargetkit.config import Checker, apply_overrides, load_yaml
from retargetkit.errors import CheckpointError, ConfigError

from . import checkpoint as ckpt
from .data import (WindowSet, human_clip_features, load_arrays, load_split, robot_clip_features, save_arrays,
                   validation_subset)
from .losses import LossConfig, discriminator_loss, generator_losses, lsgan
from .model import GANSetup, ModelConfig, check_identity, window_root
from .robot_data import resolve_config_path

DEFAULT_SPLIT = Path(__file__).parent / "splits" / "bandai2.json"

DEFAULTS: dict[str, Any] = {
    "name": "gan",
    "run_dir": None,
    "robot": "torobo",
    "human": {"dir": "../shared/data/human/bandai2", "profile": "bandai", "split": None, "max_clips": None,
              "extra": [], "skeleton": None, "augment": {"mirror": False, "time_scale": []}},
    "robot_data": "runs/robot_data/torobo",
    "cache_dir": "runs/cache",
    "model": {},
    "loss": {},
    "train": {"steps": 100000, "batch": 32, "lr": 2e-4, "betas": [0.9, 0.999], "seed": 0, "reverse_p": 0.5,
              "history": 50, "threads": 1, "device": "auto", "max_minutes": None, "ema": 0.0,
              "lr_decay_start": None, "lr_final": 0.1},
    "validate": {"every": 500, "clips": 20},
    "checkpoint": {"every": 1000, "keep": 3},
    "log": {"every": 25},
}


def _merge(base: dict, over: Mapping) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> dict:
    data = load_yaml(path) or {}
    c = Checker(data, str(path))
    c.mapping()
    c.only(tuple(DEFAULTS))
    cfg = apply_overrides(_merge(DEFAULTS, data), overrides)
    for section in ("human", "train", "validate", "checkpoint", "log"):
        if not isinstance(cfg[section], Mapping):
            raise ConfigError(f"expected a mapping, got {type(cfg[section]).__name__}", str(path), section)
        extra = set(cfg[section]) - set(DEFAULTS[section])
        if extra:
            raise ConfigError(f"unknown keys {sorted(extra)} (allowed: {', '.join(DEFAULTS[section])})", str(path), section)
    bad = set(cfg["loss"]) - set(LossConfig.keys())
    if bad:
        raise ConfigError(f"unknown keys {sorted(bad)} (allowed: {', '.join(LossConfig.keys())})", str(path), "loss")
    ModelConfig.from_mapping(cfg["model"])
    hc = Checker(cfg["human"], str(path), "human")
    d = hc.get("dir", types=(str, list))
    if isinstance(d, list) and (not d or not all(isinstance(x, str) for x in d)):
        raise hc.error("expected a folder or a non-empty list of folders", "human.dir")
    ac = hc.sub("augment", {})
    ac.only(("mirror", "time_scale"))
    ac.get("mirror", False, types=bool)
    ts = ac.get("time_scale", [], types=list)
    if not all(isinstance(f, (int, float)) and not isinstance(f, bool) and 0.1 <= f <= 10 for f in ts):
        raise ac.error(f"expected a list of speed factors in [0.1, 10], got {ts!r}", "human.augment.time_scale")
    if hc.get("skeleton", None) is not None:
        sc = hc.sub("skeleton")
        sc.only(("path", "profile"))
        sc.get("path", types=str)
        sc.get("profile", None, types=str)
    for i, e in enumerate(hc.get("extra", [], types=list)):
        ec = hc.child(f"extra[{i}]", e)
        ec.only(("path", "profile"))
        ec.get("path", types=str)
        ec.get("profile", None, types=str)
    tc = Checker(cfg["train"], str(path), "train")
    for key, low in (("steps", 1), ("batch", 1), ("seed", 0), ("history", 0)):
        tc.integer(key, minimum=low)
    tc.integer("threads", None, minimum=0)
    tc.number("lr", minimum=1e-12)
    betas = tc.vector("betas", 2)
    if not all(0.0 <= b < 1.0 for b in betas):
        raise tc.error(f"expected two numbers in [0, 1), got {betas!r}", "train.betas")
    tc.number("reverse_p", minimum=0.0, maximum=1.0)
    tc.number("max_minutes", None, minimum=0.0)
    tc.get("device", types=str)
    tc.number("ema", 0.0, minimum=0.0, maximum=0.999999)
    tc.number("lr_decay_start", None, minimum=0.0, maximum=1.0)
    tc.number("lr_final", 0.1, minimum=0.0, maximum=1.0)
    if cfg["run_dir"] is None:
        cfg["run_dir"] = f"runs/{cfg['name']}"
    cfg["_config_path"] = str(path)
    return cfg


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


class HistoryPool:
    """CycleGAN's fake pool: half of each returned batch comes from the last ``size`` fakes."""

    def __init__(self, size: int, rng: np.random.Generator):
        self.size = size
        self.rng = rng
        self.items: list[torch.Tensor] = []

    def query(self, x: torch.Tensor) -> torch.Tensor:
        if self.size <= 0:
            return x
        out = []
        for item in x:
            if len(self.items) < self.size:
                self.items.append(item.clone())
                out.append(item)
            elif self.rng.random() < 0.5:
                i = int(self.rng.integers(0, self.size))
                out.append(self.items[i].clone())
                self.items[i] = item.clone()
            else:
                out.append(item)
        return torch.stack(out)


class Trainer:
    def __init__(self, cfg: dict, resume: bool = False, progress: bool = True, rank: int = 0, world: int = 1,
                 datasets: Mapping[str, Any] | None = None, device: str | torch.device | None = None):
        from retargetkit.robots.bundle import get_robot

        self.cfg = cfg
        self.rank, self.world = rank, world
        self.progress = progress
        self.base = Path(cfg.get("_config_path", ".")).parent
        self.run_dir = Path(cfg["run_dir"])
        self.run_dir.mkdir(parents=True, exist_ok=True)
        tc = cfg["train"]
        if tc.get("threads"):
            torch.set_num_threads(int(tc["threads"]))
        self.device = pick_device(tc["device"]) if device is None else torch.device(device)
        self.seed = int(tc["seed"])
        seed = self.seed + rank
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.model_cfg = ModelConfig.from_mapping(cfg["model"])
        self.loss_cfg = LossConfig(**cfg["loss"])
        self.robot = get_robot(cfg["robot"])
        self.step = 0
        last = self.run_dir / "checkpoints" / "last.safetensors"
        state = None
        if resume:
            if not last.is_file():
                raise CheckpointError(f"{last}: nothing to resume (no checkpoint in {self.run_dir})")
            state = ckpt.load(last, self.device)
        if datasets is not None:
            self.upper = datasets["upper"]
            human_sets = datasets
        else:
            from .distributed import rank0_first

            with rank0_first():  # rank 0 writes the feature cache, the others then read it
                self.upper, human_sets = self._load_data(state)
        self.setup = GANSetup(self.robot, self.upper, self.model_cfg, self.device)
        s = self.setup
        self.human_train: WindowSet = human_sets["human_train"]
        self.robot_train: WindowSet = human_sets["robot_train"]
        self.val_clips: list[tuple[str, np.ndarray]] = human_sets["val"]
        if not len(self.human_train) or not len(self.robot_train):
            raise ConfigError(f"no training windows (human {len(self.human_train)}, robot {len(self.robot_train)})")
        if state is None:
            s.set_stats("h", *self.human_train.stats())
            s.set_stats("r", *self.robot_train.stats())
        self.G, self.D = s.G, s.D
        self.opt_g = torch.optim.Adam(self.G.parameters(), lr=tc["lr"], betas=tuple(tc["betas"]))
        self.opt_d = torch.optim.Adam(self.D.parameters(), lr=tc["lr"], betas=tuple(tc["betas"]))
        self.pools = {"h": HistoryPool(int(tc["history"]), self.rng), "r": HistoryPool(int(tc["history"]), self.rng)}
        self.best = math.inf
        self._collision = None  # the self-collision term's geometry, built on first use
        self.last_losses: dict[str, float] = {}  # of the last step, this rank
        # exponential moving average of G's weights (train.ema: decay; 0 = off): validation,
        # model.safetensors and best.safetensors use the averaged weights
        self.ema_decay = float(tc.get("ema") or 0.0)
        self._ema: dict[str, torch.Tensor] | None = None
        if self.ema_decay > 0:
            self._ema = {k: p.detach().clone() for k, p in s.G.named_parameters()}
        if state is not None:
            self._restore(*state, str(last))

    # -- data --------------------------------------------------------------------------
    def _load_data(self, state):
        """Human windows (split clips + ``extra``, on the model's human skeleton, augmented) and robot windows.

        ``human.dir`` is a folder or a list of folders searched in order for each
        clip of the split; ``human.skeleton`` ({path, profile}) names a BVH file
        whose skeleton the model is trained on (default: the first training
        clip's); clips of another layout are re-expressed on it by the skeleton
        adapter (:mod:`retargetkit.humans.adapter`). ``human.augment``: ``mirror``
        adds every training clip mirrored left/right, ``time_scale`` adds it
        played at each listed speed factor."""
        from retargetkit.humans.adapter import SkeletonAdapter
        from retargetkit.evaluation.splits import find_clip

        from .data import human_features, read_human_clip
        from .human import build_upper_body
        from .robot_data import load_robot_clips

        hc = self.cfg["human"]
        where = self.cfg.get("_config_path")
        split = load_split(resolve_config_path(hc["split"], self.base) if hc["split"] else DEFAULT_SPLIT)
        dirs = [resolve_config_path(d, self.base) for d in ([hc["dir"]] if isinstance(hc["dir"], str) else hc["dir"])]
        for d in dirs:
            if not d.is_dir():
                raise ConfigError(f"human clip folder {d} not found", where, "human.dir")

        def locate(name: str) -> Path:
            found = find_clip(name, dirs)
            if found is None:
                raise ConfigError(f"clip {name} of the split is in none of {', '.join(map(str, dirs))}", where, "human.dir")
            return found

        train_names = split["human_train"]
        if hc.get("max_clips"):
            train_names = validation_subset(train_names, int(hc["max_clips"]))
        val_names = split.get("validation") or validation_subset(split["eval"], int(self.cfg["validate"]["clips"]))
        extra = []  # (path, profile): always trained on
        for i, e in enumerate(hc.get("extra") or []):  # shape checked by load_config
            ep = resolve_config_path(str(e["path"]), self.base)
            if not ep.is_file():
                raise ConfigError(f"{ep} not found", where, f"human.extra[{i}].path")
            extra.append((ep, e.get("profile", hc["profile"])))
        sk_cfg = hc.get("skeleton")
        if sk_cfg:
            ref_path = resolve_config_path(str(sk_cfg["path"]), self.base)
            if not ref_path.is_file():
                raise ConfigError(f"{ref_path} not found", where, "human.skeleton.path")
            ref = read_human_clip(ref_path, sk_cfg.get("profile", hc["profile"]))
        else:
            ref = read_human_clip(locate(train_names[0]), hc["profile"])
        if state is not None:
            rest = np.array(state[1]["human_skeleton"]["upper_body"]["rest_rotations"])
            upper = build_upper_body(ref.skeleton, rest_rotations=rest)
        else:
            upper = build_upper_body(ref.skeleton, None if sk_cfg else ref)
        from .domain import make_domain

        dom_h = make_domain("human", upper.skeleton, self.model_cfg.pools, root_mode=self.model_cfg.root)
        aug = dict(hc.get("augment") or {})
        variants = [(False, 1.0)]
        if aug.get("mirror"):
            variants.append((True, 1.0))
        for f in aug.get("time_scale") or []:
            variants.append((False, float(f)))
        adapters: dict[str, Any] = {}

        def features(path: Path, profile: str, mirror: bool, speed: float) -> np.ndarray:
            m = read_human_clip(path, profile)
            if m.skeleton != ref.skeleton:
                if profile not in adapters:
                    adapters[profile] = SkeletonAdapter(m.skeleton, ref.skeleton)
                m = adapters[profile](m)
            return human_features(m, upper, dom_h, self.model_cfg.fps, mirror, speed).astype(np.float32)

        items = [(n, locate(n), hc["profile"], v) for n in train_names for v in variants]
        items += [(p.name, p, prof, v) for p, prof in extra for v in variants]
        keys = [f"{n}|{int(mi)}|{sp:g}" for n, _, _, (mi, sp) in items]
        val_items = [(n, locate(n), hc["profile"], (False, 1.0)) for n in val_names]
        key = hashlib.sha256(json.dumps([keys, sorted(val_names), upper.metadata(), [str(p) for p, _ in extra],
                                         self.model_cfg.root, self.model_cfg.fps]).encode()).hexdigest()[:12]
        cache = resolve_config_path(self.cfg["cache_dir"], self.base) / f"gan_human_{key}.npz"
        all_items = items + val_items
        all_keys = keys + [f"val|{n}" for n in val_names]
        if cache.is_file():
            arr = load_arrays(cache)
            feats = [arr[f"clip_{i}"] for i in range(len(all_keys))]
        else:
            feats = []
            from tqdm import tqdm

            for n, path, prof, (mi, sp) in tqdm(all_items, desc="reading human clips",
                                                disable=not (self.progress and self.rank == 0), mininterval=5):
                feats.append(features(path, prof, mi, sp))
            if self.rank == 0:
                save_arrays(cache, names=np.array(all_keys), **{f"clip_{i}": f for i, f in enumerate(feats)})
        W = self.model_cfg.window
        S = dom_h.n_slots
        human_train = WindowSet.from_clips(feats[:len(items)], keys, W, S, True)
        val = [(n, f) for n, f in zip(val_names, feats[len(items):])]
        rdir = resolve_config_path(self.cfg["robot_data"], self.base)
        clips, rnames = load_robot_clips(rdir, self.robot)
        if not clips:
            raise ConfigError(f"no robot clips (*/*/joints.csv) under {rdir}; run 'retargetkit robot-data' first",
                              self.cfg.get("_config_path"), "robot_data")
        dom_r = make_domain("robot", self.robot.intermediate.skeleton, self.model_cfg.pools, axes=self.robot.intermediate.axis)
        rfeats = [robot_clip_features(q, self.robot.joint_names, self.robot, dom_r).astype(np.float32) for q in clips]
        robot_train = WindowSet.from_clips(rfeats, rnames, W, dom_r.n_slots, False)
        return upper, {"human_train": human_train, "robot_train": robot_train, "val": val}

    def _batch(self, ws: WindowSet, key: str, B: int):
        x = torch.from_numpy(ws.sample(self.rng, B, float(self.cfg["train"]["reverse_p"]))).to(self.device)
        if key == "h":
            x = window_root(x, ws.n_slots, self.model_cfg.root)
        return self.setup.normalise(key, x)

    # -- one step ----------------------------------------------------------------------
    def train_step(self) -> dict[str, float]:
        s = self.setup
        B = int(self.cfg["train"]["batch"])
        x = {"h": self._batch(self.human_train, "h", B), "r": self._batch(self.robot_train, "r", B)}
        feasible = (lambda xr: s.feasible_robot(xr)[0]) if self.loss_cfg.cycle > 0 else None
        out = self.G(x["h"], x["r"], s.offsets["h"].expand(B, -1), s.offsets["r"].expand(B, -1), feasible)
        with torch.no_grad():
            pos = {"h": s.positions("h", x["h"]), "r": s.positions("r", x["r"])}
        pos["hh"] = s.positions("h", out["hh"])
        pos["rh"] = s.positions("h", out["rh"])
        pos["rr"] = s.positions("r", out["rr"])
        pos["hr"] = s.positions("r", out["hr"])
        pos["rr_proj"] = s.positions("r", out["rr"], project=True)
        if "hrh" in out:
            pos["hrh"] = s.positions("h", out["hrh"])
        if self.loss_cfg.rec3_on_retargeted:
            pos["hr_proj"] = s.positions("r", out["hr"], project=True)
        fake = {"hr": s.slot_positions("r", pos["hr"]), "rh": s.slot_positions("h", pos["rh"])}
        D = self.D.module if hasattr(self.D, "module") else self.D
        for p in D.parameters():
            p.requires_grad_(False)
        scores = {"hr": D.score("robot", fake["hr"]), "rh": D.score("human", fake["rh"])}
        excess = None
        if self.loss_cfg.limits > 0:
            qhr, _ = s.kin["r"].quats(s.denormalise("r", out["hr"]))
            qrr, _ = s.kin["r"].quats(s.denormalise("r", out["rr"]))
            excess = s.jmap.torch_limit_excess(qhr) + s.jmap.torch_limit_excess(qrr)
        coll = None
        if self.loss_cfg.collision > 0:
            if self._collision is None:
                from .collision import SelfCollision

                self._collision = SelfCollision(self.robot, self.robot.joint_names, 0.01, self.device)
            ang = s.feasible_robot(out["hr"])[1]  # (B, T, n) what the robot would execute
            coll = self._collision.cost(ang[:, ::4].reshape(-1, ang.shape[-1]))
        terms = generator_losses(self.loss_cfg, x, out, pos, s.ee, scores, self.model_cfg.fps, excess, coll)
        self._set_lr()
        self.opt_g.zero_grad(set_to_none=True)
        terms["total"].backward()
        self.opt_g.step()
        self._update_ema()
        for p in D.parameters():
            p.requires_grad_(True)
        real_h, real_r = s.slot_positions("h", pos["h"]), s.slot_positions("r", pos["r"])
        fake_h = self.pools["h"].query(fake["rh"].detach())
        fake_r = self.pools["r"].query(fake["hr"].detach())
        rh, fh, rr, fr = self.D(real_h, fake_h, real_r, fake_r)
        ld_h, ld_r = discriminator_loss(rh, fh), discriminator_loss(rr, fr)
        self.opt_d.zero_grad(set_to_none=True)
        (ld_h + ld_r).backward()
        self.opt_d.step()
        self.step += 1
        res = {k: float(v.detach()) for k, v in terms.items()}
        res["d_human"], res["d_robot"] = float(ld_h.detach()), float(ld_r.detach())
        return res

    def lr_at(self, step: int) -> float:
        """Learning rate of ``step``: constant, then (``train.lr_decay_start``: a fraction of
        ``train.steps``) linear down to ``lr_final`` x lr at the last step."""
        tc = self.cfg["train"]
        lr, start = float(tc["lr"]), tc.get("lr_decay_start")
        if start is None:
            return lr
        total = int(tc["steps"])
        s0 = float(start) * total
        if step <= s0 or total <= s0:
            return lr
        f = min(1.0, (step - s0) / (total - s0))
        return lr * (1.0 - (1.0 - float(tc.get("lr_final", 0.1))) * f)

    def _set_lr(self) -> None:
        lr = self.lr_at(self.step)
        for opt in (self.opt_g, self.opt_d):
            for g in opt.param_groups:
                g["lr"] = lr

    # -- weight averaging ----------------------------------------------------------------
    @torch.no_grad()
    def _update_ema(self) -> None:
        if self._ema is None:
            return
        d = min(self.ema_decay, (1.0 + self.step) / (10.0 + self.step))  # short warm-up
        for k, p in self.setup.G.named_parameters():
            self._ema[k].mul_(d).add_(p.detach(), alpha=1.0 - d)

    @contextlib.contextmanager
    def _averaged_weights(self):
        """G temporarily holds the averaged weights (no-op without ``train.ema``)."""
        if self._ema is None:
            yield
            return
        G = self.setup.G
        live = {k: p.detach().clone() for k, p in G.named_parameters()}
        with torch.no_grad():
            for k, p in G.named_parameters():
                p.copy_(self._ema[k])
        try:
            yield
        finally:
            with torch.no_grad():
                for k, p in G.named_parameters():
                    p.copy_(live[k])

    def _model_file(self, path: Path, meta: dict) -> None:
        """An inference-only model (G, averaged when ``train.ema``, + statistics)."""
        with self._averaged_weights():
            t = {k: v.detach().clone() for k, v in ckpt.module_state("G", self.setup.G).items()}
        for k, name in (("h", "human"), ("r", "robot")):
            m, sd = self.setup.stats[k]
            t[f"stats.{name}.mean"], t[f"stats.{name}.std"] = m, sd
        ckpt.save_model(path, t, dict(meta, weights=f"ema {self.ema_decay}" if self._ema is not None else "last"))

    # -- validation --------------------------------------------------------------------
    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        with self._averaged_weights():
            return self._validate()

    def _validate(self) -> dict[str, float]:
        s = self.setup
        self.G.eval()
        x, mask = s.clip_windows([f for _, f in self.val_clips])
        real = torch.tensor([j for j in s.dom_h.real_joints if j != 0], device=self.device)
        to_mm = 1000.0
        tot = {"cycle_mm": 0.0, "cycle_raw_mm": 0.0, "ae_mm": 0.0, "limb_cm": 0.0, "beyond": 0.0}
        nfr = 0.0
        for b in range(0, x.shape[0], 64):
            xb, mb = x[b:b + 64], mask[b:b + 64]
            p_h = s.positions("h", xb)
            xhr = s.human_to_robot(xb)
            xhr_f, _, beyond = s.feasible_robot(xhr)
            p_hrh = s.positions("h", s.robot_to_human(xhr_f))
            p_hrh_raw = s.positions("h", s.robot_to_human(xhr))
            B = xb.shape[0]
            z = s.G.human.encoder(xb, s.statics("h", B))
            p_hh = s.positions("h", s.G.human.decoder(z, s.statics("h", B)))
            err = lambda p: ((p[:, :, real] - p_h[:, :, real]).norm(dim=-1).mean(-1) * mb).sum()
            tot["cycle_mm"] += float(err(p_hrh)) * to_mm
            tot["cycle_raw_mm"] += float(err(p_hrh_raw)) * to_mm
            tot["ae_mm"] += float(err(p_hh)) * to_mm
            p_hr = s.kin["r"](s.denormalise("r", xhr_f))
            lr_h = s.ee["h"].limb_relative(p_h)
            lr_r = s.ee["r"].limb_relative(p_hr)
            d = (lr_r - lr_h).norm(dim=-1) * s.ee["h"].length  # metres at the human's scale
            tot["limb_cm"] += float((d.mean(-1) * mb).sum()) * 100.0
            tot["beyond"] += float(beyond) * float(mb.sum())
            nfr += float(mb.sum())
        self.G.train()
        return {k: v / max(nfr, 1.0) for k, v in tot.items()}

    # -- checkpoints -------------------------------------------------------------------
    def _meta(self) -> dict:
        s = self.setup
        meta = s.identity_meta()
        meta.update({
            "kind": "training",
            "step": self.step,
            "best_cycle_mm": self.best if math.isfinite(self.best) else None,
            "config": {k: v for k, v in self.cfg.items() if not k.startswith("_")},
            "loss": asdict(self.loss_cfg),
            "rng": {"numpy": self.rng.bit_generator.state},
            "human_windows": len(self.human_train),
            "robot_windows": len(self.robot_train),
        })
        return meta

    def _tensors(self, meta: dict) -> dict[str, torch.Tensor]:
        s = self.setup
        t: dict[str, torch.Tensor] = {}
        G = self.G.module if hasattr(self.G, "module") else self.G
        D = self.D.module if hasattr(self.D, "module") else self.D
        t.update(ckpt.module_state("G", G))
        t.update(ckpt.module_state("D", D))
        meta["optim_g"] = ckpt._flatten_optimizer("opt_g", self.opt_g, t)
        meta["optim_d"] = ckpt._flatten_optimizer("opt_d", self.opt_d, t)
        for k, name in (("h", "human"), ("r", "robot")):
            m, sd = s.stats[k]
            t[f"stats.{name}.mean"], t[f"stats.{name}.std"] = m, sd
        t["rng.torch"] = torch.get_rng_state()
        if self._ema is not None:
            t.update({f"ema.G.{k}": v for k, v in self._ema.items()})
        return t

    def save(self, final: bool = False) -> Path:
        if self.rank != 0:
            return self.run_dir
        meta = self._meta()
        tensors = self._tensors(meta)
        d = self.run_dir / "checkpoints"
        numbered = d / f"step_{self.step:07d}.safetensors"
        ckpt.save(numbered, tensors, meta)
        ckpt.save(d / "last.safetensors", tensors, meta)
        self._model_file(self.run_dir / "model.safetensors", meta)
        keep = int(self.cfg["checkpoint"]["keep"])
        old = sorted(d.glob("step_*.safetensors"))[:-keep] if keep > 0 else []
        for p in old:
            p.unlink(missing_ok=True)
            p.with_suffix(".json").unlink(missing_ok=True)
        return numbered

    def _restore(self, tensors, meta, path: str) -> None:
        check_identity(meta, self.robot, path)
        s = self.setup
        ckpt.load_module_state("G", self.G, tensors, path)
        ckpt.load_module_state("D", self.D, tensors, path)
        if self._ema is not None:
            for k, p in self.setup.G.named_parameters():
                e = tensors.get(f"ema.G.{k}")
                self._ema[k] = (e if e is not None else p.detach()).to(p.device, p.dtype).clone()
        ckpt._unflatten_optimizer("opt_g", tensors, meta["optim_g"], self.opt_g)
        ckpt._unflatten_optimizer("opt_d", tensors, meta["optim_d"], self.opt_d)
        s.set_stats("h", tensors["stats.human.mean"].cpu().numpy(), tensors["stats.human.std"].cpu().numpy())
        s.set_stats("r", tensors["stats.robot.mean"].cpu().numpy(), tensors["stats.robot.std"].cpu().numpy())
        torch.set_rng_state(tensors["rng.torch"].cpu().to(torch.uint8))
        self.rng.bit_generator.state = meta["rng"]["numpy"]
        self.step = int(meta["step"])
        self.best = meta.get("best_cycle_mm") or math.inf
        if self.rank > 0:
            # the checkpoint holds rank 0's random state: the other ranks draw their own windows
            self.rng.bit_generator.state = np.random.default_rng([self.seed, self.rank, self.step]).bit_generator.state
            torch.manual_seed(self.seed + 1000003 * self.rank + self.step)

    # -- loop --------------------------------------------------------------------------
    def run(self, steps: int | None = None) -> dict:
        from tqdm import tqdm

        tc = self.cfg["train"]
        total = int(tc["steps"]) if steps is None else self.step + int(steps)
        v_every = int(self.cfg["validate"]["every"])
        c_every = int(self.cfg["checkpoint"]["every"])
        l_every = int(self.cfg["log"]["every"])
        max_min = tc.get("max_minutes")
        B = int(tc["batch"])
        t_start = time.time()
        rank0 = self.rank == 0
        train_csv = self.run_dir / "train.csv"
        val_csv = self.run_dir / "val.csv"
        cols = ["step", "wall_s", "windows_per_s", "total", "rec1", "rec2", "rec3", "ltc", "adv", "ee", "limb",
                "d_human", "d_robot", "limits", "cycle", "collision"]
        new_file = not train_csv.exists() or self.step == 0
        if rank0 and not new_file:  # only rank 0 writes the logs
            # a resumed run: keep the rows up to this step, under the current header
            with open(train_csv, newline="") as f:
                rows = list(csv.reader(f))
            old = rows[0] if rows else cols
            kept = [dict(zip(old, r)) for r in rows[1:] if r and r[0].isdigit() and int(r[0]) <= self.step]
            with open(train_csv, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(cols)
                for r in kept:
                    w.writerow([r.get(c, "") for c in cols])
        f_train = open(train_csv, "w" if new_file else "a", newline="") if rank0 else open(os.devnull, "w")
        w_train = csv.writer(f_train)
        if new_file:
            w_train.writerow(cols)
        vcols = ["step", "wall_s", "cycle_mm", "cycle_raw_mm", "ae_mm", "limb_cm", "beyond"]
        if rank0 and (not val_csv.exists() or self.step == 0):
            with open(val_csv, "w", newline="") as f:
                csv.writer(f).writerow(vcols)
        interactive = sys.stderr.isatty()
        bar = tqdm(total=total, initial=self.step, desc="train", disable=not (self.progress and rank0),
                   mininterval=1 if interactive else 60, dynamic_ncols=True)
        acc: dict[str, float] = {}
        n_acc = 0
        t_log = time.time()
        last_val = {}
        wall0 = self._wall_offset()
        if self.step == 0 and rank0:
            last_val = self._validate_and_log(val_csv, wall0 + time.time() - t_start)
        try:
            while self.step < total:
                r = self.train_step()
                for k, v in r.items():
                    acc[k] = acc.get(k, 0.0) + v
                n_acc += 1
                bar.update(1)
                self.last_losses = r
                if self.step % l_every == 0:
                    dt = time.time() - t_log
                    row = self._mean_over_ranks({k: v / n_acc for k, v in acc.items()})
                    wps = 2 * B * n_acc * self.world / max(dt, 1e-9)  # windows of both domains, every rank
                    if rank0:
                        w_train.writerow([self.step, f"{wall0 + time.time() - t_start:.1f}", f"{wps:.1f}"]
                                         + [f"{row.get(c, float('nan')):.6g}" for c in cols[3:]])
                        f_train.flush()
                        bar.set_postfix(loss=f"{row['total']:.3f}", wps=f"{wps:.0f}",
                                        cycle_mm=f"{last_val.get('cycle_mm', float('nan')):.1f}", refresh=interactive)
                    acc, n_acc, t_log = {}, 0, time.time()
                if self.step % v_every == 0 and rank0:
                    last_val = self._validate_and_log(val_csv, wall0 + time.time() - t_start)
                if self.step % c_every == 0:
                    self.save()
                if max_min and self._agree(time.time() - t_start > 60 * float(max_min)):
                    break
        finally:
            f_train.close()
            bar.close()
        if rank0:
            self.save()
            self.plot()
        return last_val

    def _mean_over_ranks(self, row: dict[str, float]) -> dict[str, float]:
        """The logged losses: means over the ranks (every rank calls this at the same steps)."""
        if self.world <= 1:
            return row
        import torch.distributed as dist

        keys = sorted(row)
        t = torch.tensor([row[k] for k in keys], dtype=torch.float64, device=self.device)
        dist.all_reduce(t)
        return dict(zip(keys, (t / self.world).tolist()))

    def _agree(self, flag: bool) -> bool:
        """Rank 0's decision on every rank (stopping on time: every rank stops at the same step)."""
        if self.world <= 1:
            return flag
        import torch.distributed as dist

        t = torch.tensor([1 if flag else 0], dtype=torch.int32, device=self.device)
        dist.broadcast(t, 0)
        return bool(t.item())

    def _wall_offset(self) -> float:
        """Seconds of training already done (for resumed runs), from the last train.csv row."""
        p = self.run_dir / "train.csv"
        if self.step == 0 or not p.exists():
            return 0.0
        try:
            rows = list(csv.reader(open(p)))
            return float(rows[-1][1]) if len(rows) > 1 else 0.0
        except (ValueError, IndexError, OSError):
            return 0.0

    def _validate_and_log(self, val_csv: Path, wall: float) -> dict:
        v = self.validate()
        with open(val_csv, "a", newline="") as f:
            csv.writer(f).writerow([self.step, f"{wall:.1f}"] + [f"{v[k]:.6g}" for k in
                                                                 ("cycle_mm", "cycle_raw_mm", "ae_mm", "limb_cm", "beyond")])
        if v["cycle_mm"] < self.best:
            self.best = v["cycle_mm"]
            if self.step > 0:
                meta = self._meta()
                tensors = self._tensors(meta)
                ckpt.save(self.run_dir / "checkpoints" / "best_train.safetensors", tensors, meta)
                self._model_file(self.run_dir / "best.safetensors", meta)
        self.plot()
        return v

    def plot(self) -> None:
        try:
            from .plots import plot_run

            plot_run(self.run_dir)
        except Exception as e:  # plotting must never stop training
            print(f"warning: could not plot losses: {e}", file=sys.stderr)


def announce(trainer: Trainer, cfg: dict, resume: bool, extra: str = "") -> None:
    """Rank 0: ``config.json`` in the run folder and the one-line start message."""
    with open(trainer.run_dir / "config.json", "w") as f:
        json.dump({k: v for k, v in cfg.items() if not k.startswith("_")}, f, indent=1)
    print(f"training {cfg['name']} on {trainer.device}{extra}: {len(trainer.human_train)} human windows, "
          f"{len(trainer.robot_train)} robot windows, {len(trainer.val_clips)} validation clips; "
          f"run folder {trainer.run_dir}" + (f" (resumed at step {trainer.step})" if resume else ""), flush=True)


def train_from_config(path: str | Path, resume: bool = False, overrides: Sequence[str] = (), progress: bool = True) -> dict:
    """``retargetkit train``; under torchrun (``WORLD_SIZE`` > 1) one process of a DDP run (:mod:`.distributed`)."""
    from .distributed import env_world, train_distributed

    cfg = load_config(path, overrides)
    env = env_world()
    if env is not None:
        trainer, v = train_distributed(cfg, env, resume=resume, progress=progress)
    else:
        trainer = Trainer(cfg, resume=resume, progress=progress)
        announce(trainer, cfg, resume)
        v = trainer.run()
    if v:  # rank 0's last validation
        print(f"step {trainer.step}: cycle {v['cycle_mm']:.1f} mm, autoencoding {v['ae_mm']:.1f} mm, "
              f"limb-relative ee {v['limb_cm']:.1f} cm, beyond limits {100 * v['beyond']:.2f} %", flush=True)
    return v
