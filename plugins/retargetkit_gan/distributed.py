"""Multi-process training: ``torch.distributed`` + ``DistributedDataParallel``, launched by torchrun.

The ordinary command, started by torchrun, trains on every process::

    torchrun --standalone --nproc_per_node=2 -m retargetkit.cli train CONFIG.yaml [--resume] [--set ...]
    torchrun --standalone --nproc_per_node=2 $(which retargetkit) train CONFIG.yaml   # the same

:func:`retargetkit_gan.train.train_from_config` sees torchrun's ``RANK`` /
``WORLD_SIZE`` / ``LOCAL_RANK`` (world > 1) and runs one worker with the helpers
here (this module knows nothing of the trainer but its attributes). Per process:

* the process group: ``nccl`` with device ``cuda:LOCAL_RANK`` when the
  config's device is CUDA (``auto`` with a GPU), else ``gloo`` on the CPU;
  torn down at the end, also on an error or Ctrl-C (SIGTERM from torchrun
  becomes ``SystemExit`` so the same clean-up runs);
* the :class:`~retargetkit_gan.training.trainer.Trainer` with its rank and world: seed
  ``seed + rank`` (different windows per process), rank 0 reads the data
  first (and writes the feature cache), the others then read the cache;
* G and D wrapped in ``DistributedDataParallel`` (rank 0's weights broadcast at
  wrap time; gradients averaged in every backward). G has parameters no loss
  reaches (the last static-encoder layer), hence ``find_unused_parameters``;
* a check that every rank holds the same statistics, data sizes and step
  (the same checkpoint on ``--resume``); refused otherwise.

``train.batch`` stays per process: the global batch is ``batch x world``.
Validation, logs and checkpoints are rank 0's; every rank runs the same
steps (``max_minutes`` is rank 0's decision, broadcast each step) and the
logged losses are means over the ranks.

``RETARGETKIT_GAN_RANK_REPORT=DIR`` (a check, used by the tests): each rank
writes ``DIR/rank<r>.json`` at the end with digests of its G/D weights and
statistics.
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import json
import os
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Mapping

import torch

from retargetkit.errors import ConfigError

REPORT_ENV = "RETARGETKIT_GAN_RANK_REPORT"
TIMEOUT_ENV = "RETARGETKIT_GAN_DIST_TIMEOUT_MIN"  # collective timeout (rank 0 validating / reading data), default 60


@dataclass(frozen=True)
class Env:
    rank: int
    world: int
    local_rank: int


def env_world() -> Env | None:
    """torchrun's ``RANK`` / ``WORLD_SIZE`` / ``LOCAL_RANK`` when there are several processes, else None."""
    try:
        world = int(os.environ.get("WORLD_SIZE", "1"))
    except ValueError:
        return None
    if world <= 1 or "RANK" not in os.environ:
        return None
    rank = int(os.environ["RANK"])
    return Env(rank, world, int(os.environ.get("LOCAL_RANK", rank)))


def active() -> bool:
    import torch.distributed as dist

    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


@contextlib.contextmanager
def rank0_first() -> Iterator[None]:
    """Rank 0 runs the block first (e.g. writes a cache), the other ranks after it; no-op alone."""
    import torch.distributed as dist

    if not active():
        yield
        return
    if dist.get_rank() != 0:
        dist.barrier()
    yield
    if dist.get_rank() == 0:
        dist.barrier()


def mean_over_ranks(row: dict[str, float], world: int, device: torch.device) -> dict[str, float]:
    """The means of ``row`` over the ranks (every rank calls this at the same steps); ``row`` alone."""
    if world <= 1:
        return row
    import torch.distributed as dist

    keys = sorted(row)
    t = torch.tensor([row[k] for k in keys], dtype=torch.float64, device=device)
    dist.all_reduce(t)
    return dict(zip(keys, (t / world).tolist()))


def agree(flag: bool, world: int, device: torch.device) -> bool:
    """Rank 0's decision on every rank (stopping on time: every rank stops at the same step)."""
    if world <= 1:
        return flag
    import torch.distributed as dist

    t = torch.tensor([1 if flag else 0], dtype=torch.int32, device=device)
    dist.broadcast(t, 0)
    return bool(t.item())


