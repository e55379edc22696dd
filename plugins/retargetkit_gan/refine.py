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
smooth     squared joint change per frame (rad)
prior      squared distance to the network's own angles (rad)
=========  =========================================================================

Offline (:meth:`Refiner.refine_clip`): the whole clip at once, the cycle term
over non-overlapping model windows. Streaming (:class:`FrameRefiner`): only
the newest frame's angles, warm-started from the previous frame's refined
angles and pulled towards the network's output, by damped Gauss-Newton
steps on the limb, collision, prior and a closeness term to the previous
command (no cycle: it needs whole windows), within a millisecond. The velocity limits are applied afterwards by
the retargeter, as for the pure network.

This is an optimisation at inference, not the paper's method: ``refine: false``
gives the pure model (report both).
"""

from __future__ import annotations

import numpy as np
import torch

from .angles import limit_velocity
from .config import RefineConfig  # read with GANConfig (light, no torch); also importable from here


def limb_weights(setup, cfg: RefineConfig) -> list[float]:
    """Per robot end effector (the model's order): its weight in the limb term."""
    return [cfg.limb_head if e.role == "head" else 1.0 for e in setup.dom_r.end_effectors]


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
        self.vmax = None if vmax is None else np.asarray(vmax, dtype=np.float64)
        self.ee_weight = torch.tensor(limb_weights(setup, cfg), dtype=torch.float32, device=dev)

    # -- pieces ------------------------------------------------------------------------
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
            x_r, eq = s.robot_features(q.reshape(N, W, n))
            terms = {}
            if c.cycle > 0:
                p = s.positions("h", s.robot_to_human(x_r))
                d = ((p[:, :, self.real] - p_h[:, :, self.real]) / H).pow(2).sum(-1).mean(-1)
                terms["cycle"] = c.cycle * (d * mask).sum() / msum
            if c.limb > 0:
                d = ((self.robot_limb(eq) - limb_h).pow(2).sum(-1) * self.ee_weight).mean(-1)
                terms["limb"] = c.limb * (d * mask).sum() / msum
            if self.collision is not None:
                ramp = min(1.0, it / (c.collision_ramp * c.steps)) if c.collision_ramp > 0 else 1.0
                terms["collision"] = c.collision * ramp * self.collision.cost(q[:T])
            if c.smooth > 0 and T > 1:
                terms["smooth"] = c.smooth * (q[1:T] - q[:T - 1]).pow(2).sum(-1).mean()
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
                if self.vmax is not None and T > 1:
                    qn = limit_velocity(q[:T].cpu().numpy(), times, self.vmax)
                    q[:T] = torch.as_tensor(qn, dtype=q.dtype, device=q.device)
                    if pad > 0:
                        q[T:] = q[T - 1]
        out = np.clip(q.detach()[:T].cpu().numpy().astype(np.float64), self.s.jmap.lo, self.s.jmap.hi)  # float32 -> ranges
        return out, {"first": first, "last": last}

    # -- streaming ---------------------------------------------------------------------
    def frame_refiner(self) -> "FrameRefiner":
        return FrameRefiner(self.robot, self.s, self.cfg, self.collision)


def _bounded_step(H: np.ndarray, g: np.ndarray, dq: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  passes: int = 4) -> np.ndarray:
    """The minimiser of ``dq^T H dq / 2 - g^T dq`` within ``lo <= dq <= hi``, approximately: joints whose
    unconstrained step leaves the box are fixed at the bound and the others re-solved (a few passes)."""
    free = np.ones(len(dq), dtype=bool)
    step = dq.copy()
    for _ in range(passes):
        out = free & ((step < lo) | (step > hi))
        if not out.any():
            break
        free &= ~out
        step = np.clip(step, lo, hi)
        if free.any():
            fixed = ~free
            rhs = g[free] - H[np.ix_(free, fixed)] @ step[fixed]
            step[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
    return np.clip(step, lo, hi)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` over the last axis without its axis bookkeeping (a few microseconds matter here)."""
    a, b = np.broadcast_arrays(a, b)
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], -1)


class FrameRefiner:
    """Streaming: the newest frame's angles by damped Gauss-Newton steps (numpy, a fraction of a ms).

    Minimises ``limb * |limb_r(q) - limb_h|^2 + stream_prior * |q - q_net|^2 +
    stream_previous * |q - q_prev|^2`` with analytic Jacobians of the robot's
    intermediate skeleton (each actuated joint turns its subtree about its world
    axis), plus, for every geom pair nearer than ``margin``, a row that asks its
    distance (MuJoCo's, linearised with MuJoCo's point Jacobians) back to the margin
    (weight ``stream_collision``). The joint ranges are kept by clamping."""

    def __init__(self, robot, setup, cfg: RefineConfig, collision=None):
        inter = robot.intermediate
        sk = inter.skeleton
        self.cfg = cfg
        self.collision = collision
        self.robot = robot
        self.setup = setup
        self._human = None
        self.parents = list(sk.parents)
        self.offsets = np.asarray(sk.offsets, dtype=np.float64) * sk.scale_to_m
        self.joint_names = list(robot.joint_names)
        jm = setup.jmap
        self.lo, self.hi = jm.lo, jm.hi
        self._eye = np.eye(len(self.joint_names))
        ee = setup.ee["r"]
        self.ee_joint = ee.joint.cpu().numpy()
        self.ee_base = ee.base.cpu().numpy()
        self.ee_len = ee.length.cpu().numpy().astype(np.float64)
        self.ee_rows = np.repeat(np.sqrt(limb_weights(setup, cfg)), 3)  # row scale of the limb residual
        # per robot joint: the skeleton joints it drives (rotation axes in the rest frame, signs)
        self.drives: list[list[int]] = [[] for _ in self.joint_names]
        for j, name in enumerate(inter.robot_joint):
            if name is not None and name in self.joint_names:
                self.drives[self.joint_names.index(name)].append(j)
        # (robot joint, skeleton joint) drive pairs, as flat arrays
        pairs = [(i, j) for i, js in enumerate(self.drives) for j in js]
        self.k_robot = np.array([i for i, _ in pairs], dtype=int)
        self.k_skel = np.array([j for _, j in pairs], dtype=int)
        self.k_parent = np.array([self.parents[j] for j in self.k_skel], dtype=int)
        self.k_axis = np.asarray(inter.axis, dtype=np.float64)[self.k_skel]
        self.k_sign = np.asarray(inter.sign, dtype=np.float64)[self.k_skel]
        self.k_q0 = np.array([inter.tpose.get(self.joint_names[i], 0.0) for i in self.k_robot])
        J = sk.n_joints
        anc = np.zeros((J, J), dtype=bool)  # anc[a, j]: j is a or an ancestor of a
        for a in range(J):
            k = a
            while k >= 0:
                anc[a, k] = True
                k = self.parents[k]
        self.mask_ee = anc[self.ee_joint][:, self.k_skel].astype(np.float64)  # (E, K)
        self.mask_base = anc[self.ee_base][:, self.k_skel].astype(np.float64)

    def _fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions ``(J, 3)`` (m) and world rotation matrices ``(J, 3, 3)`` of the intermediate skeleton."""
        J = len(self.parents)
        local = np.broadcast_to(np.eye(3), (J, 3, 3)).copy()
        theta = self.k_sign * (q[self.k_robot] - self.k_q0)
        a = self.k_axis
        K = np.zeros((len(a), 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
        st, ct = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
        Rk = np.eye(3) + st * K + (1 - ct) * (K @ K)
        seen: set[int] = set()
        for k, j in enumerate(self.k_skel):  # the first drive of a skeleton joint wins
            if j not in seen:
                local[j] = Rk[k]
                seen.add(j)
        G = np.empty((J, 3, 3))
        pos = np.empty((J, 3))
        for j, p in enumerate(self.parents):
            if p < 0:
                G[j], pos[j] = local[j], self.offsets[j]
            else:
                G[j] = G[p] @ local[j]
                pos[j] = pos[p] + G[p] @ self.offsets[j]
        return pos, G

    def limb_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Limb-relative end effectors ``(3 ee, 3)`` and their Jacobian ``(3 ee * 3, n)``."""
        pos, G = self._fk(q)
        vec = (pos[self.ee_joint] - pos[self.ee_base]) / self.ee_len[:, None]
        Gp = np.where((self.k_parent >= 0)[:, None, None], G[np.maximum(self.k_parent, 0)], np.eye(3))
        w = self.k_sign[:, None] * np.einsum("kij,kj->ki", Gp, self.k_axis)  # (K, 3) world axes
        pj = pos[self.k_skel]  # (K, 3)
        de = _cross(w[None], pos[self.ee_joint][:, None] - pj[None]) * self.mask_ee[..., None]
        db = _cross(w[None], pos[self.ee_base][:, None] - pj[None]) * self.mask_base[..., None]
        d = (de - db) / self.ee_len[:, None, None]  # (E, K, 3)
        Jm = np.zeros((len(self.ee_joint), 3, len(q)))
        np.add.at(Jm, (slice(None), slice(None), self.k_robot), d.transpose(0, 2, 1))
        return vec, Jm.reshape(-1, len(q))

    def human_limb(self, f: np.ndarray) -> np.ndarray:
        """The human's limb-relative end effectors ``(3 ee, 3)`` of one raw human feature frame ``(C,)``
        (edge FK of the human domain in numpy, as :class:`~.domain.Kinematics` does in torch)."""
        from retargetkit.kinematics import rotations as rot

        if self._human is None:
            kin = self.setup.kin["h"]
            ee = self.setup.ee["h"]
            self._human = (kin.groups, kin.offsets.cpu().numpy().astype(np.float64), kin.E, kin.J,
                           ee.joint.cpu().numpy(), ee.base.cpu().numpy(), ee.length.cpu().numpy().astype(np.float64))
        groups, off, E, J, ej, eb, el = self._human
        q = np.asarray(f, dtype=np.float64).reshape(-1, 4)[:E]
        R = rot.to_matrix(q / np.maximum(np.sqrt((q * q).sum(-1, keepdims=True)), 1e-8))
        world = np.zeros((E, 3, 3))
        pos = np.zeros((J, 3))
        for ks, pe, pj, cj in groups:
            w = R[ks] if pe[0] < 0 else world[pe] @ R[ks]
            world[ks] = w
            pos[cj] = pos[pj] + (w @ off[cj][:, :, None])[..., 0]
        return (pos[ej] - pos[eb]) / el[:, None]

    def __call__(self, q_net: np.ndarray, limb_h: np.ndarray, prev: np.ndarray | None) -> np.ndarray:
        """The refined angles of the newest frame: warm-started from ``prev`` (the robot's last command;
        the network's ``q_net`` at the first frame, which then takes more steps), within the joint ranges.
        (Bounds: the joint ranges only; a velocity box around ``prev`` tracks worse, docs/gan.md.)"""
        c = self.cfg
        q_net = np.asarray(q_net, dtype=np.float64)
        q = np.clip(q_net if prev is None else np.asarray(prev, dtype=np.float64), self.lo, self.hi)
        lo, hi, eye = self.lo, self.hi, self._eye
        limb_h = np.asarray(limb_h, dtype=np.float64).reshape(-1, 3)
        for _ in range(c.stream_steps if prev is not None else 5 * c.stream_steps):
            vec, Jl = self.limb_and_jacobian(q)
            w = np.sqrt(c.limb) * self.ee_rows
            rows = [w[:, None] * Jl, np.sqrt(c.stream_prior) * eye]
            rhs = [w * (limb_h - vec).reshape(-1), np.sqrt(c.stream_prior) * (q_net - q)]
            if prev is not None and c.stream_previous > 0:
                rows.append(np.sqrt(c.stream_previous) * eye)
                rhs.append(np.sqrt(c.stream_previous) * (prev - q))
            A, b = np.concatenate(rows), np.concatenate(rhs)
            H0, g0 = A.T @ A + 1e-6 * eye, A.T @ b
            H, g = H0, g0
            dq = np.linalg.solve(H, g)
            if self.collision is not None:
                # active set: pairs within reach whose linearised distance after the step would fall below
                # the margin get a row asking it back to the margin (weight ``stream_collision``), then re-solve
                R, d = self.collision.contact_rows(q, self.collision.margin + 0.05)
                active = np.zeros(len(d), dtype=bool)
                for _ in range(3):
                    new = (d + R @ dq < self.collision.margin) & ~active
                    if not new.any():
                        break
                    active |= new
                    Ra, w = R[active], c.stream_collision
                    H = H0 + w * Ra.T @ Ra
                    g = g0 + w * Ra.T @ (self.collision.margin - d[active])
                    dq = np.linalg.solve(H, g)
            q = q + _bounded_step(H, g, dq, lo - q, hi - q)
        return q
