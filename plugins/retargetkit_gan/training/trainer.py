"""The trainer: one training step, and the loop with its logs, validation and checkpoints.

One step: sample a batch of windows per domain, run every translation
(:meth:`Generators.forward`), the G step with the discriminators frozen, then
the D step on detached fakes from a history pool (:mod:`.history`). Every
``validate.every`` steps, :mod:`.validation` on held-out clips; every
``checkpoint.every`` steps, :mod:`.state`. Deterministic for a fixed seed on one
device.

Multi-process: :class:`Trainer` keeps its modules in ``self.G`` / ``self.D``
and calls each once per step (G: one forward; D step: one forward), so that
:mod:`retargetkit_gan.distributed` can wrap both in ``DistributedDataParallel``;
per-rank seeds, rank 0 validates, logs and saves, every rank runs the same steps.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from retargetkit.errors import CheckpointError, ConfigError

from .. import checkpoint as ckpt
from ..distributed import agree, mean_over_ranks, pick_device, rank0_first
from ..losses import discriminator_loss, generator_losses, root_motion
from ..model import GANSetup, window_root
from . import state
from .config import TrainConfig
from .datasets import TrainingData, load_training_data
from .ema import WeightAverage
from .history import HistoryPool
from .logs import RunLogs, wall_offset
from .schedule import learning_rate, set_learning_rate


class Trainer:
    """``datasets``: the training data already built (:class:`~.datasets.TrainingData` or its mapping),
    instead of reading it as ``cfg`` says; ``device``: instead of ``train.device``."""

    def __init__(self, cfg: TrainConfig, resume: bool = False, progress: bool = True, rank: int = 0, world: int = 1,
                 datasets: TrainingData | Mapping[str, Any] | None = None, device: str | torch.device | None = None):
        from retargetkit.robots.bundle import get_robot

        self.cfg = cfg
        self.rank, self.world = rank, world
        self.progress = progress
        self.run_dir = Path(cfg.run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        tc = cfg.train
        if tc.threads:
            torch.set_num_threads(int(tc.threads))
        self.device = pick_device(tc.device) if device is None else torch.device(device)
        self.seed = int(tc.seed)
        seed = self.seed + rank
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.model_cfg = cfg.model
        self.loss_cfg = cfg.loss
        self.robot = get_robot(cfg.robot)
        self.step = 0
        last = self.run_dir / "checkpoints" / "last.safetensors"
        saved = None
        if resume:
            if not last.is_file():
                raise CheckpointError(f"{last}: nothing to resume (no checkpoint in {self.run_dir})")
            saved = ckpt.load(last, self.device)
        if datasets is not None:
            data = datasets if isinstance(datasets, TrainingData) else TrainingData.from_mapping(datasets)
        else:
            with rank0_first():  # rank 0 writes the feature cache, the others then read it
                data = load_training_data(cfg, self.robot, saved[1] if saved else None, progress, rank == 0)
        self.upper = data.upper
        self.setup = GANSetup(self.robot, self.upper, self.model_cfg, self.device)
        s = self.setup
        self.source_skeleton = data.source
        self._hands = None  # the hand orientation term's tables, built on first use
        self.human_train = data.human_train
        self.robot_train = data.robot_train
        self.val_clips = data.val
        if not len(self.human_train) or not len(self.robot_train):
            raise ConfigError(f"no training windows (human {len(self.human_train)}, robot {len(self.robot_train)})")
        if saved is None:
            s.set_stats("h", *self.human_train.stats())
            s.set_stats("r", *self.robot_train.stats())
        self.G, self.D = s.G, s.D
        self.opt_g = torch.optim.Adam(self.G.parameters(), lr=tc.lr, betas=tuple(tc.betas))
        self.opt_d = torch.optim.Adam(self.D.parameters(), lr=tc.lr, betas=tuple(tc.betas))
        self.pools = {"h": HistoryPool(int(tc.history), self.rng), "r": HistoryPool(int(tc.history), self.rng)}
        self.best = math.inf
        self._collision = None  # the self-collision term's geometry, built on first use
        self.last_losses: dict[str, float] = {}  # of the last step, this rank
        # validation, model.safetensors and best.safetensors use the averaged weights
        self.ema = WeightAverage(s.G, float(tc.ema)) if tc.ema > 0 else None
        if saved is not None:
            state.restore(self, *saved, str(last))

    def _orient_term(self, x, out):
        """``loss.orient``: the executable x_hr's hands against x_h's, x_r's against x_rh's."""
        s = self.setup
        if self._hands is None:
            from ..hands import TorchHands, hand_terms

            edges, status = (hand_terms(s, self.robot, self.source_skeleton) if self.source_skeleton is not None
                             else (None, "the training data names no source skeleton"))
            if edges is None:
                raise ConfigError(f"loss.orient: no hand orientation term for this model ({status})", self.cfg.source)
            self._hands = TorchHands(s, edges)
        th = self._hands
        quats = lambda key, f: s.kin[key].quats(s.denormalise(key, f))[0]
        with torch.no_grad():
            target_h = th.targets(quats("h", x["h"]))
            real_r = th.robot(quats("r", x["r"]))
        hr = th.robot(s.kin["r"].project(quats("r", out["hr"])))
        rh = th.targets(quats("h", out["rh"]))
        return th.cost(hr, target_h).mean() + th.cost(real_r, rh).mean()

    def _root_term(self, x, out):
        """``loss.root``: x_hr's root motion against x_h's, x_rh's against x_r's (per leg length)."""
        s = self.setup
        leg_h, leg_r = s.leg_length("h"), s.leg_length("r")
        return (root_motion(s.root_channels("r", out["hr"]), leg_r, s.root_channels("h", x["h"]), leg_h)
                + root_motion(s.root_channels("h", out["rh"]), leg_h, s.root_channels("r", x["r"]), leg_r))

    def _batch(self, ws, key: str, B: int):
        x = torch.from_numpy(ws.sample(self.rng, B, float(self.cfg.train.reverse_p))).to(self.device)
        if key == "h":
            x = window_root(x, ws.n_slots, self.model_cfg.root)
        return self.setup.normalise(key, x)

    # -- one step ----------------------------------------------------------------------
    def train_step(self) -> dict[str, float]:
        s = self.setup
        B = int(self.cfg.train.batch)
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
                from ..collision import SelfCollision

                self._collision = SelfCollision(self.robot, self.robot.joint_names, 0.01, self.device)
            ang = s.feasible_robot(out["hr"])[1]  # (B, T, n) what the robot would execute
            coll = self._collision.cost(ang[:, ::4].reshape(-1, ang.shape[-1]))
        orient = self._orient_term(x, out) if self.loss_cfg.orient > 0 else None
        root = self._root_term(x, out) if self.loss_cfg.root > 0 and self.model_cfg.whole else None
        terms = generator_losses(self.loss_cfg, x, out, pos, s.ee, scores, self.model_cfg.fps, excess, coll, orient,
                                 root)
        set_learning_rate((self.opt_g, self.opt_d), self.lr_at(self.step))
        self.opt_g.zero_grad(set_to_none=True)
        terms["total"].backward()
        self.opt_g.step()
        if self.ema is not None:
            self.ema.update(self.step)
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
        """Learning rate of ``step`` (:func:`.schedule.learning_rate`)."""
        return learning_rate(step, self.cfg.train)

    def averaged_weights(self):
        """G temporarily holds the averaged weights (no-op without ``train.ema``)."""
        return self.ema.applied() if self.ema is not None else contextlib.nullcontext()

    # -- validation and checkpoints -------------------------------------------------------
    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        from .validation import validation_errors

        with self.averaged_weights():
            return validation_errors(self.setup, [f for _, f in self.val_clips], self.G)

    def save(self, final: bool = False) -> Path:
        """Rank 0: the checkpoints and the model file (:func:`.state.save_run`)."""
        if self.rank != 0:
            return self.run_dir
        return state.save_run(self)

    # -- loop --------------------------------------------------------------------------
    def run(self, steps: int | None = None) -> dict:
        """Train to ``train.steps`` (or ``steps`` more); rank 0's last validation."""
        from tqdm import tqdm

        tc = self.cfg.train
        total = int(tc.steps) if steps is None else self.step + int(steps)
        v_every = int(self.cfg.validate.every)
        c_every = int(self.cfg.checkpoint.every)
        l_every = int(self.cfg.log.every)
        max_min = tc.max_minutes
        B = int(tc.batch)
        t_start = time.time()
        rank0 = self.rank == 0
        logs = RunLogs(self.run_dir, self.step, writer=rank0)
        interactive = sys.stderr.isatty()
        bar = tqdm(total=total, initial=self.step, desc="train", disable=not (self.progress and rank0),
                   mininterval=1 if interactive else 60, dynamic_ncols=True)
        acc: dict[str, float] = {}
        n_acc = 0
        t_log = time.time()
        last_val = {}
        wall0 = wall_offset(self.run_dir, self.step)
        if self.step == 0 and rank0:
            last_val = self._validate_and_log(logs, wall0 + time.time() - t_start)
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
                    row = mean_over_ranks({k: v / n_acc for k, v in acc.items()}, self.world, self.device)
                    wps = 2 * B * n_acc * self.world / max(dt, 1e-9)  # windows of both domains, every rank
                    if rank0:
                        logs.losses(self.step, wall0 + time.time() - t_start, wps, row)
                        bar.set_postfix(loss=f"{row['total']:.3f}", wps=f"{wps:.0f}",
                                        cycle_mm=f"{last_val.get('cycle_mm', float('nan')):.1f}", refresh=interactive)
                    acc, n_acc, t_log = {}, 0, time.time()
                if self.step % v_every == 0 and rank0:
                    last_val = self._validate_and_log(logs, wall0 + time.time() - t_start)
                if self.step % c_every == 0:
                    self.save()
                if max_min and agree(time.time() - t_start > 60 * float(max_min), self.world, self.device):
                    break
        finally:
            logs.close()
            bar.close()
        if rank0:
            self.save()
            self.plot()
        return last_val

    def _validate_and_log(self, logs: RunLogs, wall: float) -> dict:
        v = self.validate()
        logs.validation(self.step, wall, v)
        if v["cycle_mm"] < self.best:
            self.best = v["cycle_mm"]
            if self.step > 0:
                state.save_best(self)
        self.plot()
        return v

    def plot(self) -> None:
        try:
            from ..plots import plot_run

            plot_run(self.run_dir)
        except Exception as e:  # plotting must never stop training
            print(f"warning: could not plot losses: {e}", file=sys.stderr)
