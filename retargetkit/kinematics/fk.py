"""Forward kinematics of joint trees, batched, in numpy and (differentiable) torch.

Convention (BVH): joint ``j`` sits at ``P[p] + R[p] @ t[j]`` where ``p`` is its
parent, ``t[j]`` its local translation and ``R[j] = R[p] @ r[j]`` with
``r[j]`` its local rotation. A root sits at its translation ``t[0]`` and
has world rotation ``r[0]``.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from retargetkit.kinematics import rotations as rot


def _check_parents(parents: Sequence[int], n_joints: int) -> list[int]:
    parents = [int(p) for p in parents]
    if len(parents) != n_joints:
        raise ValueError(f"{len(parents)} parents for {n_joints} joints")
    for j, p in enumerate(parents):
        if not -1 <= p < j:
            raise ValueError(f"joint {j}: parent {p} must be -1 or come before the joint")
    return parents


def _levels(parents: Sequence[int]) -> list[np.ndarray]:
    """Joint indices grouped by depth in the tree (roots first)."""
    depth: list[int] = []
    for p in parents:
        depth.append(0 if p < 0 else depth[p] + 1)
    groups: dict[int, list[int]] = {}
    for j, d in enumerate(depth):
        groups.setdefault(d, []).append(j)
    return [np.array(groups[d], dtype=np.intp) for d in sorted(groups)]


def _fk_single(par: list[int], t: list[list[float]], r: list[list[float]]) -> tuple[list, list]:
    """:func:`forward_kinematics` of one pose, the same arithmetic in Python floats."""
    pos: list = [None] * len(par)
    wrot: list = [None] * len(par)
    for j, p in enumerate(par):
        if p < 0:
            pos[j], wrot[j] = list(t[j]), list(r[j])
            continue
        aw, ax, ay, az = wrot[p]
        bw, bx, by, bz = r[j]
        wrot[j] = [aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                   aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw]
        vx, vy, vz = t[j]
        tx = 2.0 * (ay * vz - az * vy)
        ty = 2.0 * (az * vx - ax * vz)
        tz = 2.0 * (ax * vy - ay * vx)
        px, py, pz = pos[p]
        pos[j] = [px + (vx + aw * tx + (ay * tz - az * ty)), py + (vy + aw * ty + (az * tx - ax * tz)),
                  pz + (vz + aw * tz + (ax * ty - ay * tx))]
    return pos, wrot


def forward_kinematics(
    parents: Sequence[int], translations: np.ndarray, rotations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World positions and rotations of a joint tree.

    Args:
        parents: parent index per joint (root ``-1``; parents before children).
        translations: local translations ``(..., J, 3)``; broadcast over
            leading dims, so ``(J, 3)`` rest offsets work with ``(T, J, 4)``
            rotations (the root translation then being ``translations[0]``).
        rotations: local rotations ``(..., J, 4)``.

    Returns:
        ``(positions (..., J, 3), world_rotations (..., J, 4))``.
    """
    rotations = np.asarray(rotations, dtype=np.float64)
    translations = np.asarray(translations, dtype=np.float64)
    if rotations.ndim < 2 or rotations.shape[-1] != 4:
        raise ValueError(f"rotations must be (..., J, 4), got {rotations.shape}")
    if translations.ndim < 2 or translations.shape[-1] != 3:
        raise ValueError(f"translations must be (..., J, 3), got {translations.shape}")
    shape = np.broadcast_shapes(rotations.shape[:-1], translations.shape[:-1])
    lead, J = shape[:-1], shape[-1]
    par = np.array(_check_parents(parents, J), dtype=np.intp)
    n = int(np.prod(lead, dtype=np.int64))
    if n == 1:  # one pose (a live step): plain floats beat a few hundred tiny numpy calls
        r1 = np.broadcast_to(rotations, shape + (4,)).reshape(J, 4)
        t1 = np.broadcast_to(translations, shape + (3,)).reshape(J, 3)
        p1, w1 = _fk_single(par.tolist(), t1.tolist(), r1.tolist())
        return np.array(p1).reshape(lead + (J, 3)), np.array(w1).reshape(lead + (J, 4))
    # Work joint-major with each quaternion/vector component contiguous over
    # the batch, ``(J, 4, N)``, and all joints of one tree depth at once: a few
    # dozen large numpy operations per level instead of many small ones per joint.
    r = np.broadcast_to(rotations, shape + (4,)).reshape(n, J, 4).transpose(1, 2, 0)
    t = np.broadcast_to(translations, shape + (3,)).reshape(n, J, 3).transpose(1, 2, 0)
    pos = np.empty((J, 3, n))
    wrot = np.empty((J, 4, n))
    levels = _levels(par)
    pos[levels[0]] = t[levels[0]]
    wrot[levels[0]] = r[levels[0]]
    for idx in levels[1:]:
        a = wrot[par[idx]]  # parents' world rotations (copies)
        b = r[idx]
        v = t[idx]
        aw, ax, ay, az = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
        bw, bx, by, bz = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
        q = np.empty_like(a)
        q[:, 0] = aw * bw - ax * bx - ay * by - az * bz
        q[:, 1] = aw * bx + ax * bw + ay * bz - az * by
        q[:, 2] = aw * by - ax * bz + ay * bw + az * bx
        q[:, 3] = aw * bz + ax * by - ay * bx + az * bw
        wrot[idx] = q
        # rotate v by a: v + w t + u x t with t = 2 u x v
        vx, vy, vz = v[:, 0], v[:, 1], v[:, 2]
        tx = 2.0 * (ay * vz - az * vy)
        ty = 2.0 * (az * vx - ax * vz)
        tz = 2.0 * (ax * vy - ay * vx)
        p = pos[par[idx]]  # parents' positions (copies)
        p[:, 0] += vx + aw * tx + (ay * tz - az * ty)
        p[:, 1] += vy + aw * ty + (az * tx - ax * tz)
        p[:, 2] += vz + aw * tz + (ax * ty - ay * tx)
        pos[idx] = p
    positions = np.ascontiguousarray(pos.transpose(2, 0, 1)).reshape(lead + (J, 3))
    world = np.ascontiguousarray(wrot.transpose(2, 0, 1)).reshape(lead + (J, 4))
    return positions, world


