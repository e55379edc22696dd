"""CycleGAN's history pool of generated samples, shown to the discriminators."""

from __future__ import annotations

import numpy as np
import torch


class HistoryPool:
    """Half of each returned batch comes from the last ``size`` fakes (``train.history``; 0: off)."""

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
