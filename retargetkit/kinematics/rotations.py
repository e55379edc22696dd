"""Quaternion and Euler-angle utilities (numpy).

Quaternions are Hamilton, ``w`` first, shape ``(..., 4)``. All functions
broadcast over leading dimensions.
"""

from __future__ import annotations

import numpy as np

_AXES = {"X": 0, "Y": 1, "Z": 2}
EPS = 1e-9


def normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions; a zero quaternion becomes the identity."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    out = np.where(n > EPS, q / np.maximum(n, EPS), 0.0)
    out[..., 0] = np.where(n[..., 0] > EPS, out[..., 0], 1.0)
    return out


def identity(shape: tuple[int, ...] = ()) -> np.ndarray:
    """Identity quaternions of the given leading shape."""
    q = np.zeros(shape + (4,))
    q[..., 0] = 1.0
    return q


def hamilton(a, b) -> list:
    """The components ``[w, x, y, z]`` of the Hamilton product ``a * b`` from those of ``a`` and ``b``
    (four arrays each, of any array library: numpy here, torch in :mod:`retargetkit.kinematics.fk`)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    a = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    b = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(hamilton(a, b), axis=-1)


def conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)``."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation by ``angle`` (rad) about unit ``axis``."""
    axis = np.asarray(axis, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)[..., None]
    half = 0.5 * angle
    xyz = np.sin(half) * axis
    w = np.broadcast_to(np.cos(half), xyz.shape[:-1] + (1,))
    return np.concatenate([w, xyz], axis=-1)


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions."""
    w, x, y, z = np.moveaxis(normalize(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (w >= 0) of rotation matrices ``(..., 3, 3)``."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    m00, m01, m02 = m[:, 0, 0], m[:, 0, 1], m[:, 0, 2]
    m10, m11, m12 = m[:, 1, 0], m[:, 1, 1], m[:, 1, 2]
    m20, m21, m22 = m[:, 2, 0], m[:, 2, 1], m[:, 2, 2]
    tr = m00 + m11 + m22
    # Shepperd's method: pick the largest of 4w^2, 4x^2, 4y^2, 4z^2 for stability
    cand = np.stack(
        [
            [tr + 1.0, m21 - m12, m02 - m20, m10 - m01],
            [m21 - m12, 1.0 + m00 - m11 - m22, m01 + m10, m02 + m20],
            [m02 - m20, m01 + m10, 1.0 + m11 - m00 - m22, m12 + m21],
            [m10 - m01, m02 + m20, m12 + m21, 1.0 + m22 - m00 - m11],
        ]
    )  # (case, component, n); row c is 4 q_c * q
    diag = np.stack([cand[0, 0], cand[1, 1], cand[2, 2], cand[3, 3]])
    best = np.argmax(diag, axis=0)
    q = np.take_along_axis(cand, best[None, None, :], axis=0)[0].T  # (n, 4)
    q = normalize(q)
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(shape + (4,))


def _check_order(order: str) -> str:
    order = order.upper()
    if len(order) != 3 or any(c not in _AXES for c in order):
        raise ValueError(f"rotation order must be three of X, Y, Z, got {order!r}")
    return order


def from_euler(angles: np.ndarray, order: str, degrees: bool = True) -> np.ndarray:
    """Quaternions of intrinsic Euler angles in BVH channel order.

    ``order`` is the channel order as written in a BVH file, e.g. ``"ZXY"``
    for ``Zrotation Xrotation Yrotation``: the rotation is
    ``R = R_Z(a0) @ R_X(a1) @ R_Y(a2)``. Repeated axes (``"ZXZ"``) work too.
    """
    order = _check_order(order)
    angles = np.asarray(angles, dtype=np.float64)
    if degrees:
        angles = np.deg2rad(angles)
    q = identity(angles.shape[:-1])
    for i, c in enumerate(order):
        axis = np.zeros(3)
        axis[_AXES[c]] = 1.0
        q = multiply(q, from_axis_angle(axis, angles[..., i]))
    return q


def _axis_rotation_matrix(axis: int, angle: np.ndarray) -> np.ndarray:
    """Matrices ``(..., 3, 3)`` of rotations by ``angle`` (rad) about coordinate ``axis``."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(np.shape(angle) + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def to_euler(q: np.ndarray, order: str, degrees: bool = True) -> np.ndarray:
    """Intrinsic Euler angles in BVH channel order (inverse of :func:`from_euler`).

    Works for the six Tait-Bryan orders (all three axes distinct). The
    result reproduces the rotation to machine precision, also at gimbal
    lock (middle angle +-90 degrees), where the whole remaining rotation is
    put into the first angle and the last one is (nearly) zero. Angles are
    in (-180, 180] (first, last) and [-90, 90] (middle).
    """
    order = _check_order(order)
    if len(set(order)) != 3:
        raise ValueError(f"to_euler needs three distinct axes, got {order!r}")
    m = to_matrix(q)
    i, j, k = (_AXES[c] for c in order)
    # sign of the permutation (i, j, k): +1 for cyclic orders
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    # R = R_i(a) R_j(b) R_k(c): row i is (cos b cos c, -s cos b sin c, s sin b) in (i, j, k)
    cb = np.hypot(m[..., i, i], m[..., i, j])
    b = np.arctan2(sign * m[..., i, k], cb)
    regular = cb > 1e-12
    a_regular = np.arctan2(-sign * m[..., j, k], m[..., k, k])
    # gimbal lock: put all of the remaining rotation into the first angle
    a_lock = np.arctan2(sign * m[..., k, j], m[..., j, j])
    a = np.where(regular, a_regular, a_lock)
    # the last angle from what is left, so that the rotation is reproduced exactly:
    # R_j(b)^T R_i(a)^T R = R_k(c), whose row j is e_j^T R_k(c)
    rest = np.swapaxes(_axis_rotation_matrix(i, a), -1, -2) @ m
    c = np.arctan2(sign * rest[..., j, i], rest[..., j, j])
    out = np.stack([a, b, c], axis=-1)
    return np.rad2deg(out) if degrees else out


