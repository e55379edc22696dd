"""Human-skeleton adapter: re-express a motion on another profile's skeleton.

Joints are matched by their semantic roles (see the human profiles). For
every role joint of the target skeleton, its world rotation is chosen so
that the bones to its *role children* (the nearest descendants that have a
role) point where the corresponding source bones point:

- one role child: the exact rotation taking the rest bone onto the source
  bone direction, with the twist about it chosen so that the next bone
  (to the grandchild) lies in the same plane as in the source;
- several role children (pelvis, chest): the best rotation in the least
  squares sense (Wahba/Kabsch) over the unit bone directions.

Joints without a role keep their rest rotation relative to their parent, so
a chain of unmapped joints (mocopi's torso_2..6) bends as a whole. Bone
lengths stay the target's; the pelvis translation is scaled by the ratio of
the two skeletons' leg (or spine) lengths. Roles without role children
(hands, head) keep their parent's orientation: positions carry no twist.
"""

from __future__ import annotations

import numpy as np

from . import rotations as rot
from .errors import ProfileError
from .fk import forward_kinematics
from .motion import Motion
from .skeleton import Skeleton


def _role_of(sk: Skeleton) -> dict[int, str]:
    out: dict[int, str] = {}
    for role, joint in sk.roles.items():
        out.setdefault(sk.index(joint), role)
    return out


def _role_children(sk: Skeleton, roles: dict[int, str]) -> dict[int, list[int]]:
    """For each joint, the nearest descendants that have a role."""
    out: dict[int, list[int]] = {j: [] for j in range(sk.n_joints)}
    for j in range(sk.n_joints):
        if j not in roles:
            continue
        p = sk.parents[j]
        while p >= 0 and p not in roles:
            p = sk.parents[p]
        if p >= 0:
            out[p].append(j)
    return out


