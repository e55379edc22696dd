"""Forward kinematics of joint trees, batched, in numpy and (differentiable) torch.

Convention (BVH): joint ``j`` sits at ``P[p] + R[p] @ t[j]`` where ``p`` is its
parent, ``t[j]`` its local translation and ``R[j] = R[p] @ r[j]`` with
``r[j]`` its local rotation. The root sits at ``t[0]`` rotated by ``r[0]``.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from . import rotations as rot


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
    shape = np.broadcast_shapes(rotations.shape[:-1], translations.shape[:-1])
    rotations = np.broadcast_to(rotations, shape + (4,))
    translations = np.broadcast_to(translations, shape + (3,))
    J = shape[-1]
    pos = np.empty(shape + (3,))
    wrot = np.empty(shape + (4,))
    for j in range(J):
        p = parents[j]
        if p < 0:
            pos[..., j, :] = translations[..., j, :]
            wrot[..., j, :] = rotations[..., j, :]
        else:
            pos[..., j, :] = pos[..., p, :] + rot.rotate(wrot[..., p, :], translations[..., j, :])
            wrot[..., j, :] = rot.multiply(wrot[..., p, :], rotations[..., j, :])
    return pos, wrot


# -- torch -------------------------------------------------------------------
def _torch():
    import torch

    return torch


def quat_multiply_torch(a, b):
    """Hamilton product of torch quaternions ``(..., 4)``, w first."""
    torch = _torch()
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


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
