"""Refinement at inference: a few gradient steps on the network's joint angles.

The feed-forward map human -> robot (``G_hr``) is what generalises worst to
motions never trained on (``shared/reference/gan-feasibility-probe.md``,
fourth probe). Its output is a good starting point, and the model's own
unsupervised objectives finish the job without any robot data or IK targets.
Starting from the network's executable joint angles ``q`` of a clip, Adam
minimises, and after every step clamps ``q`` into the joint ranges and projects it
onto the velocity limits (the retargeter's zero-phase limiter, which leaves a
trajectory within the limits unchanged), so the optimisation happens among
motions the robot can execute and the final limiter changes nothing:

=========  =========================================================================
cycle      executable cycle: human FK of ``G_rh(robot(q))`` vs the human's, / the
           human height, squared (the trainer's ``cycle`` term)
limb       limb-relative end-effector consistency: each robot end effector from its
           limb base, / limb length, vs the human's (the trainer's ``limb`` term)
collision  squared shortfall (m) of every near geom pair's distance below ``margin``
           (:mod:`.collision`: MuJoCo's exact distances, moved with ``q`` through
           differentiable FK of the bundle's MJCF), summed over pairs
smooth     squared joint change per frame (rad)
prior      squared distance to the network's own angles (rad)
=========  =========================================================================

Offline (:meth:`Refiner.refine_clip`): the whole clip at once, the cycle term
over non-overlapping model windows. Streaming (:meth:`Refiner.refine_frame`):
only the newest frame's angles, warm-started from the network's output, with
the limb, collision, prior and a closeness term to the previous command (no
cycle: it needs whole windows). The velocity limits are applied afterwards by
the retargeter, as for the pure network.

This is an optimisation at inference, not the paper's method: ``refine: false``
gives the pure model (report both).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Mapping

import numpy as np
import torch

from retargetkit.errors import ConfigError

from .angles import limit_velocity


@dataclass
class RefineConfig:
    """Weights and budget of the refinement (``refine:`` in a gan retargeter's config)."""

    steps: int = 40          # offline Adam steps per clip
    lr: float = 0.02         # rad per step (Adam)
    cycle: float = 1.0
    limb: float = 0.5
    collision: float = 2000.0
    smooth: float = 0.05
    prior: float = 0.0
    margin: float = 0.01     # m kept between capsules
    stream_steps: int = 4    # streaming: steps on the newest frame
    stream_prior: float = 0.02
    stream_previous: float = 0.05

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any] | bool | None, where: str = "refine") -> "RefineConfig | None":
        if m is False:
            return None
        if m is None or m is True:
            return cls()
        if not isinstance(m, Mapping):
            raise ConfigError(f"expected true, false or a mapping of {', '.join(f.name for f in fields(cls))}",
                              key=where)
        names = {f.name: f for f in fields(cls)}
        bad = sorted(set(m) - set(names))
        if bad:
            raise ConfigError(f"unknown keys {bad} (allowed: {', '.join(names)})", key=where)
        out = {}
        for k, v in m.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ConfigError(f"expected a number >= 0, got {v!r}", key=f"{where}.{k}")
            out[k] = int(v) if names[k].type in ("int", int) else float(v)
        return cls(**out)

    def to_dict(self) -> dict:
        return asdict(self)


