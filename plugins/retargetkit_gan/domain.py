"""A domain (human or robot): its skeleton in the network's edge representation.

Channels: 4 per slot. Edge slot ``k`` holds the quaternion (w, x, y, z) of
its parent joint's local rotation; the global slot holds the root channels
(``root: none``: zeros; ``root: window``: the root position relative to the
window's first frame, in metres, plus a zero pad channel; ``root: velocity``,
the whole body: the pelvis's velocity and turn in its heading frame, :mod:`.root`).

Units: all positions here are metres. ``height`` is the rest-pose chain
length from the root to the head end effector (the paper's "head height
1.0"). Each end effector ``head``, ``left_hand``, ``right_hand`` (the joint
of that body role: head joint, wrist; else the declared end effector) has a limb
base (head: the root; hands: the shoulder, i.e. the ``*_upper_arm`` role or
else the first joint below the branch point) and a limb length (rest chain
length base -> end effector), used to normalise per chain.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import torch
from torch import nn

from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.skeleton import Skeleton

from .topology import Hierarchy, hierarchy_of

EE_ROLES = ("head", "left_hand", "right_hand")
#: the whole body's feet (both domains must have them: ``model.body: whole``)
FOOT_ROLES = ("left_foot", "right_foot")
ROOT_MODES = ("none", "window", "velocity")


@dataclass
class EndEffector:
    role: str
    joint: int
    base: int
    length: float  # metres


@dataclass
class Domain:
    """Static facts of one domain's skeleton."""

    name: str
    skeleton: Skeleton
    hierarchy: Hierarchy
    height: float
    end_effectors: list[EndEffector]
    axes: np.ndarray | None = None  # (J, 3) twist axis per joint (robot), zeros = fixed
    root_mode: str = "none"
    real_joints: list[int] = field(default_factory=list)  # joints that count in errors (not tips)

    @property
    def edges(self) -> tuple[tuple[int, int], ...]:
        return self.hierarchy.base.edges

    @property
    def n_slots(self) -> int:
        return self.hierarchy.base.n_slots

    @property
    def n_channels(self) -> int:
        return 4 * self.n_slots

    @property
    def offsets_m(self) -> np.ndarray:
        return self.skeleton.offsets * self.skeleton.scale_to_m

    def static_input(self) -> np.ndarray:
        """``(slots * 3,)`` T-pose bone vectors (edge child's offset, metres); global slot zeros."""
        off = self.offsets_m
        s = np.zeros((self.n_slots, 3))
        for k, (_, c) in enumerate(self.edges):
            s[k] = off[c]
        return s.reshape(-1).astype(np.float32)

    # -- numpy: motion -> features ---------------------------------------------------
    def features(self, rotations: np.ndarray, root: np.ndarray | None = None) -> np.ndarray:
        """``(T, slots * 4)`` from local rotations ``(T, J, 4)`` and the root: ``root: window`` its
        positions ``(T, 3)`` (skeleton units), ``root: velocity`` its channels ``(T, 4)`` (:mod:`.root`)."""
        T = rotations.shape[0]
        out = np.zeros((T, self.n_slots, 4), dtype=np.float64)
        parents = [a for a, _ in self.edges]
        out[:, : len(parents)] = rotations[:, parents]
        if self.root_mode == "window" and root is not None:
            out[:, -1, :3] = root * self.skeleton.scale_to_m
        elif self.root_mode == "velocity" and root is not None:
            out[:, -1, :] = root
        return out.reshape(T, -1)

    def joint_rotations(self, quats: np.ndarray) -> np.ndarray:
        """Local joint rotations ``(..., J, 4)`` from edge quaternions ``(..., E, 4)``.

        A branching joint's copies are sign-aligned to its first edge and averaged;
        joints without an outgoing edge (leaves) get the identity.
        """
        J = self.skeleton.n_joints
        out = rot.identity(quats.shape[:-2] + (J,))
        by_parent: dict[int, list[int]] = {}
        for k, (a, _) in enumerate(self.edges):
            by_parent.setdefault(a, []).append(k)
        for j, ks in by_parent.items():
            q = quats[..., ks[0], :]
            if len(ks) > 1:
                acc = q.copy()
                for k in ks[1:]:
                    other = quats[..., k, :]
                    s = np.sign(np.sum(other * q, axis=-1, keepdims=True))
                    acc = acc + np.where(s == 0, 1.0, s) * other
                q = acc
            out[..., j, :] = rot.normalize(q)
        return out


