"""The run's checkpoint files: what a training checkpoint holds, writing it, and resuming from it.

``checkpoints/last.safetensors`` (+ numbered ones, the last ``checkpoint.keep``; each with its
``.json``), ``model.safetensors`` (inference copy: G, averaged with ``train.ema``, and the
statistics), ``checkpoints/best_train.safetensors`` and ``best.safetensors`` (lowest validation
cycle error). Tensors: ``G.*``, ``D.*``, ``opt_g.*``, ``opt_d.*``, ``stats.*``, ``rng.torch``,
``ema.G.*``; the metadata: the model's identity, step, best error, config, losses and RNG state.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

import numpy as np
import torch

from .. import checkpoint as ckpt
from ..model import check_identity

if TYPE_CHECKING:
    from .trainer import Trainer

STATS = (("h", "human"), ("r", "robot"))


def _unwrap(m):
    return m.module if hasattr(m, "module") else m


def training_meta(tr: "Trainer") -> dict:
    meta = tr.setup.identity_meta()
    meta.update({
        "kind": "training",
        "step": tr.step,
        "best_cycle_mm": tr.best if math.isfinite(tr.best) else None,
        "config": tr.cfg.to_dict(),
        "loss": asdict(tr.loss_cfg),
        "rng": {"numpy": tr.rng.bit_generator.state},
        "human_windows": len(tr.human_train),
        "robot_windows": len(tr.robot_train),
    })
    return meta


def _stats_tensors(tr: "Trainer") -> dict[str, torch.Tensor]:
    t = {}
    for k, name in STATS:
        m, sd = tr.setup.stats[k]
        t[f"stats.{name}.mean"], t[f"stats.{name}.std"] = m, sd
    return t


def training_tensors(tr: "Trainer", meta: dict) -> dict[str, torch.Tensor]:
    """Every tensor of a training checkpoint (records the optimisers' groups in ``meta``)."""
    t: dict[str, torch.Tensor] = {}
    t.update(ckpt.module_state("G", _unwrap(tr.G)))
    t.update(ckpt.module_state("D", _unwrap(tr.D)))
    meta["optim_g"] = ckpt._flatten_optimizer("opt_g", tr.opt_g, t)
    meta["optim_d"] = ckpt._flatten_optimizer("opt_d", tr.opt_d, t)
    t.update(_stats_tensors(tr))
    t["rng.torch"] = torch.get_rng_state()
    if tr.ema is not None:
        t.update(tr.ema.tensors())
    return t


def save_model_file(tr: "Trainer", path: Path, meta: dict) -> None:
    """An inference-only model (G, averaged when ``train.ema``, + statistics)."""
    with tr.averaged_weights():
        t = {k: v.detach().clone() for k, v in ckpt.module_state("G", tr.setup.G).items()}
    t.update(_stats_tensors(tr))
    ckpt.save_model(path, t, dict(meta, weights=f"ema {tr.ema.decay}" if tr.ema is not None else "last"))


def save_run(tr: "Trainer") -> Path:
    """The numbered and the last checkpoint and the model file; older numbered ones removed."""
    meta = training_meta(tr)
    tensors = training_tensors(tr, meta)
    d = tr.run_dir / "checkpoints"
    numbered = d / f"step_{tr.step:07d}.safetensors"
    ckpt.save(numbered, tensors, meta)
    ckpt.save(d / "last.safetensors", tensors, meta)
    save_model_file(tr, tr.run_dir / "model.safetensors", meta)
    keep = int(tr.cfg.checkpoint.keep)
    old = sorted(d.glob("step_*.safetensors"))[:-keep] if keep > 0 else []
    for p in old:
        p.unlink(missing_ok=True)
        p.with_suffix(".json").unlink(missing_ok=True)
    return numbered


def save_best(tr: "Trainer") -> None:
    meta = training_meta(tr)
    tensors = training_tensors(tr, meta)
    ckpt.save(tr.run_dir / "checkpoints" / "best_train.safetensors", tensors, meta)
    save_model_file(tr, tr.run_dir / "best.safetensors", meta)


def restore(tr: "Trainer", tensors: Mapping[str, torch.Tensor], meta: Mapping, path: str) -> None:
    """Weights, averages, optimisers, statistics, RNG states, step and best error from a training checkpoint."""
    check_identity(meta, tr.robot, path)
    s = tr.setup
    ckpt.load_module_state("G", tr.G, tensors, path)
    ckpt.load_module_state("D", tr.D, tensors, path)
    if tr.ema is not None:
        tr.ema.load(tensors)
    ckpt._unflatten_optimizer("opt_g", tensors, meta["optim_g"], tr.opt_g)
    ckpt._unflatten_optimizer("opt_d", tensors, meta["optim_d"], tr.opt_d)
    for k, name in STATS:
        s.set_stats(k, tensors[f"stats.{name}.mean"].cpu().numpy(), tensors[f"stats.{name}.std"].cpu().numpy())
    torch.set_rng_state(tensors["rng.torch"].cpu().to(torch.uint8))
    tr.rng.bit_generator.state = meta["rng"]["numpy"]
    tr.step = int(meta["step"])
    tr.best = meta.get("best_cycle_mm") or math.inf
    if tr.rank > 0:
        # the checkpoint holds rank 0's random state: the other ranks draw their own windows
        tr.rng.bit_generator.state = np.random.default_rng([tr.seed, tr.rank, tr.step]).bit_generator.state
        torch.manual_seed(tr.seed + 1000003 * tr.rank + tr.step)