def tensor_digest(tensors: Mapping[str, torch.Tensor]) -> str:
    """SHA-256 (16 hex digits) over names and exact bytes, in name order."""
    h = hashlib.sha256()
    for k in sorted(tensors):
        v = tensors[k].detach().cpu().contiguous()
        h.update(k.encode())
        h.update(str(v.dtype).encode())
        h.update(v.reshape(-1).view(torch.uint8).numpy().tobytes() if v.numel() else b"")
    return h.hexdigest()[:16]


def _unwrap(m):
    return m.module if hasattr(m, "module") else m


def stats_digest(trainer) -> str:
    s = trainer.setup.stats
    return tensor_digest({f"{k}.{i}": s[k][i] for k in s for i in (0, 1)})


def pick_device(name: str) -> torch.device:
    """``train.device``: ``auto`` is CUDA when there is a GPU, else the CPU; any other torch device name."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def pick(cfg_device: str, env: Env) -> tuple[torch.device, str]:
    """(device, backend) for this process."""
    dev = pick_device(cfg_device)
    if dev.type == "cuda":
        n = torch.cuda.device_count()
        if env.local_rank >= n:
            raise ConfigError(f"LOCAL_RANK {env.local_rank} but only {n} CUDA device(s) on this machine")
        dev = torch.device("cuda", env.local_rank)
        torch.cuda.set_device(dev)
        return dev, "nccl"
    return dev, "gloo"


def _sigterm(signum, frame):  # torchrun stops the other workers with SIGTERM when one fails
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def process_group(env: Env, backend: str, device: torch.device) -> Iterator[None]:
    import torch.distributed as dist

    minutes = float(os.environ.get(TIMEOUT_ENV, "60"))
    kw = {"device_id": device} if backend == "nccl" else {}
    dist.init_process_group(backend, rank=env.rank, world_size=env.world,
                            timeout=datetime.timedelta(minutes=minutes), **kw)
    old = signal.signal(signal.SIGTERM, _sigterm) if _main_thread() else None
    try:
        yield
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
        with contextlib.suppress(Exception):
            dist.destroy_process_group()


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def wrap(trainer) -> None:
    """G and D in DistributedDataParallel (rank 0's weights broadcast to every rank here)."""
    from torch.nn.parallel import DistributedDataParallel as DDP

    import inspect

    ids = [trainer.device.index] if trainer.device.type == "cuda" else None
    # buffers are constant masks / indices: no per-forward broadcast (the keyword's name changed in torch 2.1x)
    params = inspect.signature(DDP.__init__).parameters
    kw = {"forward_sync_buffers": False} if "forward_sync_buffers" in params else {"broadcast_buffers": False}
    trainer.G = DDP(trainer.G, device_ids=ids, find_unused_parameters=True, **kw)
    trainer.D = DDP(trainer.D, device_ids=ids, **kw)


def check_consistent(trainer) -> None:
    """Every rank: the same statistics, data sizes, step and weights (after the DDP broadcast)."""
    import torch.distributed as dist

    mine = {
        "step": trainer.step,
        "stats": stats_digest(trainer),
        "human_windows": len(trainer.human_train),
        "robot_windows": len(trainer.robot_train),
        "val_clips": [n for n, _ in trainer.val_clips],
        "G": tensor_digest(_unwrap(trainer.G).state_dict()),
        "D": tensor_digest(_unwrap(trainer.D).state_dict()),
    }
    every: list = [None] * trainer.world
    dist.all_gather_object(every, mine)
    for r, other in enumerate(every):
        diff = sorted(k for k in mine if other[k] != every[0][k])
        if diff:
            raise ConfigError(f"rank {r} differs from rank 0 in {', '.join(diff)} "
                              "(every process must see the same data, cache and run folder)")


def write_report(trainer, last: dict) -> None:
    d = os.environ.get(REPORT_ENV)
    if not d:
        return
    p = Path(d)
    p.mkdir(parents=True, exist_ok=True)
    rep = {
        "rank": trainer.rank, "world": trainer.world, "device": str(trainer.device), "step": trainer.step,
        "G": tensor_digest(_unwrap(trainer.G).state_dict()),
        "D": tensor_digest(_unwrap(trainer.D).state_dict()),
        "stats": stats_digest(trainer),
        "human_windows": len(trainer.human_train), "robot_windows": len(trainer.robot_train),
        "last_losses": trainer.last_losses,
        "validation": last,
    }
    tmp = p / f"rank{trainer.rank}.json.tmp"
    tmp.write_text(json.dumps(rep, indent=1))
    tmp.replace(p / f"rank{trainer.rank}.json")