# -- torch -------------------------------------------------------------------
def _torch():
    import torch

    return torch


def quat_multiply_torch(a, b):
    """Hamilton product of torch quaternions ``(..., 4)``, w first."""
    return _torch().stack(rot.hamilton(a.unbind(-1), b.unbind(-1)), dim=-1)


def quat_rotate_torch(q, v):
    """Rotate torch vectors ``(..., 3)`` by unit quaternions ``(..., 4)``."""
    torch = _torch()
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def forward_kinematics_torch(parents: Sequence[int], translations, rotations, normalize: bool = True):
    """Differentiable torch version of :func:`forward_kinematics`.

    ``rotations`` need not be unit: with ``normalize`` they are normalised
    first (as a network's raw output would need).
    """
    torch = _torch()
    if normalize:
        rotations = rotations / rotations.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    shape = torch.broadcast_shapes(rotations.shape[:-1], translations.shape[:-1])
    rotations = rotations.expand(shape + (4,))
    translations = translations.expand(shape + (3,))
    parents = _check_parents(parents, shape[-1])
    pos: list = []
    wrot: list = []
    for j, p in enumerate(parents):
        if p < 0:
            pos.append(translations[..., j, :])
            wrot.append(rotations[..., j, :])
        else:
            pos.append(pos[p] + quat_rotate_torch(wrot[p], translations[..., j, :]))
            wrot.append(quat_multiply_torch(wrot[p], rotations[..., j, :]))
    return torch.stack(pos, dim=-2), torch.stack(wrot, dim=-2)
