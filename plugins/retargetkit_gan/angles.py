"""Robot joint angles from the robot domain's edge quaternions, and back.

For each actuated skeleton joint ``j`` (axis ``a_j``, sign ``s_j``, T-pose
value ``q0``): take its outgoing edge quaternion (copies at a branch are
sign-aligned and averaged), flip it to ``w >= 0``, ``theta = 2 atan2(v.a, w)``
(the twist angle), ``q = q0 + s_j theta``. Where ``sqrt(w^2 + (v.a)^2) < eps``
the twist is undefined and the previous value is held. ``q`` is then moved by
a multiple of 2 pi into the joint's range (closest to the previous frame, or
to the home pose at the first frame; joints such as ``left_arm/joint_1`` reach
4.19 rad > pi) and clamped to the range.
"""

from __future__ import annotations

import math

import numpy as np
import torch

TWO_PI = 2.0 * math.pi


class JointMap:
    """Which edge feeds which robot joint, with axes, signs and T-pose values."""

    def __init__(self, robot, domain):
        inter = robot.intermediate
        self.robot = robot
        self.n = robot.n_joints
        edges = domain.edges
        self.joint_edges: list[list[int]] = []  # per robot joint: edges whose parent drives it
        self.axes = np.zeros((self.n, 3))
        self.signs = np.ones(self.n)
        self.q0 = np.zeros(self.n)
        self.skel_joint = np.full(self.n, -1)
        first_joint: dict[str, int] = {}
        for j in reversed(inter.actuated):  # "the first wins" as in IntermediateSkeleton.q_from_rotations
            first_joint[inter.robot_joint[j]] = j
        for i, name in enumerate(robot.joint_names):
            j = first_joint.get(name)
            if j is None:
                self.joint_edges.append([])
                continue
            self.skel_joint[i] = j
            self.axes[i] = inter.axis[j]
            self.signs[i] = inter.sign[j]
            self.q0[i] = inter.tpose.get(name, 0.0)
            self.joint_edges.append([k for k, (a, _) in enumerate(edges) if a == j])
        self.lo = robot.joint_ranges[:, 0].copy()
        self.hi = robot.joint_ranges[:, 1].copy()
        self.home = robot.home.copy()

    # -- numpy -----------------------------------------------------------------------
    def raw_angles(self, quats: np.ndarray, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """``(T, n)`` joint values (not yet unwrapped/clamped) and ``(T, n)`` validity from ``(T, E, 4)``."""
        T = quats.shape[0]
        q = np.tile(self.home, (T, 1)).astype(np.float64)
        ok = np.zeros((T, self.n), dtype=bool)
        for i, ks in enumerate(self.joint_edges):
            if not ks:
                continue
            qq = quats[:, ks[0]].astype(np.float64)
            for k in ks[1:]:
                o = quats[:, k]
                s = np.sign(np.sum(o * qq, -1, keepdims=True))
                qq = qq + np.where(s == 0, 1.0, s) * o
            w = qq[:, 0]
            p = qq[:, 1:] @ self.axes[i]
            flip = w < 0
            w, p = np.where(flip, -w, w), np.where(flip, -p, p)
            theta = 2.0 * np.arctan2(p, w)
            q[:, i] = self.q0[i] + self.signs[i] * theta
            ok[:, i] = np.hypot(w, p) >= eps
        return q, ok

    def wrap_clamp(self, q: np.ndarray, prev: np.ndarray | None) -> np.ndarray:
        """One frame ``(n,)``: shift by 2 pi k into the range (closest to ``prev``), then clamp."""
        return np.clip(self.wrap(q, prev), self.lo, self.hi)

    def angles(self, quats: np.ndarray, prev: np.ndarray | None = None) -> tuple[np.ndarray, int]:
        """``(T, n)`` unwrapped, clamped joint values and the number of raw joint-frames beyond the limits."""
        raw, ok = self.raw_angles(quats)
        out = np.empty_like(raw)
        beyond = 0
        p = prev
        for t in range(raw.shape[0]):
            r = raw[t] if p is None else np.where(ok[t], raw[t], p)
            u = self.wrap(r, p)
            beyond += int(np.sum((u < self.lo - 1e-9) | (u > self.hi + 1e-9)))
            out[t] = p = np.clip(u, self.lo, self.hi)
        return out, beyond

    def wrap(self, q: np.ndarray, prev: np.ndarray | None) -> np.ndarray:
        """Shift each value by 2 pi k into its range (or nearest it), closest to ``prev`` (or home)."""
        ref = self.home if prev is None else prev
        best = q.copy()
        best_cost = np.full(self.n, np.inf)
        for k in (-2, -1, 0, 1, 2):
            c = q + k * TWO_PI
            outside = np.maximum(self.lo - c, 0) + np.maximum(c - self.hi, 0)
            cost = outside * 1e3 + np.abs(c - ref)
            better = cost < best_cost
            best = np.where(better, c, best)
            best_cost = np.where(better, cost, best_cost)
        return best

    # -- torch (validation: what the robot would execute) -----------------------------
    def torch_tables(self, device):
        if getattr(self, "_tables", None) is None or self._tables[0].device != torch.device(device):
            edge = torch.tensor([ks[0] if ks else 0 for ks in self.joint_edges], device=device)
            has = torch.tensor([1.0 if ks else 0.0 for ks in self.joint_edges], device=device)
            f = lambda a: torch.tensor(a, dtype=torch.float32, device=device)
            self._tables = (edge, has, f(self.axes), f(self.signs), f(self.q0), f(self.lo), f(self.hi), f(self.home))
        return self._tables

    def torch_angles(self, q):
        """``(..., n)`` clamped joint values from edge quaternions ``(..., E, 4)`` (per frame, no temporal unwrap)."""
        edge, has, axes, signs, q0, lo, hi, home = self.torch_tables(q.device)
        return torch.minimum(torch.maximum(self.torch_angles_unclamped(q), lo), hi)

    def torch_angles_unclamped(self, q):
        """Like :meth:`torch_angles`, moved into the range by 2 pi k where possible but not clamped."""
        edge, has, axes, signs, q0, lo, hi, home = self.torch_tables(q.device)
        qe = q[..., edge, :]
        w = qe[..., 0]
        p = (qe[..., 1:] * axes).sum(-1)
        s = torch.where(w < 0, -1.0, 1.0)
        theta = 2.0 * torch.atan2(p * s, w * s)
        val = q0 + signs * theta
        cands = torch.stack([val + k * TWO_PI for k in (-1, 0, 1)], -1)
        outside = (lo[..., None] - cands).clamp_min(0) + (cands - hi[..., None]).clamp_min(0)
        cost = outside * 1e3 + (cands - home[..., None]).abs()
        val = torch.gather(cands, -1, cost.argmin(-1, keepdim=True))[..., 0]
        return torch.where(has > 0, val, home.expand_as(val))

    def torch_limit_excess(self, q):
        """Mean squared distance (rad) of the twist angles beyond the ranges; differentiable."""
        edge, has, axes, signs, q0, lo, hi, home = self.torch_tables(q.device)
        val = self.torch_angles_unclamped(q)
        ex = (lo - val).clamp_min(0) + (val - hi).clamp_min(0)
        return (ex.pow(2) * has).mean()

    def torch_edge_quats(self, angles, n_edges: int):
        """Edge quaternions ``(..., E, 4)`` (w >= 0) for joint values ``(..., n)``; non-actuated edges identity."""
        edge, has, axes, signs, q0, lo, hi, home = self.torch_tables(angles.device)
        theta = signs * (angles - q0)
        half = 0.5 * theta
        qj = torch.cat([torch.cos(half)[..., None], torch.sin(half)[..., None] * axes], -1)
        qj = torch.where(qj[..., :1] < 0, -qj, qj)
        out = torch.zeros(angles.shape[:-1] + (n_edges, 4), device=angles.device, dtype=angles.dtype)
        out[..., 0] = 1.0
        for i, ks in enumerate(self.joint_edges):
            for k in ks:
                out[..., k, :] = qj[..., i, :]
        return out


def limit_velocity(q: np.ndarray, times: np.ndarray, vmax: np.ndarray) -> np.ndarray:
    """``(T, n)`` joint values with every step's speed at most ``vmax`` (rad/s), zero phase.

    The mean of a forward and a backward rate-limited pass: each pass keeps every
    step within ``vmax * dt``, so their mean does too, and the mean does not lag
    the way a one-sided limiter does. Values stay inside any interval that holds
    the input (both passes do).
    """
    q = np.asarray(q, dtype=np.float64)
    if len(q) < 2:
        return q.copy()
    step = np.diff(np.asarray(times, dtype=np.float64))[:, None] * np.asarray(vmax, dtype=np.float64)[None]
    fwd = q.copy()
    for t in range(1, len(q)):
        fwd[t] = fwd[t - 1] + np.clip(q[t] - fwd[t - 1], -step[t - 1], step[t - 1])
    bwd = q.copy()
    for t in range(len(q) - 2, -1, -1):
        bwd[t] = bwd[t + 1] + np.clip(q[t] - bwd[t + 1], -step[t], step[t])
    return 0.5 * (fwd + bwd)
