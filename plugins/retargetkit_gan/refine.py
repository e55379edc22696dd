"""Refinement at inference: a few gradient steps on the network's joint angles.

The feed-forward map human -> robot (``G_hr``) is what generalises worst to
motions never trained on (``../shared/reference/gan-feasibility-probe.md``,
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
           differentiable FK of the bundle's MJCF), summed over pairs; offline its
           weight grows from 0 over the first ``collision_ramp`` share of the steps, so
           the limb term places the arm first and the collision term then moves it the
           least way out (at full weight from the start it pushed a hanging arm into a
           twist: chair.bvh's left hand 13 cm off instead of 5)
orient     hand orientation: ``1 - <q_r, q_h>^2`` (``sin^2`` of half the angle) between each
           robot hand's rotation from its T-pose and the human hand's, both from the
           domains' edge FK (their rest poses are T-poses: :mod:`.hands`), the target
           the IK's orientation task tracks
smooth     squared joint change per frame (rad)
accel      squared second difference of the joints per frame (rad): what the jerk metric's third
           difference sees, and the velocity term leaves
prior      squared distance to the network's own angles (rad)
=========  =========================================================================

Offline (:meth:`Refiner.refine_clip`): the whole clip at once, the cycle term
over non-overlapping model windows. Streaming (:class:`~.stream_refine.FrameRefiner`):
only the newest frame's angles, warm-started from the robot's last command and
pulled towards the network's output, by a damped Gauss-Newton step on the limb,
hand orientation, collision, prior and previous-command terms (no cycle: it needs
whole windows), about 0.4 ms. The velocity limits are applied afterwards by the
retargeter, as for the pure network.

This is an optimisation at inference, not the paper's method: ``refine: false``
gives the pure model (report both).
"""

from __future__ import annotations

import numpy as np
import torch

from .angles import limit_velocity
from .hands import TorchHands, hand_terms
from .stream_refine import FrameRefiner, limb_weights
from .config import RefineConfig  # read with GANConfig (light, no torch); also importable from here

__all__ = ["Refiner", "RefineConfig", "FrameRefiner", "limb_weights"]


class Refiner:
    """The refinement of one built gan model (its :class:`~.model.GANSetup`)."""

    def __init__(self, setup, robot, cfg: RefineConfig, vmax: np.ndarray | None = None, source=None):
        """``vmax``: joint speed limits (rad/s) the output will be held to (None: the bundle's);
        ``source``: the human skeleton the model's upper body was built from (None: no orientation term)."""
        from .collision import SelfCollision

        self.s = setup
        self.cfg = cfg
        self.robot = robot
        dev = setup.device
        self.lo = torch.as_tensor(setup.jmap.lo, dtype=torch.float32, device=dev)
        self.hi = torch.as_tensor(setup.jmap.hi, dtype=torch.float32, device=dev)
        self.collision = SelfCollision(robot, robot.joint_names, cfg.margin, dev) if cfg.collision > 0 else None
        self.real = torch.tensor([j for j in setup.dom_h.real_joints if j != 0], device=dev)
        self.vmax = None if vmax is None else np.asarray(vmax, dtype=np.float64)
        self.ee_weight = torch.tensor(limb_weights(setup, cfg), dtype=torch.float32, device=dev)
        self.hands, self.hands_status = (hand_terms(setup, robot, source) if source is not None
                                         else (None, "no human skeleton given"))
        self.torch_hands = TorchHands(setup, self.hands) if self.hands is not None else None
        #: a whole-body model's legs stay the network's here (the feet's refinement places them: refined with
        #: the upper body, they slid 22 % of the contact frames on a turning walk, against 2 %)
        self.legs = torch.tensor(robot.leg_joint_indices(), device=dev) if setup.cfg.whole else None

    # -- pieces ------------------------------------------------------------------------
    def robot_limb(self, eq: torch.Tensor) -> torch.Tensor:
        return self.s.ee["r"].limb_relative(self.s.kin["r"].fk_quats(eq))

    def human_hands(self, x_h: torch.Tensor) -> torch.Tensor:
        """``(N, W, hands, 4)``: the orientation term's targets of normalised human windows."""
        return self.torch_hands.targets(self.s.kin["h"].quats(self.s.denormalise("h", x_h))[0])

    def orient_cost(self, eq: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """``(N, W)``: ``1 - <q_r, q_h>^2`` averaged over the hands."""
        return self.torch_hands.cost(self.torch_hands.robot(eq), target)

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
            hands_h = self.human_hands(x_h) if self.hands is not None and c.orient > 0 else None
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
            x_r, eq = s.robot_features(q.reshape(N, W, n))
            terms = {}
            if c.cycle > 0:
                p = s.positions("h", s.robot_to_human(x_r))
                d = ((p[:, :, self.real] - p_h[:, :, self.real]) / H).pow(2).sum(-1).mean(-1)
                terms["cycle"] = c.cycle * (d * mask).sum() / msum
            if c.limb > 0:
                d = ((self.robot_limb(eq) - limb_h).pow(2).sum(-1) * self.ee_weight).mean(-1)
                terms["limb"] = c.limb * (d * mask).sum() / msum
            if hands_h is not None:
                terms["orient"] = c.orient * (self.orient_cost(eq, hands_h) * mask).sum() / msum
            if self.collision is not None:
                ramp = min(1.0, it / (c.collision_ramp * c.steps)) if c.collision_ramp > 0 else 1.0
                terms["collision"] = c.collision * ramp * self.collision.cost(q[:T])
            if c.smooth > 0 and T > 1:
                terms["smooth"] = c.smooth * (q[1:T] - q[:T - 1]).pow(2).sum(-1).mean()
            if c.accel > 0 and T > 2:
                terms["accel"] = c.accel * (q[2:T] - 2.0 * q[1:T - 1] + q[:T - 2]).pow(2).sum(-1).mean()
            if c.prior > 0:
                terms["prior"] = c.prior * (q[:T] - q0).pow(2).sum(-1).mean()
            loss = sum(terms.values())
            if it == 0 or it == c.steps:
                vals = {k: float(v.detach()) for k, v in terms.items()}
                first, last = (vals, vals) if it == 0 else (first, vals)
            if it == c.steps:
                break
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            with torch.no_grad():
                q.copy_(torch.minimum(torch.maximum(q, self.lo), self.hi))
                if self.legs is not None:
                    q[:, self.legs] = q0p[:, self.legs]
                if self.vmax is not None and T > 1:
                    qn = limit_velocity(q[:T].cpu().numpy(), times, self.vmax)
                    q[:T] = torch.as_tensor(qn, dtype=q.dtype, device=q.device)
                    if pad > 0:
                        q[T:] = q[T - 1]
        out = np.clip(q.detach()[:T].cpu().numpy().astype(np.float64), self.s.jmap.lo, self.s.jmap.hi)  # float32 -> ranges
        return out, {"first": first, "last": last}

    # -- streaming ---------------------------------------------------------------------
    def frame_refiner(self) -> "FrameRefiner":
        return FrameRefiner(self.robot, self.s, self.cfg, self.collision, self.hands,
                            None if self.legs is None else self.legs.cpu().numpy())
