"""Quality metrics of a retargeted robot motion.

End-effector errors compare robot frames with the *scaled human* targets of
:class:`retargetkit.retargeting.targets.TargetBuilder` (per-limb scaling, heading
removed, root-relative), so they measure how well the robot follows the
human's motion at the robot's own size. A floating base's targets are in the world
(turned by the heading and carried by the root target), and its trajectory adds the
feet, the floor and the root (:mod:`retargetkit.evaluation.whole_body`).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from retargetkit.robots.bundle import RobotBundle
from retargetkit.retargeting.targets import Targets
from retargetkit.trajectory import JointTrajectory

EE_ROLES = ("head", "left_hand", "right_hand")


def end_effector_errors_cm(robot: RobotBundle, traj: JointTrajectory, targets: Targets,
                           roles: tuple[str, ...] = EE_ROLES) -> dict[str, dict[str, float]]:
    """Per role: mean / rms / p95 / max distance (cm) between robot frame and target; a frame with an
    arm base in ``targets`` (shoulder-relative arm tasks) is compared relative to the robot's own base."""
    kin = robot.kinematics
    frames = [robot.end_effectors[r] for r in roles if r in robot.end_effectors and robot.end_effectors[r] in targets.frames]
    roles = tuple(r for r in roles if r in robot.end_effectors and robot.end_effectors[r] in targets.frames)
    bases = sorted({targets.arm_bases[f] for f in frames if f in targets.arm_bases})
    q = robot.trajectory_q(traj)
    pos = kin.trajectory(q, frames + bases, traj.root_pos, traj.root_quat)
    out: dict[str, dict[str, float]] = {}
    for k, role in enumerate(roles):
        base = targets.arm_bases.get(frames[k])
        got = pos[:, k] if base is None else pos[:, k] - pos[:, len(frames) + bases.index(base)]
        d = np.linalg.norm(got - targets.relative(frames[k]), axis=-1) * 100.0
        out[role] = {"mean": float(d.mean()), "rms": float(np.sqrt((d ** 2).mean())),
                     "p95": float(np.percentile(d, 95)), "max": float(d.max())}
    return out


def hand_orientation_errors_deg(robot: RobotBundle, traj: JointTrajectory, targets: Targets,
                                roles: tuple[str, ...] = ("left_hand", "right_hand")) -> dict[str, dict[str, float]]:
    """Per hand role with an orientation target: mean / rms / p95 / max angle (degrees) between
    the robot hand body's rotation and the target (the human hand's, from its T-pose)."""
    frames = {r: robot.end_effectors.get(r) for r in roles}
    frames = {r: f for r, f in frames.items() if f in targets.hand_rotations}
    if not frames:
        return {}
    kin = robot.kinematics
    q = robot.trajectory_q(traj)
    bodies = {r: kin.body_id(robot.frames[f].body) for r, f in frames.items()}
    got = {r: np.empty((len(q), 3, 3)) for r in frames}
    for t in range(len(q)):
        kin.set_q(q[t], *((traj.root_pos[t], traj.root_quat[t]) if traj.has_root else ()))
        for r, b in bodies.items():
            got[r][t] = kin.data.xmat[b].reshape(3, 3)
    out: dict[str, dict[str, float]] = {}
    for r, f in frames.items():
        rel = np.einsum("tji,tjk->tik", got[r], targets.hand_rotations[f])
        cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        d = np.degrees(np.arccos(cos))
        out[r] = {"mean": float(d.mean()), "rms": float(np.sqrt((d ** 2).mean())),
                  "p95": float(np.percentile(d, 95)), "max": float(d.max())}
    return out


def velocity_feasible_share(robot: RobotBundle, traj: JointTrajectory, at: float = 0.99) -> float:
    """Share of frame steps in which no joint moves at ``at`` x its velocity limit or faster:
    where it is below 1 the robot could not follow the human at its limits."""
    if traj.n_frames < 2:
        return 1.0
    q = robot.trajectory_q(traj)
    dt = np.maximum(np.diff(traj.times), 1e-9)[:, None]
    saturated = (np.abs(np.diff(q, axis=0)) / dt >= at * robot.velocity_limits).any(axis=1)
    return float(1.0 - saturated.mean())