class Refiner:
    """The refinement of one built gan model (its :class:`~.model.GANSetup`)."""

    def __init__(self, setup, robot, cfg: RefineConfig, vmax: np.ndarray | None = None):
        """``vmax``: joint speed limits (rad/s) the output will be held to (None: the bundle's)."""
        from .collision import SelfCollision

        self.s = setup
        self.cfg = cfg
        self.robot = robot
        dev = setup.device
        self.lo = torch.as_tensor(setup.jmap.lo, dtype=torch.float32, device=dev)
        self.hi = torch.as_tensor(setup.jmap.hi, dtype=torch.float32, device=dev)
        self.collision = SelfCollision(robot, robot.joint_names, cfg.margin, dev) if cfg.collision > 0 else None
        self.real = torch.tensor([j for j in setup.dom_h.real_joints if j != 0], device=dev)
        self.E = setup.kin["r"].E
        self.vmax = None if vmax is None else np.asarray(vmax, dtype=np.float64)

    # -- pieces ------------------------------------------------------------------------
    def robot_features(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint values ``(B, T, n)`` -> normalised robot features ``(B, C, T)`` and edge quaternions."""
        eq = self.s.jmap.torch_edge_quats(q, self.E)
        B, T = eq.shape[:2]
        feat = torch.cat([eq, eq.new_zeros(B, T, 1, 4)], dim=2).reshape(B, T, -1).permute(0, 2, 1)
        return self.s.normalise("r", feat), eq

    def robot_limb(self, eq: torch.Tensor) -> torch.Tensor:
        return self.s.ee["r"].limb_relative(self.s.kin["r"].fk_quats(eq))

    # -- offline -----------------------------------------------------------------------
    def refine_clip(self, q_net: np.ndarray, x_h: torch.Tensor, mask: torch.Tensor) -> tuple[np.ndarray, dict]:
        """Refine ``q_net`` ``(T, n)`` (the network's clamped angles at the model's rate).

        ``x_h``: the clip's normalised human windows ``(N, C, W)`` (non-overlapping, the
        last padded; :meth:`GANSetup.clip_windows`) and ``mask`` ``(N, W)`` their real frames."""
        c, s = self.cfg, self.s
        T, n = q_net.shape
        N, _, W = x_h.shape
        with torch.no_grad():
            p_h = s.positions("h", x_h)  # (N, W, J, 3)
            limb_h = s.ee["h"].limb_relative(p_h)
        H = s.ee["h"].height
        q0 = torch.as_tensor(q_net, dtype=torch.float32, device=s.device)
        pad = N * W - T
        q0p = torch.cat([q0, q0[-1:].expand(pad, n)]) if pad > 0 else q0
        q = q0p.clone().requires_grad_(True)
        opt = torch.optim.Adam([q], lr=c.lr)
        msum = mask.sum().clamp_min(1.0)
        first = last = None
        times = np.arange(T) / float(s.cfg.fps)
        for it in range(c.steps + 1):
            x_r, eq = self.robot_features(q.reshape(N, W, n))
            terms = {}
            if c.cycle > 0:
                p = s.positions("h", s.robot_to_human(x_r))
                d = ((p[:, :, self.real] - p_h[:, :, self.real]) / H).pow(2).sum(-1).mean(-1)
                terms["cycle"] = c.cycle * (d * mask).sum() / msum
            if c.limb > 0:
                d = (self.robot_limb(eq) - limb_h).pow(2).sum(-1).mean(-1)
                terms["limb"] = c.limb * (d * mask).sum() / msum
            if self.collision is not None:
                terms["collision"] = c.collision * self.collision.cost(q[:T])
            if c.smooth > 0 and T > 1:
                terms["smooth"] = c.smooth * (q[1:T] - q[:T - 1]).pow(2).sum(-1).mean()
            if c.prior > 0:
                terms["prior"] = c.prior * (q[:T] - q0).pow(2).sum(-1).mean()
            loss = sum(terms.values())
            vals = {k: float(v.detach()) for k, v in terms.items()}
            if first is None:
                first = vals
            last = vals
            if it == c.steps:
                break
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            with torch.no_grad():
                q.copy_(torch.minimum(torch.maximum(q, self.lo), self.hi))
                if self.vmax is not None and T > 1:
                    qn = limit_velocity(q[:T].cpu().numpy(), times, self.vmax)
                    q[:T] = torch.as_tensor(qn, dtype=q.dtype, device=q.device)
                    if pad > 0:
                        q[T:] = q[T - 1]
        return q.detach()[:T].cpu().numpy().astype(np.float64), {"first": first, "last": last}

    # -- streaming ---------------------------------------------------------------------
    def refine_frame(self, q_net: np.ndarray, limb_h: torch.Tensor, prev: np.ndarray | None) -> np.ndarray:
        """Refine one frame's angles ``(n,)`` against the human's limb vectors ``(3 ee, 3)``."""
        c = self.cfg
        q0 = torch.as_tensor(q_net, dtype=torch.float32, device=self.s.device)[None]
        qp = None if prev is None else torch.as_tensor(prev, dtype=torch.float32, device=self.s.device)[None]
        q = q0.clone().requires_grad_(True)
        opt = torch.optim.Adam([q], lr=c.lr)
        for _ in range(c.stream_steps):
            eq = self.s.jmap.torch_edge_quats(q[None], self.E)
            loss = c.limb * (self.robot_limb(eq)[0, 0] - limb_h).pow(2).sum(-1).mean()
            loss = loss + c.stream_prior * (q - q0).pow(2).sum()
            if qp is not None:
                loss = loss + c.stream_previous * (q - qp).pow(2).sum()
            if self.collision is not None:
                loss = loss + c.collision * self.collision.cost(q)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            with torch.no_grad():
                q.copy_(torch.minimum(torch.maximum(q, self.lo), self.hi))
        return q.detach()[0].cpu().numpy().astype(np.float64)