def _limb_base(sk: Skeleton, h: Hierarchy, role: str, axes: np.ndarray | None = None) -> int:
    if role == "head":
        if axes is None:
            return 0  # a free root: its rotation moves the head
        # fixed root (robot base): the first joint towards the head that can rotate (the waist)
        head = sk.index(sk.roles["head"]) if "head" in sk.roles else sk.role_index("head")
        for j in sk.chain(0, head):
            if np.linalg.norm(axes[j]) > 0:
                return j
        return 0
    side, part = role.split("_", 1)
    upper = f"{side}_upper_leg" if part == "foot" else f"{side}_upper_arm"
    if sk.has_role(upper):
        return sk.role_index(upper)
    lv = h.base
    chain = lv.chains[lv.chain_labels.index(role)]
    return lv.edges[chain[0]][1]


def make_domain(name: str, skeleton: Skeleton, pools: Sequence[str] = ("pair", "pair", "collapse"),
                axes: np.ndarray | None = None, root_mode: str = "none", real_joints: list[int] | None = None,
                feet: bool = False) -> Domain:
    """``feet``: the whole body's feet are end effectors too (after the head and hands)."""
    if root_mode not in ROOT_MODES:
        raise ValueError(f"root_mode: expected one of {', '.join(ROOT_MODES)}, got {root_mode!r}")
    h = hierarchy_of(skeleton, pools)
    scale = skeleton.scale_to_m
    ees = []
    for role in EE_ROLES + (FOOT_ROLES if feet else ()):
        # the body role (wrist, head joint) first: the robot's end_effectors are tips beyond them
        j = skeleton.index(skeleton.roles[role]) if role in skeleton.roles else skeleton.role_index(role)
        b = _limb_base(skeleton, h, role, None if root_mode == "velocity" else axes)  # a floating base tilts the head
        ees.append(EndEffector(role, j, b, skeleton.chain_length(b, j) * scale))
    height = ees[0].length  # head limb: root (or first moving joint) -> head
    if real_joints is None:
        real_joints = list(range(skeleton.n_joints))
    return Domain(name, skeleton, h, height, ees, axes, root_mode, real_joints)