def limit_violations(robot: RobotBundle, traj: JointTrajectory, tol: float = 1e-6) -> dict[str, Any]:
    """Joint-frames outside the joint range, and above the velocity limit."""
    q = robot.trajectory_q(traj)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    pos_viol = (q < lo - tol) | (q > hi + tol)
    out: dict[str, Any] = {
        "joint_limit_violations": int(pos_viol.sum()),
        "nan_values": int((~np.isfinite(q)).sum()),
    }
    if traj.n_frames > 1:
        dt = np.diff(traj.times)[:, None]
        vel = np.abs(np.diff(q, axis=0)) / np.maximum(dt, 1e-9)
        vel_viol = vel > robot.velocity_limits * (1 + 1e-3) + 1e-6
        out["velocity_limit_violations"] = int(vel_viol.sum())
        out["max_velocity_ratio"] = float((vel / robot.velocity_limits).max())
    else:
        out["velocity_limit_violations"] = 0
        out["max_velocity_ratio"] = 0.0
    return out


def jerk(traj: JointTrajectory) -> dict[str, float]:
    """RMS and max joint jerk (rad/s^3), by third differences."""
    if traj.n_frames < 4:
        return {"jerk_rms": 0.0, "jerk_max": 0.0}
    dt = float(np.median(np.diff(traj.times)))
    j = np.diff(traj.q, n=3, axis=0) / dt ** 3
    return {"jerk_rms": float(np.sqrt((j ** 2).mean())), "jerk_max": float(np.abs(j).max())}


def self_collisions(robot: RobotBundle, traj: JointTrajectory, stride: int = 1) -> dict[str, int]:
    """Frames (and contacts) where two robot bodies touch, checked by MuJoCo's collision detection."""
    import mujoco

    kin = robot.kinematics
    m, d = kin.model, kin.data
    q = robot.trajectory_q(traj)
    frames = contacts = 0
    for t in range(0, traj.n_frames, stride):
        kin.set_q(q[t])
        mujoco.mj_collision(m, d)
        n = 0
        for c in range(d.ncon):
            con = d.contact[c]
            b1, b2 = m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2]
            if b1 != 0 and b2 != 0 and con.dist < 0:
                n += 1
        contacts += n
        frames += n > 0
    return {"self_collision_frames": int(frames), "self_collision_contacts": int(contacts)}


def compute_speed(traj: JointTrajectory) -> dict[str, float]:
    """Frames per second of compute and per-frame latency percentiles (ms)."""
    if traj.compute_s is None or len(traj.compute_s) == 0:
        return {}
    c = np.asarray(traj.compute_s)
    return {"compute_fps": float(len(c) / max(c.sum(), 1e-12)),
            "frame_ms_p50": float(np.percentile(c, 50) * 1e3), "frame_ms_p99": float(np.percentile(c, 99) * 1e3)}


def evaluate(robot: RobotBundle, traj: JointTrajectory, targets: Targets | None, motion=None) -> dict[str, Any]:
    """All metrics of one trajectory, as a JSON-ready dict. With the human ``motion``, also the
    limb-relative errors ``retargetkit eval`` reports (``limb_relative_cm``, a floating base's
    ``foot_limb_relative_cm``): the same figure for every retargeter, whatever its own targets."""
    out: dict[str, Any] = {"frames": traj.n_frames, "fps": traj.fps}
    if motion is not None:
        from retargetkit.evaluation.limb_error import limb_relative_metrics

        out.update(limb_relative_metrics(robot, motion, traj))
    if targets is not None:
        out["ee_error_cm"] = end_effector_errors_cm(robot, traj, targets)
        orient = hand_orientation_errors_deg(robot, traj, targets)
        if orient:
            out["hand_orientation_error_deg"] = orient
        out["scaling"] = {"method": "per-limb bone-length ratio, root-relative, heading removed",
                          "heading": targets.info.get("heading"), "scales": targets.scales}
    if targets is not None and targets.whole_body is not None and traj.has_root:
        from retargetkit.evaluation.whole_body import whole_body_metrics

        out["whole_body"] = whole_body_metrics(robot, traj, targets.whole_body)
    out.update(limit_violations(robot, traj))
    out["velocity_feasible_share"] = velocity_feasible_share(robot, traj)
    out.update(jerk(traj))
    out.update(self_collisions(robot, traj))
    out.update(compute_speed(traj))
    return out


def physics_tracking(metrics: Mapping[str, Any]) -> Mapping[str, Any]:
    """The metric group a physics sink declared (the one holding ``tracking_rms_rad``), or ``{}``.

    Sinks declare their figures under a key of their own (:meth:`retargetkit.sink.RobotSink.metrics`);
    readers find the physics group by what it holds, not by the sink's name.
    """
    for group in metrics.values():
        if isinstance(group, Mapping) and "tracking_rms_rad" in group:
            return group
    return {}
