"""Skeleton-aware networks: skeleton convolution and pooling, static/motion encoders, decoders, discriminators.

Shapes: motion tensors are ``(B, slots * C, T)``, slot-major (slot ``s``
owns channels ``s*C .. s*C+C-1``); static tensors are ``(B, slots * C)``.

* :class:`SkeletonConv`: one Conv1d whose weight is multiplied by a fixed
  block mask, so output slot ``i`` sees every channel and tap of the slots in
  its neighbourhood ``N(i)``; kernels are not shared between slots.
  Optional offset conditioning: a masked linear map of the static features
  added as a bias constant over time.
* :class:`SkeletonPool` / :class:`SkeletonUnpool`: mean over a group /
  copy to every member.
* :class:`StaticEncoder`: masked linear layers over the T-pose bone vectors,
  3 -> 6 -> 12 -> 24 channels per slot, pooled between levels.
* :class:`MotionEncoder`: per level conv (stride 2, channels x2) -> pool -> LeakyReLU(0.2).
* :class:`MotionDecoder`: per level upsample x2 (linear) -> unpool -> conv
  (channels /2) -> LeakyReLU (none on the last layer).
* :class:`Discriminator`: a patch discriminator on FK positions (3 channels per slot).
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .topology import Hierarchy


def _block_mask(neighbours: Sequence[Sequence[int]], c_out: int, c_in: int) -> torch.Tensor:
    n = len(neighbours)
    m = torch.zeros(n * c_out, n * c_in)
    for i, nb in enumerate(neighbours):
        for j in nb:
            m[i * c_out:(i + 1) * c_out, j * c_in:(j + 1) * c_in] = 1.0
    return m


class SkeletonLinear(nn.Module):
    """Masked linear layer: output slot ``i`` reads the slots in ``N(i)``."""

    def __init__(self, neighbours, c_in: int, c_out: int, bias: bool = True):
        super().__init__()
        n = len(neighbours)
        self.register_buffer("mask", _block_mask(neighbours, c_out, c_in), persistent=False)
        self.weight = nn.Parameter(torch.empty(n * c_out, n * c_in))
        self.bias = nn.Parameter(torch.zeros(n * c_out)) if bias else None
        _init_blocks(self.weight, neighbours, c_out, c_in, 1)

    def forward(self, x):
        return F.linear(x, _masked(self), self.bias)


def _masked(m: nn.Module) -> torch.Tensor:
    """``weight * mask``; without autograd (inference) cached until the weight changes."""
    if torch.is_grad_enabled():
        return m.weight * m.mask
    key = (m.weight._version, m.weight.data_ptr(), m.weight.device)
    cache = getattr(m, "_masked_cache", None)
    if cache is None or cache[0] != key:
        cache = (key, (m.weight * m.mask).detach())
        object.__setattr__(m, "_masked_cache", cache)
    return cache[1]


def _init_blocks(weight: torch.Tensor, neighbours, c_out: int, c_in: int, k: int) -> None:
    """Kaiming-uniform (a = sqrt 5, as torch's default) per output block, with its true fan-in."""
    with torch.no_grad():
        weight.zero_()
        for i, nb in enumerate(neighbours):
            fan_in = len(nb) * c_in * k
            bound = 1.0 / math.sqrt(fan_in)  # = kaiming_uniform(a=sqrt(5)) bound
            rows = slice(i * c_out, (i + 1) * c_out)
            for j in nb:
                cols = slice(j * c_in, (j + 1) * c_in)
                weight[rows, cols].uniform_(-bound, bound)


class SkeletonConv(nn.Module):
    """Skeleton convolution over ``neighbours`` (one list of slots per slot)."""

    def __init__(self, neighbours, c_in: int, c_out: int, kernel: int = 15, stride: int = 1,
                 padding: int | None = None, bias: bool = True, static_in: int = 0, static_scale: float = 1.0):
        super().__init__()
        n = len(neighbours)
        self.stride = stride
        self.kernel = kernel
        self.padding = kernel // 2 if padding is None else padding
        mask = _block_mask(neighbours, c_out, c_in)[:, :, None]
        self.register_buffer("mask", mask, persistent=False)
        self.weight = nn.Parameter(torch.empty(n * c_out, n * c_in, kernel))
        _init_blocks(self.weight, neighbours, c_out, c_in, kernel)
        self.bias = nn.Parameter(torch.zeros(n * c_out)) if bias else None
        self.static = SkeletonLinear(neighbours, static_in, c_out, bias=False) if static_in else None
        self.static_scale = static_scale

    def forward(self, x, static=None):
        if self.padding:
            mode = "reflect" if x.shape[-1] > self.padding else "replicate"
            x = F.pad(x, (self.padding, self.padding), mode=mode)
        y = F.conv1d(x, _masked(self), self.bias, stride=self.stride)
        if self.static is not None and static is not None:
            y = y + self.static(static)[:, :, None] * self.static_scale
        return y


class SkeletonPool(nn.Module):
    """Mean over each group of input slots (``groups[s]`` -> output slot ``s``)."""

    def __init__(self, groups, n_in: int, channels: int):
        super().__init__()
        p = torch.zeros(len(groups), n_in)
        for s, g in enumerate(groups):
            p[s, list(g)] = 1.0 / len(g)
        self.register_buffer("matrix", p, persistent=False)
        self.channels = channels

    def forward(self, x):
        if x.dim() == 2:
            B = x.shape[0]
            y = torch.einsum("oi,bic->boc", self.matrix, x.view(B, -1, self.channels))
            return y.reshape(B, -1)
        B, _, T = x.shape
        y = torch.einsum("oi,bict->boct", self.matrix, x.view(B, -1, self.channels, T))
        return y.reshape(B, -1, T)


class SkeletonUnpool(nn.Module):
    """Copy each slot's features to every member of its group."""

    def __init__(self, groups, n_out: int, channels: int):
        super().__init__()
        index = torch.zeros(n_out, dtype=torch.long)
        for s, g in enumerate(groups):
            for k in g:
                index[k] = s
        self.register_buffer("index", index, persistent=False)
        self.channels = channels

    def forward(self, x):
        B, _, T = x.shape
        y = x.view(B, -1, self.channels, T).index_select(1, self.index)
        return y.reshape(B, -1, T)


class StaticEncoder(nn.Module):
    """T-pose bone vectors (3 per slot) -> static features per level (3 * 2**l per slot)."""

    def __init__(self, h: Hierarchy, n_layers: int = 3):
        super().__init__()
        self.layers = nn.ModuleList()
        self.pools = nn.ModuleList()
        c = 3
        for l in range(n_layers):
            self.layers.append(SkeletonLinear(h.levels[l].neighbours, c, 2 * c))
            self.pools.append(SkeletonPool(h.pools[l], h.levels[l].n_slots, 2 * c))
            c *= 2

    def forward(self, offsets):
        """``offsets (B, slots0 * 3)`` -> list of static features of levels 0..L."""
        out = [offsets]
        x = offsets
        for lin, pool in zip(self.layers, self.pools):
            x = pool(F.leaky_relu(lin(x), 0.2))
            out.append(x)
        return out


class MotionEncoder(nn.Module):
    def __init__(self, h: Hierarchy, c0: int = 4, n_layers: int = 3, kernel: int = 15, static_scale: float = 1.0):
        super().__init__()
        self.convs = nn.ModuleList()
        self.pools = nn.ModuleList()
        c = c0
        for l in range(n_layers):
            lv = h.levels[l]
            self.convs.append(SkeletonConv(lv.neighbours, c, 2 * c, kernel, stride=2,
                                           static_in=3 * 2 ** l, static_scale=static_scale))
            self.pools.append(SkeletonPool(h.pools[l], lv.n_slots, 2 * c))
            c *= 2
        self.out_channels = c

    def forward(self, x, statics):
        for l, (conv, pool) in enumerate(zip(self.convs, self.pools)):
            x = F.leaky_relu(pool(conv(x, statics[l])), 0.2)
        return x


class MotionDecoder(nn.Module):
    def __init__(self, h: Hierarchy, c0: int = 4, n_layers: int = 3, kernel: int = 15, static_scale: float = 1.0):
        super().__init__()
        self.unpools = nn.ModuleList()
        self.convs = nn.ModuleList()
        self.n_layers = n_layers
        for k in range(n_layers):
            l = n_layers - 1 - k  # target level
            c = c0 * 2 ** (l + 1)  # channels per slot coming in
            lv = h.levels[l]
            self.unpools.append(SkeletonUnpool(h.pools[l], lv.n_slots, c))
            self.convs.append(SkeletonConv(lv.neighbours, c, c // 2, kernel, stride=1,
                                           static_in=3 * 2 ** l, static_scale=static_scale))

    def forward(self, z, statics):
        x = z
        for k, (unpool, conv) in enumerate(zip(self.unpools, self.convs)):
            l = self.n_layers - 1 - k
            x = F.interpolate(x, scale_factor=2, mode="linear", align_corners=False)
            x = conv(unpool(x), statics[l])
            if k < self.n_layers - 1:
                x = F.leaky_relu(x, 0.2)
        return x


class Discriminator(nn.Module):
    """Patch discriminator on FK positions: one score per primal slot and temporal patch."""

    def __init__(self, h: Hierarchy, n_layers: int = 3, kernel: int = 15, window: int = 64):
        super().__init__()
        self.convs = nn.ModuleList()
        self.pools = nn.ModuleList()
        c = 3
        T = window
        for l in range(n_layers - 1):
            lv = h.levels[l]
            self.convs.append(SkeletonConv(lv.neighbours, c, 2 * c, kernel, stride=2, bias=False))
            self.pools.append(SkeletonPool(h.pools[l], lv.n_slots, 2 * c))
            c *= 2
            T //= 2
        lv = h.levels[n_layers - 1]
        k_last = min(16, T)
        self.last = SkeletonConv(lv.neighbours, c, 1, k_last, stride=2, padding=0, bias=True)
        self.last_pool = SkeletonPool(h.pools[n_layers - 1], lv.n_slots, 1)

    def forward(self, x):
        for conv, pool in zip(self.convs, self.pools):
            x = F.leaky_relu(pool(conv(x)), 0.2)
        return self.last_pool(self.last(x))


class DomainNet(nn.Module):
    """A domain's autoencoder half: static encoder, motion encoder and decoder."""

    def __init__(self, h: Hierarchy, n_layers: int = 3, kernel: int = 15, static_scale: float = 1.0):
        super().__init__()
        self.static = StaticEncoder(h, n_layers)
        self.encoder = MotionEncoder(h, 4, n_layers, kernel, static_scale)
        self.decoder = MotionDecoder(h, 4, n_layers, kernel, static_scale)


class Generators(nn.Module):
    """Both domains' autoencoders; :meth:`forward` runs every translation of one step.

    One ``forward`` per step so that DistributedDataParallel can wrap it.
    """

    def __init__(self, h_human: Hierarchy, h_robot: Hierarchy, n_layers: int = 3, kernel: int = 15,
                 static_scale: float = 1.0):
        super().__init__()
        self.human = DomainNet(h_human, n_layers, kernel, static_scale)
        self.robot = DomainNet(h_robot, n_layers, kernel, static_scale)

    def domain(self, name: str) -> DomainNet:
        return self.human if name == "human" else self.robot

    def encode(self, name, x, statics):
        return self.domain(name).encoder(x, statics)

    def decode(self, name, z, statics):
        return self.domain(name).decoder(z, statics)

    def statics(self, name, offsets):
        return self.domain(name).static(offsets)

    def forward(self, x_h, x_r, off_h, off_r, to_feasible=None):
        """Every translation of one step; with ``to_feasible`` (normalised robot features ->
        what the robot executes) also the full cycle h -> r (feasible) -> h as ``hrh``."""
        s_h, s_r = self.human.static(off_h), self.robot.static(off_r)
        z_h = self.human.encoder(x_h, s_h)
        z_r = self.robot.encoder(x_r, s_r)
        out = {
            "z_h": z_h, "z_r": z_r,
            "hh": self.human.decoder(z_h, s_h), "hr": self.robot.decoder(z_h, s_r),
            "rr": self.robot.decoder(z_r, s_r), "rh": self.human.decoder(z_r, s_h),
        }
        out["z_hr"] = self.robot.encoder(out["hr"], s_r)
        out["z_rh"] = self.human.encoder(out["rh"], s_h)
        if to_feasible is not None:
            out["hrh"] = self.human.decoder(self.robot.encoder(to_feasible(out["hr"]), s_r), s_h)
        return out


class Discriminators(nn.Module):
    def __init__(self, h_human: Hierarchy, h_robot: Hierarchy, n_layers: int = 3, kernel: int = 15, window: int = 64):
        super().__init__()
        self.human = Discriminator(h_human, n_layers, kernel, window)
        self.robot = Discriminator(h_robot, n_layers, kernel, window)

    def score(self, name: str, x):
        return (self.human if name == "human" else self.robot)(x)

    def forward(self, real_h, fake_h, real_r, fake_r):
        """One call per D step (DDP-friendly): scores of real and fake inputs of both domains."""
        return self.human(real_h), self.human(fake_h), self.robot(real_r), self.robot(fake_r)


def count_parameters(module: nn.Module, effective: bool = False) -> int:
    """Trainable parameters; with ``effective`` only the unmasked entries of masked layers."""
    total = 0
    for m in module.modules():
        for name, p in m.named_parameters(recurse=False):
            if effective and name == "weight" and hasattr(m, "mask"):
                mask = m.mask if m.mask.dim() == p.dim() else m.mask.expand_as(p)
                total += int(mask.expand_as(p).sum().item())
            else:
                total += p.numel()
    return total