class Kinematics(nn.Module):
    """Differentiable edge FK of a domain (torch), with the robot's twist projection ``f_r``.

    Input: denormalised features ``(B, slots * 4, T)``. Output joint positions
    ``(B, T, J, 3)`` in metres, root at the origin (plus the global slot's
    translation with ``root: window``).
    """

    def __init__(self, domain: Domain):
        super().__init__()
        self.domain = domain
        edges = domain.edges
        E = len(edges)
        J = domain.skeleton.n_joints
        self.E, self.J = E, J
        self.register_buffer("offsets", torch.tensor(domain.offsets_m, dtype=torch.float32), persistent=False)
        # edge whose child is joint a (the parent edge of an edge leaving a), -1 at the root
        into = {c: k for k, (_, c) in enumerate(edges)}
        parent_edge = [into.get(a, -1) for a, _ in edges]
        depth = []
        for k in range(E):
            depth.append(0 if parent_edge[k] < 0 else depth[parent_edge[k]] + 1)
        self.groups: list[tuple[list[int], list[int], list[int], list[int]]] = []
        for d in range(max(depth) + 1):
            ks = [k for k in range(E) if depth[k] == d]
            self.groups.append((ks, [parent_edge[k] for k in ks], [edges[k][0] for k in ks], [edges[k][1] for k in ks]))
        self.root_joint = edges[0][0]
        if domain.axes is not None:
            ax = np.zeros((E, 3))
            act = np.zeros(E)
            for k, (a, _) in enumerate(edges):
                n = np.linalg.norm(domain.axes[a])
                if n > 0:
                    ax[k] = domain.axes[a] / n
                    act[k] = 1.0
            # the root stays free (floating base); other fixed/dummy joints become the identity
            free = np.array([1.0 if a == 0 else 0.0 for a, _ in edges])
            self.register_buffer("edge_axes", torch.tensor(ax, dtype=torch.float32), persistent=False)
            self.register_buffer("edge_actuated", torch.tensor(act, dtype=torch.float32), persistent=False)
            self.register_buffer("edge_free", torch.tensor(free * (1 - act), dtype=torch.float32), persistent=False)
        else:
            self.edge_axes = None

    def quats(self, x):
        """``(B, T, E, 4)`` unit quaternions and ``(B, T, 3)`` root channels from features."""
        B, _, T = x.shape
        v = x.reshape(B, -1, 4, T).permute(0, 3, 1, 2).contiguous()
        q = v[:, :, : self.E]
        q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-8)
        return q, v[:, :, self.E, :3]

    def project(self, q):
        """``f_r``'s rotations: the twist of each actuated edge about its axis; fixed edges identity."""
        a = self.edge_axes
        proj = (q[..., 1:] * a).sum(-1, keepdim=True)
        tw = torch.cat([q[..., :1], proj * a], dim=-1)
        tw = tw / tw.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        ident = torch.zeros_like(q)
        ident[..., 0] = 1.0
        act = self.edge_actuated[:, None]
        free = self.edge_free[:, None]
        return act * tw + free * q + (1 - act - free) * ident

    def fk_quats(self, q, root=None):
        """Joint positions ``(B, T, J, 3)`` from edge quaternions ``(B, T, E, 4)`` (depth by depth)."""
        return self.fk_world(q, root)[0]

    def fk_world(self, q, root=None):
        """Joint positions ``(B, T, J, 3)`` and each edge's world rotation ``(B, T, E, 4)`` (its parent
        joint's rotation away from the rest pose, a T-pose in both domains) from edge quaternions."""
        B, T = q.shape[:2]
        qs = q.unbind(2)
        world: list = [None] * self.E
        zero = q.new_zeros(B, T, 3)
        pos: list = [zero] * self.J
        for ks, pe, pj, cj in self.groups:
            qk = torch.stack([qs[k] for k in ks], 2)
            w = qk if pe[0] < 0 else _qmul(torch.stack([world[e] for e in pe], 2), qk)
            base = torch.stack([pos[j] for j in pj], 2)
            off = self.offsets[cj].expand(B, T, len(cj), 3)
            p = base + _qrot(w, off)
            for k, wk in zip(ks, w.unbind(2)):
                world[k] = wk
            for c, pc in zip(cj, p.unbind(2)):
                pos[c] = pc
        out = torch.stack(pos, 2)
        if root is not None and self.domain.root_mode == "window":
            out = out + root[:, :, None, :]
        return out, torch.stack(world, 2)

    def forward(self, x, project: bool = False):
        q, root = self.quats(x)
        if project:
            q = self.project(q)
        return self.fk_quats(q, root)


def _qmul(a, b):
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], dim=-1)


def _qrot(q, v):
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def slot_positions(domain: Domain, pos):
    """D input ``(B, slots * 3, T)``: each edge's child position ÷ height; global slot zero."""
    B, T = pos.shape[:2]
    cj = torch.tensor([c for _, c in domain.edges], device=pos.device)
    p = pos[:, :, cj] / domain.height
    p = torch.cat([p, p.new_zeros(B, T, 1, 3)], dim=2)
    return p.permute(0, 2, 3, 1).reshape(B, -1, T)