def make_continuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip quaternion signs along ``axis`` (time) so neighbours have dot >= 0."""
    q = np.moveaxis(np.array(q, dtype=np.float64, copy=True), axis, 0)
    if q.shape[0] > 1:
        # q'[t] = s[t] q[t] with s[t] = s[t-1] * sign(q[t] . q[t-1]): a cumulative product
        step = np.where(np.sum(q[1:] * q[:-1], axis=-1) < 0, -1.0, 1.0)
        signs = np.concatenate([np.ones((1,) + step.shape[1:]), np.cumprod(step, axis=0)])
        q = q * signs[..., None]
    return np.moveaxis(q, 0, axis)


def swing_twist(q: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split ``q = swing * twist`` where ``twist`` rotates about unit ``axis``.

    Returns ``(swing, twist)``. Where the twist is undefined (a rotation of
    pi about an axis perpendicular to ``axis``) the twist is the identity.
    """
    q = np.asarray(q, dtype=np.float64)
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    proj = np.sum(q[..., 1:] * axis, axis=-1, keepdims=True)
    twist = np.concatenate([q[..., :1], proj * axis * np.ones_like(q[..., 1:])], axis=-1)
    twist = normalize(twist)
    swing = multiply(q, conjugate(twist))
    return swing, twist


def twist_angle(q: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Signed angle (rad, in (-pi, pi]) of the twist of ``q`` about ``axis``."""
    q = np.asarray(q, dtype=np.float64)
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    proj = np.sum(q[..., 1:] * axis, axis=-1)
    w = q[..., 0]
    flip = w < 0
    w = np.where(flip, -w, w)
    proj = np.where(flip, -proj, proj)
    angle = 2.0 * np.arctan2(proj, w)
    # w == 0 with proj < 0 gives -pi: the same rotation as pi, which is in range
    return np.where(angle <= -np.pi, angle + 2.0 * np.pi, angle)


def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation between unit quaternions (shortest path)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0, -b, b)
    dot = np.abs(dot)
    close = dot > 0.9995
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    safe = np.where(close, 1.0, sin)
    wa = np.where(close, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    wb = np.where(close, t, np.sin(t * theta) / safe)
    return normalize(wa * a + wb * b)


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (rad, in [0, pi]) of ``conj(a) * b``."""
    d = multiply(conjugate(normalize(a)), normalize(b))
    # atan2 instead of arccos(|w|): accurate for small angles too
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))