def mapped_bones(source: Skeleton, target: Skeleton) -> list[tuple[str, str]]:
    """Role pairs (parent role, child role) that are bones in both skeletons' role trees."""
    def pairs(sk: Skeleton) -> set[tuple[str, str]]:
        roles = _role_of(sk)
        kids = _role_children(sk, roles)
        return {(roles[j], roles[c]) for j, cs in kids.items() for c in cs if j in roles}

    return sorted(pairs(source) & pairs(target))


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _frame(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal frames (columns) from a primary and a secondary vector; also a validity mask."""
    e1 = _normalize(a)
    b_perp = b - np.sum(b * e1, axis=-1, keepdims=True) * e1
    n = np.linalg.norm(b_perp, axis=-1)
    e2 = b_perp / np.maximum(n, 1e-12)[..., None]
    e3 = np.cross(e1, e2)
    return np.stack([e1, e2, e3], axis=-1), n > 1e-3 * np.maximum(np.linalg.norm(b, axis=-1), 1e-12)


def _swing(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Rotation matrices taking direction ``a`` onto ``d`` by the shortest arc."""
    a, d = _normalize(a), _normalize(d)
    a = np.broadcast_to(a, d.shape)
    axis = np.cross(a, d)
    s = np.linalg.norm(axis, axis=-1)
    c = np.sum(a * d, axis=-1)
    angle = np.arctan2(s, c)
    fallback = np.cross(a, np.array([1.0, 0.0, 0.0]))
    fallback = np.where(np.linalg.norm(fallback, axis=-1, keepdims=True) < 1e-6, np.cross(a, np.array([0.0, 1.0, 0.0])), fallback)
    axis = np.where(s[..., None] > 1e-9, axis, fallback)
    return rot.to_matrix(rot.from_axis_angle(_normalize(axis), angle))


def _wahba(rest: np.ndarray, world: np.ndarray) -> np.ndarray:
    """Best rotations (T, 3, 3) with R @ rest[k] ~ world[:, k] (unit vectors, equal weights)."""
    b = np.einsum("tki,kj->tij", world, rest)
    u, _, vt = np.linalg.svd(b)
    d = np.sign(np.linalg.det(u @ vt))
    fix = np.ones(u.shape[:-1])
    fix[..., -1] = d
    return (u * fix[..., None, :]) @ vt


def _chain_vector(sk: Skeleton, start: int, end: int) -> np.ndarray:
    """Rest vector from ``start`` to descendant ``end`` in ``start``'s frame (rest rotations identity)."""
    return sk.offsets[sk.chain(start, end)[1:]].sum(axis=0)


def _limb_length(sk: Skeleton) -> float:
    for a, b in (("left_upper_leg", "left_foot"), ("right_upper_leg", "right_foot"), ("pelvis", "head")):
        if sk.has_role(a) and sk.has_role(b):
            return sk.chain_length(sk.role_index(a), sk.role_index(b)) * sk.scale_to_m
    raise ProfileError("skeleton needs leg roles or pelvis and head roles to be adapted")


def adapt_motion(motion: Motion, target: Skeleton) -> Motion:
    """``motion`` re-expressed on ``target`` (another profile's skeleton with roles)."""
    src = motion.skeleton
    if not src.roles or not target.roles:
        raise ProfileError("both skeletons need profile roles to adapt a motion")
    if not src.has_role("pelvis") or not target.has_role("pelvis"):
        raise ProfileError("both skeletons need a 'pelvis' role to adapt a motion")
    pos = motion.positions()
    T = motion.n_frames
    t_roles = _role_of(target)
    kids = _role_children(target, t_roles)
    src_pos = {r: pos[:, src.role_index(r)] for r in set(t_roles.values()) if src.has_role(r)}

    world = np.broadcast_to(np.eye(3), (T, target.n_joints, 3, 3)).copy()
    local = rot.identity((T, target.n_joints))
    for j in range(target.n_joints):
        p = target.parents[j]
        parent_world = world[:, p] if p >= 0 else np.broadcast_to(np.eye(3), (T, 3, 3))
        children = [c for c in kids[j] if t_roles[c] in src_pos] if j in t_roles and t_roles[j] in src_pos else []
        if not children:
            world[:, j] = parent_world
            continue
        here = src_pos[t_roles[j]]
        rest = np.array([_chain_vector(target, j, c) for c in children])
        dirs = np.stack([src_pos[t_roles[c]] - here for c in children], axis=1)
        if len(children) == 1:
            c = children[0]
            grand = [g for g in kids[c] if t_roles[g] in src_pos]
            swing = _swing(rest[0], dirs[:, 0])
            g_world = swing
            if len(grand) == 1:
                g = grand[0]
                rest_frame, ok_rest = _frame(rest[0], _chain_vector(target, j, g) - rest[0])
                src_frame, ok_src = _frame(dirs[:, 0], src_pos[t_roles[g]] - src_pos[t_roles[c]])
                if ok_rest:
                    aligned = src_frame @ rest_frame.T
                    g_world = np.where(ok_src[:, None, None], aligned, swing)
            world[:, j] = g_world
        else:
            world[:, j] = _wahba(_normalize(rest), _normalize(dirs))
        local_m = np.swapaxes(parent_world, -1, -2) @ world[:, j]
        local[:, j] = rot.from_matrix(local_m)

    # translation: the pelvis follows the source pelvis, scaled by limb length
    scale = _limb_length(target) / _limb_length(src) * src.scale_to_m / target.scale_to_m
    pelvis_t = target.role_index("pelvis")
    pelvis_pos = src_pos["pelvis"] * scale
    translations = np.broadcast_to(target.offsets, (T, target.n_joints, 3)).copy()
    if pelvis_t == 0:
        root = pelvis_pos
        joint_t = None
    else:
        # ancestors of the pelvis keep their rest rotations and offsets
        base, _ = forward_kinematics(target.parents[: pelvis_t + 1], target.offsets[: pelvis_t + 1], rot.identity((pelvis_t + 1,)))
        parent_pos = base[target.parents[pelvis_t]]
        translations[:, pelvis_t] = pelvis_pos - parent_pos
        root = np.broadcast_to(target.offsets[0], (T, 3)).copy()
        joint_t = translations
    rotations = rot.make_continuous(local)
    return Motion(target, rotations, root, motion.fps, joint_translations=joint_t)


def bone_direction_errors_deg(a: Motion, b: Motion, pairs: list[tuple[str, str]]) -> np.ndarray:
    """Angle (deg) between corresponding role bones of two motions, ``(T, len(pairs))``."""
    pa, pb = a.positions(), b.positions()
    out = []
    for r0, r1 in pairs:
        da = pa[:, a.skeleton.role_index(r1)] - pa[:, a.skeleton.role_index(r0)]
        db = pb[:, b.skeleton.role_index(r1)] - pb[:, b.skeleton.role_index(r0)]
        cos = np.sum(_normalize(da) * _normalize(db), axis=-1)
        out.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.stack(out, axis=1)
