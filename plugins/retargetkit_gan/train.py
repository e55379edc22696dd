"""``retargetkit train CONFIG.yaml [--resume] [--set KEY=VALUE]`` (see ``examples/gan/train.yaml``).

One process, or one worker of a multi-process run when started by torchrun
(``torchrun --standalone --nproc_per_node=N -m retargetkit.cli train CONFIG.yaml``,
:mod:`.distributed`). The training itself: :mod:`.training` (config, data, the
trainer and its loop, schedule, weight averaging, validation, logs, checkpoints).

Outputs in the run folder: ``config.json``, ``train.csv`` (losses), ``val.csv``,
``losses.png``, ``checkpoints/last.safetensors`` (+ numbered ones, + ``.json``
metadata), ``model.safetensors`` (inference copy of the last) and
``best.safetensors`` (lowest validation cycle error).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Sequence

from .distributed import Env, check_consistent, env_world, pick, process_group, wrap, write_report
from .training.config import TrainConfig, load_config
from .training.trainer import Trainer


def announce(trainer: Trainer, cfg: TrainConfig, resume: bool, extra: str = "") -> None:
    """Rank 0: ``config.json`` in the run folder and the one-line start message."""
    with open(trainer.run_dir / "config.json", "w") as f:
        json.dump(cfg.to_dict(), f, indent=1)
    print(f"training {cfg.name} on {trainer.device}{extra}: {len(trainer.human_train)} human windows, "
          f"{len(trainer.robot_train)} robot windows, {len(trainer.val_clips)} validation clips; "
          f"run folder {trainer.run_dir}" + (f" (resumed at step {trainer.step})" if resume else ""), flush=True)


def train_distributed(cfg: TrainConfig, env: Env, resume: bool = False, progress: bool = True):
    """One torchrun worker: process group, Trainer, DDP, the loop, clean-up. Returns ``(trainer, rank 0's
    last validation or {})``."""
    device, backend = pick(cfg.train.device, env)
    with process_group(env, backend, device):
        trainer = Trainer(cfg, resume=resume, progress=progress, rank=env.rank, world=env.world, device=device)
        wrap(trainer)
        check_consistent(trainer)
        if env.rank == 0:
            announce(trainer, cfg, resume, extra=f", {env.world} processes ({backend}), "
                                                 f"global batch {int(cfg.train.batch) * env.world}")
        v = trainer.run()
        write_report(trainer, v)
        print(f"rank {env.rank}/{env.world}: finished at step {trainer.step}", file=sys.stderr, flush=True)
    return trainer, v


def train_from_config(path: str | Path, resume: bool = False, overrides: Sequence[str] = (), progress: bool = True) -> dict:
    """``retargetkit train``; under torchrun (``WORLD_SIZE`` > 1) one process of a DDP run."""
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
