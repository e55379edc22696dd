"""The learning-rate schedule: constant, then optionally a linear decay to the end."""

from __future__ import annotations

from typing import Iterable

import torch

from .config import Schedule


def learning_rate(step: int, train: Schedule) -> float:
    """Learning rate of ``step``: ``train.lr``, then (``train.lr_decay_start``: a fraction of
    ``train.steps``) linear down to ``lr_final`` x lr at the last step."""
    lr, start = float(train.lr), train.lr_decay_start
    if start is None:
        return lr
    total = int(train.steps)
    s0 = float(start) * total
    if step <= s0 or total <= s0:
        return lr
    f = min(1.0, (step - s0) / (total - s0))
    return lr * (1.0 - (1.0 - float(train.lr_final)) * f)


def set_learning_rate(optimizers: Iterable[torch.optim.Optimizer], lr: float) -> None:
    for opt in optimizers:
        for g in opt.param_groups:
            g["lr"] = lr
