"""An exponential moving average of a module's weights (``train.ema``)."""

from __future__ import annotations

import contextlib
from typing import Iterator, Mapping

import torch

PREFIX = "ema.G."  # its tensors' names in a training checkpoint


class WeightAverage:
    """The averaged parameters of ``module``, updated after each optimiser step."""

    def __init__(self, module: torch.nn.Module, decay: float):
        self.module = module
        self.decay = decay
        self.weights: dict[str, torch.Tensor] = {k: p.detach().clone() for k, p in module.named_parameters()}

    @torch.no_grad()
    def update(self, step: int) -> None:
        d = min(self.decay, (1.0 + step) / (10.0 + step))  # short warm-up
        for k, p in self.module.named_parameters():
            self.weights[k].mul_(d).add_(p.detach(), alpha=1.0 - d)

    @contextlib.contextmanager
    def applied(self) -> Iterator[None]:
        """The module temporarily holds the averaged weights."""
        live = {k: p.detach().clone() for k, p in self.module.named_parameters()}
        with torch.no_grad():
            for k, p in self.module.named_parameters():
                p.copy_(self.weights[k])
        try:
            yield
        finally:
            with torch.no_grad():
                for k, p in self.module.named_parameters():
                    p.copy_(live[k])

    def tensors(self) -> dict[str, torch.Tensor]:
        return {f"{PREFIX}{k}": v for k, v in self.weights.items()}

    def load(self, tensors: Mapping[str, torch.Tensor]) -> None:
        """From a checkpoint's tensors; a parameter without an average starts from its weights."""
        for k, p in self.module.named_parameters():
            e = tensors.get(f"{PREFIX}{k}")
            self.weights[k] = (e if e is not None else p.detach()).to(p.device, p.dtype).clone()
