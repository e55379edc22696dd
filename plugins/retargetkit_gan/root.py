"""The whole body's root channels (``model.root: velocity``): how the pelvis travels and turns.

Both domains remove the heading (the pelvis's yaw about up) from the root rotation, as the upper
body always did, so the network sees a posture and, in the global slot, the motion of the pelvis in
its own heading frame, per frame (backward differences, so a live step can compute them too):

* ``v_forward``, ``v_up``, ``v_left``: the pelvis's velocity (m/s) along the heading's forward, up and
  left axes;
* ``yaw_rate``: the heading's turn (rad/s) about up.

Each domain's channels are normalised by its own statistics, so a human 1.7 m tall and a robot of
1.3 m meet in the latent space as gaits, not as speeds. Inference integrates the robot's channels
back into a path (:func:`integrate`).
"""

from __future__ import annotations

import numpy as np

from retargetkit.kinematics import rotations as rot


def heading(root_rotations: np.ndarray, up: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """Yaw (rad) about ``up`` of the root's forward axis, per frame (unwrapped over a ``(T, 4)`` clip)."""
    f = rot.rotate(root_rotations, np.broadcast_to(forward, root_rotations.shape[:-1] + (3,)))
    left = np.cross(up, forward)
    yaw = np.arctan2(f @ left, f @ forward)
    return np.unwrap(yaw) if yaw.ndim == 1 else yaw


def without_heading(root_rotations: np.ndarray, yaw: np.ndarray, up: np.ndarray) -> np.ndarray:
    """``(T, 4)`` root rotations turned back by ``yaw`` about ``up`` (the posture: tilt and lean)."""
    return rot.normalize(rot.multiply(rot.from_axis_angle(up, -np.asarray(yaw)), root_rotations))


def channels(path_m: np.ndarray, yaw: np.ndarray, up: np.ndarray, forward: np.ndarray, fps: float) -> np.ndarray:
    """``(T, 4)`` ``(v_forward, v_up, v_left, yaw_rate)`` of a pelvis path ``(T, 3)`` (m) and heading ``(T,)``;
    frame 0 (no previous frame) repeats frame 1's."""
    path_m = np.asarray(path_m, dtype=np.float64)
    yaw = np.asarray(yaw, dtype=np.float64)
    T = len(path_m)
    out = np.zeros((T, 4))
    if T < 2:
        return out
    left = np.cross(up, forward)
    d = np.diff(path_m, axis=0) * fps  # (T-1, 3) world velocity
    c, s = np.cos(yaw[1:]), np.sin(yaw[1:])
    fwd_t = c[:, None] * forward + s[:, None] * left   # the heading's forward, per frame
    left_t = -s[:, None] * forward + c[:, None] * left
    out[1:, 0] = np.sum(d * fwd_t, -1)
    out[1:, 1] = d @ up
    out[1:, 2] = np.sum(d * left_t, -1)
    out[1:, 3] = np.diff(yaw) * fps
    out[0] = out[1]
    return out


def integrate(ch: np.ndarray, up: np.ndarray, forward: np.ndarray, fps: float, start: np.ndarray | None = None,
              yaw0: float = 0.0, yaw: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The path ``(T, 3)`` (m, from ``start``) and heading ``(T,)`` whose :func:`channels` are ``ch``.

    ``yaw``: a heading to use instead of integrating ``yaw_rate`` (e.g. the human's own, which does not drift)."""
    ch = np.asarray(ch, dtype=np.float64)
    T = len(ch)
    if yaw is None:
        yaw = yaw0 + np.concatenate([[0.0], np.cumsum(ch[1:, 3]) / fps])
    v = velocity(ch, yaw, up, forward)
    path = np.zeros((T, 3))
    path[1:] = np.cumsum(v[1:], axis=0) / fps
    if start is not None:
        path = path + np.asarray(start, dtype=np.float64)
    return path, np.asarray(yaw, dtype=np.float64)


def velocity(ch: np.ndarray, yaw: np.ndarray, up: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """``(..., 3)`` world velocity (m/s) of root channels ``(..., 4)`` in the heading ``yaw`` ``(...)``."""
    ch = np.asarray(ch, dtype=np.float64)
    yaw = np.asarray(yaw, dtype=np.float64)[..., None]
    left = np.cross(up, forward)
    fwd_t = np.cos(yaw) * forward + np.sin(yaw) * left
    left_t = -np.sin(yaw) * forward + np.cos(yaw) * left
    return ch[..., 0:1] * fwd_t + ch[..., 1:2] * up + ch[..., 2:3] * left_t
