"""Checkpoints: safetensors tensors + JSON metadata in the file header (and a readable ``.json`` beside it).

Never pickle: tensors go through ``safetensors``, everything else is JSON
(``format``, robot name, both skeletons with their hashes, normalisation
statistics, the training config, optimiser hyper-parameters, RNG states).

Tensor keys: ``G.*`` (generators), ``D.*`` (discriminators), ``opt_g.*`` /
``opt_d.*`` (Adam state), ``stats.<domain>.mean|std``, ``rng.torch``. An
inference model (:func:`export_model`) holds only ``G.*`` and ``stats.*``.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from retargetkit.errors import CheckpointError

FORMAT = "retargetkit-gan/1"


def skeleton_hash(skeleton, axes=None, robot_joint=None) -> str:
    """Short stable hash of a skeleton's joint names, parents, offsets (and robot axes/joints)."""
    d = {
        "names": list(skeleton.names),
        "parents": list(skeleton.parents),
        "offsets": np.round(np.asarray(skeleton.offsets, dtype=np.float64), 4).tolist(),
    }
    if axes is not None:
        d["axes"] = np.round(np.asarray(axes, dtype=np.float64), 5).tolist()
    if robot_joint is not None:
        d["robot_joint"] = list(robot_joint)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _flatten_optimizer(prefix: str, opt: torch.optim.Optimizer, tensors: dict) -> dict:
    sd = opt.state_dict()
    for idx, st in sd["state"].items():
        for k, v in st.items():
            t = v if torch.is_tensor(v) else torch.tensor(v)
            tensors[f"{prefix}.state.{idx}.{k}"] = t.detach().reshape(-1).clone().cpu().contiguous()
    return {"param_groups": sd["param_groups"]}


def _unflatten_optimizer(prefix: str, tensors: Mapping[str, torch.Tensor], meta: Mapping, opt: torch.optim.Optimizer):
    state: dict[int, dict[str, torch.Tensor]] = {}
    ref = opt.state_dict()
    shapes = {}
    params = [p for g in opt.param_groups for p in g["params"]]
    for i, p in enumerate(params):
        shapes[i] = p.shape
    for key, v in tensors.items():
        if not key.startswith(prefix + ".state."):
            continue
        idx, name = key[len(prefix) + 7:].split(".", 1)
        i = int(idx)
        t = v.reshape(shapes[i]) if name != "step" else v.reshape(())
        state.setdefault(i, {})[name] = t
    opt.load_state_dict({"state": state, "param_groups": meta.get("param_groups", ref["param_groups"])})


def save(path: str | Path, tensors: Mapping[str, torch.Tensor], meta: Mapping[str, Any]) -> None:
    """Write atomically: ``path`` (safetensors) and ``path.with_suffix('.json')``."""
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    meta_json = json.dumps(meta, default=_json_default)
    save_file({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, str(tmp),
              metadata={"format": FORMAT, "meta": meta_json})
    os.replace(tmp, path)
    side = path.with_suffix(".json")
    tmpj = side.with_name(side.name + ".tmp")
    tmpj.write_text(json.dumps(meta, indent=1, default=_json_default))
    os.replace(tmpj, side)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.generic,)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def load(path: str | Path, device: str | torch.device = "cpu") -> tuple[dict[str, torch.Tensor], dict]:
    """Tensors and metadata; any problem is a one-line :class:`CheckpointError`."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    try:
        with safe_open(str(path), framework="pt", device=str(device)) as f:
            header = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except CheckpointError:
        raise
    except Exception as e:  # SafetensorError, OSError, ...
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"{path}: not a valid safetensors checkpoint ({first})") from None
    if header.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a retargetkit GAN checkpoint (format {header.get('format')!r}, expected {FORMAT!r})")
    try:
        meta = json.loads(header["meta"])
    except (KeyError, ValueError) as e:
        raise CheckpointError(f"{path}: checkpoint metadata is unreadable ({type(e).__name__})") from None
    return tensors, meta


def module_state(prefix: str, module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {f"{prefix}.{k}": v for k, v in module.state_dict().items()}


def load_module_state(prefix: str, module: torch.nn.Module, tensors: Mapping[str, torch.Tensor], path="") -> None:
    sd = {k[len(prefix) + 1:]: v for k, v in tensors.items() if k.startswith(prefix + ".")}
    try:
        module.load_state_dict(sd, strict=True)
    except RuntimeError as e:
        raise CheckpointError(f"{path}: weights do not fit this network ({str(e).splitlines()[0]})") from None


def save_model(dst: str | Path, tensors: Mapping[str, torch.Tensor], meta: Mapping[str, Any]) -> None:
    """An inference-only model file: the generators and statistics of ``tensors``, no optimiser or RNG state."""
    keep = {k: v for k, v in tensors.items() if k.startswith(("G.", "stats."))}
    meta = {k: v for k, v in meta.items() if k not in ("optim_g", "optim_d", "rng")}
    save(dst, keep, dict(meta, kind="model"))


def export_model(src: str | Path, dst: str | Path) -> None:
    """An inference-only copy of a training checkpoint (generators and statistics)."""
    save_model(dst, *load(src))


__all__ = ["save", "load", "save_model", "export_model", "skeleton_hash", "module_state", "load_module_state",
           "_flatten_optimizer", "_unflatten_optimizer", "FORMAT"]
