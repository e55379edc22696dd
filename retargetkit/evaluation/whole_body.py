"""Whole-body metrics of a floating-base trajectory: the feet against the floor, the root, the legs.

* **Foot sliding**: each sole's toe-edge midpoint (the part of the foot that stays down longest)
  while the *human's* foot is in contact, at holosoma's threshold of 1 cm/s
  (:func:`retargetkit.evaluation.ground.foot_sliding`).
* **Ground penetration**: the lowest point of any collision geom, per frame, more than 1 cm below
  the floor (z = 0).
* **Floating**: a contact foot's lowest sole corner more than 2 cm above the floor.
* **Root**: the pelvis against its scaled-human target (m), and the distance it travels
  against the target's.
* **Limb-relative feet**: each sole relative to its hip against the targets' (cm).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from retargetkit.evaluation.ground import floating, foot_sliding, ground_penetration
from retargetkit.retargeting.ik.ground_rows import FloorRows
from retargetkit.robots.types import RobotBundle
from retargetkit.trajectory import JointTrajectory


def _stats(d: np.ndarray) -> dict[str, float]:
    return {"mean": float(d.mean()), "p95": float(np.percentile(d, 95)), "max": float(d.max())} if len(d) else {}


def sole_points(robot: RobotBundle, traj: JointTrajectory) -> dict[str, np.ndarray]:
    """Side -> ``(T, 4, 3)`` world sole corners (the two toe corners first) over a trajectory."""
    return _poses(robot, traj, [])[0]


def _poses(robot: RobotBundle, traj: JointTrajectory, frames: list[str]):
    """One FK pass over ``traj``: the sole corners (side -> ``(T, 4, 3)``), the lowest collision geom's
    height above the floor ``(T,)`` and the world positions of ``frames`` ``(T, F, 3)``."""
    kin = robot.kinematics
    rows = FloorRows(kin.model)
    q = robot.trajectory_q(traj)
    soles = {s: np.empty((traj.n_frames, 4, 3)) for s in robot.feet}
    lowest = np.empty(traj.n_frames)
    pos = np.empty((traj.n_frames, len(frames), 3))
    bodies = {s: kin.body_id(robot.frames[sole.frame].body) for s, sole in robot.feet.items()}
    for t in range(traj.n_frames):
        kin.set_q(q[t], traj.root_pos[t], traj.root_quat[t])
        for s, sole in robot.feet.items():
            R = kin.data.xmat[bodies[s]].reshape(3, 3)
            soles[s][t] = kin.frame_position(sole.frame) + sole.corners() @ R.T
        lowest[t] = rows.min_height(kin.data)
        for k, f in enumerate(frames):
            pos[t, k] = kin.frame_position(f)
    return soles, lowest, pos


def whole_body_metrics(robot: RobotBundle, traj: JointTrajectory, targets) -> dict[str, Any]:
    """The whole-body metrics of ``traj`` against its :class:`~retargetkit.retargeting.whole_body.WholeBodyTargets`."""
    if not traj.has_root:
        raise ValueError("whole-body metrics need a trajectory with a root pose")
    fps = traj.fps or targets.upper.fps
    frames = ["pelvis"] + [f"{s}_hip" for s in robot.feet] + [robot.feet[s].frame for s in robot.feet]
    soles, lowest, pos = _poses(robot, traj, frames)
    feet: dict[str, Any] = {}
    for s, pts in soles.items():
        contact = targets.feet[s].contact
        toe = pts[:, :2].mean(axis=1)
        feet[s] = {**foot_sliding(toe, contact, fps), **floating(pts[:, :, 2].min(axis=1), contact)}
    contact_frames = sum(f["contact_frames"] for f in feet.values())
    weighted = lambda k: (sum(f[k] * f["contact_frames"] for f in feet.values()) / contact_frames
                          if contact_frames else 0.0)
    root_err = np.linalg.norm(pos[:, 0] - targets.root_position, axis=1)
    travel = lambda p: float(np.linalg.norm(p[-1, :2] - p[0, :2]))
    feet_rel = {}
    for k, s in enumerate(robot.feet):
        hip, sole = pos[:, 1 + k], pos[:, 1 + len(robot.feet) + k]
        want = targets.feet[s].position - (targets.root_position + (hip - pos[:, 0]))
        feet_rel[f"{s}_foot"] = _stats(np.linalg.norm((sole - hip) - want, axis=1) * 100.0)
    return {
        "feet": feet,
        "foot_sliding_share": weighted("sliding_share"),
        "floating_share": weighted("floating_share"),
        **ground_penetration(lowest),
        "root_error_m": _stats(root_err),
        "root_travel_m": travel(traj.root_pos),
        "root_target_travel_m": travel(targets.root_position),
        "foot_error_cm": feet_rel,
        "leg_scale": float(targets.scale),
    }
