"""Dataset exports of a motion library (``retargetkit batch --export NAME``).

Each export is a function ``(ExportContext) -> written paths`` that a plugin registers
(``retargetkit_register_exports``; the built-in ones below through the ``files`` plugin, from
:data:`EXPORTS`); ``--export NAME`` runs the registered one, so a new format is a plugin, not a
core change. The context holds
the batch folder, its manifest rows and the robot the clips were retargeted for (loaded only by
the exports that need its model). The layouts are docs/batch.md's "Exports":

* ``npz``: one ``OUT/export/<retargeter>.npz`` per retargeter over the ok clips.
* ``beyondmimic``: one ``OUT/export/beyondmimic/<retargeter>/<clip>.npz`` per clip: joint and
  MuJoCo body states with finite-difference velocities, the tracking-policy trainers' keys.
* ``csv``: one ``OUT/export/csv/<retargeter>/<clip>.csv`` per clip: root position, root
  quaternion x y z w and the joints, no header (the public G1 retarget sets' layout).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator

import numpy as np

from retargetkit.errors import RetargetkitError
from retargetkit.formats.runfolder import JOINTS_CSV, read_joints_csv
from retargetkit.kinematics import rotations as rot
from retargetkit.trajectory import JointTrajectory

if TYPE_CHECKING:
    from retargetkit.robots.bundle import RobotBundle

EXPORT_DIR = "export"


@dataclass
class ExportContext:
    """What an export gets: the batch folder ``out``, its manifest ``rows`` (latest per clip) and
    the robot of the pipeline (``robot_name``: an installed name or a bundle path)."""

    out: Path
    rows: list[dict]
    robot_name: str | None = None

    @cached_property
    def robot(self) -> "RobotBundle":
        """The robot bundle, loaded on first use."""
        from retargetkit.robots.bundle import get_robot

        if self.robot_name is None:
            raise RetargetkitError(f"{self.out}: this export needs the pipeline's robot (none given)")
        return get_robot(self.robot_name)

    def runs(self) -> Iterator[tuple[dict, str, Path]]:
        """``(row, retargeter, joints.csv)`` of every ok clip (by clip name) and retargeter (by name)
        whose ``joints.csv`` is there."""
        ok = sorted((r for r in self.rows if r["status"] == "ok"), key=lambda r: r["clip"])
        for name in sorted({n for r in ok for n in r["metrics"]}):
            for r in ok:
                path = self.out / r["clip"] / name / JOINTS_CSV
                if name in r["metrics"] and path.is_file():
                    yield r, name, path


def _atomic_npz(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    """``arrays`` as a compressed NPZ at ``path``, written to a temporary file first."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    os.replace(tmp, path)
    return path


def _clip_fps(traj: JointTrajectory) -> float:
    """The frame rate of a clip from its times (0 for a single frame)."""
    return float(1.0 / np.median(np.diff(traj.times))) if traj.n_frames > 1 else 0.0


# -- npz ----------------------------------------------------------------------------------------
def export_npz(ctx: ExportContext) -> list[Path]:
    """One ``out/export/<retargeter>.npz`` per retargeter over the ok clips, with ``root_pos`` and
    ``root_quat`` when the clips have a root pose."""
    by_name: dict[str, list[tuple[dict, Path]]] = {}
    for r, name, path in ctx.runs():
        by_name.setdefault(name, []).append((r, path))
    written = []
    for name, runs in by_name.items():
        arrays = _library_arrays(name, runs)
        written.append(_atomic_npz(ctx.out / EXPORT_DIR / f"{name}.npz", arrays))
    return written


def _library_arrays(name: str, runs: list[tuple[dict, Path]]) -> dict[str, np.ndarray]:
    """The arrays of one retargeter's library NPZ (docs/batch.md, "The NPZ export")."""
    qs, ts, roots, quats, clips, fps, offsets, meta = [], [], [], [], [], [], [0], []
    joints: list[str] | None = None
    has_root: bool | None = None
    for r, csv_path in runs:
        traj = read_joints_csv(csv_path)
        header = list(traj.joint_names)
        if joints is None:
            joints, has_root = header, traj.has_root
        elif header != joints:
            raise RetargetkitError(f"{csv_path}: joints differ from the other clips' ({len(header)} vs {len(joints)})")
        elif traj.has_root != has_root:
            raise RetargetkitError(f"{csv_path}: {'a' if traj.has_root else 'no'} root pose, unlike the other clips")
        qs.append(traj.q.astype(np.float32))
        ts.append(traj.times.astype(np.float32))
        if traj.has_root:
            roots.append(traj.root_pos.astype(np.float32))
            quats.append(traj.root_quat.astype(np.float32))
        clips.append(r["clip"])
        fps.append(_clip_fps(traj))
        offsets.append(offsets[-1] + traj.n_frames)
        meta.append({"clip": r["clip"], "path": r["path"], "frames": traj.n_frames, "metrics": r["metrics"][name]})
    arrays = dict(q=np.concatenate(qs), time=np.concatenate(ts), offsets=np.array(offsets, np.int64),
                  clips=np.array(clips), fps=np.array(fps), joint_names=np.array(joints),
                  retargeter=np.array(name), metadata_json=np.array(json.dumps(meta)))
    if has_root:
        arrays.update(root_pos=np.concatenate(roots), root_quat=np.concatenate(quats))
    return arrays


# -- per-clip exports: the robot's states by MuJoCo FK -------------------------------------------
def clip_trajectory(robot: "RobotBundle", path: Path) -> JointTrajectory:
    """A clip's ``joints.csv`` checked against ``robot`` (the same joints; a root pose only for a
    floating base), its joints in the robot's order."""
    traj = read_joints_csv(path)
    if traj.has_root and not robot.floating_base:
        raise RetargetkitError(f"{path}: has a root pose, but robot {robot.name!r} has a fixed base")
    if set(traj.joint_names) != set(robot.joint_names) or len(traj.joint_names) != robot.n_joints:
        extra = sorted(set(traj.joint_names) - set(robot.joint_names))
        missing = sorted(set(robot.joint_names) - set(traj.joint_names))
        raise RetargetkitError(f"{path}: expected the joints of robot {robot.name!r}; "
                               f"unknown: {_few(extra)}; missing: {_few(missing)}")
    return JointTrajectory(robot.joint_names, traj.times, robot.trajectory_q(traj), root_pos=traj.root_pos,
                           root_quat=traj.root_quat)


def _few(names: list[str], n: int = 4) -> str:
    """Up to ``n`` names, and how many more."""
    return (", ".join(names[:n]) + (f" and {len(names) - n} more" if len(names) > n else "")) or "none"


def body_names(robot: "RobotBundle") -> list[str]:
    """The model's bodies in MuJoCo's order (depth-first, ids 1..nbody-1; unnamed ones ``body<id>``)."""
    names = robot.kinematics.body_names
    return [names[b] or f"body{b}" for b in range(1, len(names))]


def body_states(robot: "RobotBundle", traj: JointTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """World positions ``(T, B, 3)`` and quaternions ``(T, B, 4)`` (w, x, y, z) of the model's bodies
    (:func:`body_names`) by MuJoCo FK; the root pose of ``traj``, else the model's reference one."""
    kin = robot.kinematics
    n = kin.model.nbody - 1
    pos, quat = np.empty((traj.n_frames, n, 3)), np.empty((traj.n_frames, n, 4))
    for t in range(traj.n_frames):
        kin.set_q(traj.q[t], None if traj.root_pos is None else traj.root_pos[t],
                  None if traj.root_quat is None else traj.root_quat[t])
        pos[t], quat[t] = kin.data.xpos[1:], kin.data.xquat[1:]
    return pos, quat


def root_pose(robot: "RobotBundle", traj: JointTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """The base body's world pose per frame, ``(T, 3)`` m and ``(T, 4)`` (w, x, y, z): the
    trajectory's root, else the base body at the model's reference pose."""
    if traj.has_root:
        return traj.root_pos, traj.root_quat
    kin = robot.kinematics
    kin.set_q(robot.home)
    b = kin.body_id(robot.base_body)
    pos, quat = kin.data.xpos[b].copy(), kin.data.xquat[b].copy()
    return np.tile(pos, (traj.n_frames, 1)), np.tile(quat, (traj.n_frames, 1))


def finite_difference(x: np.ndarray, times: np.ndarray) -> np.ndarray:
    """``dx/dt`` along the first axis: central differences inside, one-sided at the two ends
    (zeros for a single frame)."""
    out = np.zeros_like(x, dtype=np.float64)
    if len(x) < 2:
        return out
    shape = (-1,) + (1,) * (x.ndim - 1)
    out[1:-1] = (x[2:] - x[:-2]) / (times[2:] - times[:-2]).reshape(shape)
    out[0] = (x[1] - x[0]) / (times[1] - times[0])
    out[-1] = (x[-1] - x[-2]) / (times[-1] - times[-2])
    return out


def _rotation_vector(q: np.ndarray) -> np.ndarray:
    """Axis times angle (rad) of unit quaternions ``(..., 4)``, the short way round."""
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    return np.where(s > 1e-12, v * angle / np.maximum(s, 1e-12), 2.0 * v)


def angular_velocity(quat: np.ndarray, times: np.ndarray) -> np.ndarray:
    """World-frame angular velocity (rad/s) along the first axis of quaternions ``(T, ..., 4)``:
    the rotation vector of ``q[t+1] q[t-1]^-1`` over ``time[t+1] - time[t-1]`` inside, one-sided at
    the ends (zeros for a single frame)."""
    out = np.zeros(quat.shape[:-1] + (3,))
    if len(quat) < 2:
        return out

    def rate(a: np.ndarray, b: np.ndarray, dt: np.ndarray) -> np.ndarray:
        return _rotation_vector(rot.multiply(b, rot.conjugate(a))) / dt.reshape((-1,) + (1,) * (a.ndim - 1))

    out[1:-1] = rate(quat[:-2], quat[2:], times[2:] - times[:-2])
    out[:1] = rate(quat[:1], quat[1:2], times[1:2] - times[:1])
    out[-1:] = rate(quat[-2:-1], quat[-1:], times[-1:] - times[-2:-1])
    return out


def beyondmimic_arrays(robot: "RobotBundle", traj: JointTrajectory) -> dict[str, np.ndarray]:
    """The BeyondMimic motion arrays of one clip (docs/batch.md, "The BeyondMimic export")."""
    pos, quat = body_states(robot, traj)
    f32 = np.float32
    return {
        "fps": np.array(_clip_fps(traj)),
        "joint_pos": traj.q.astype(f32),
        "joint_vel": finite_difference(traj.q, traj.times).astype(f32),
        "body_pos_w": pos.astype(f32),
        "body_quat_w": quat.astype(f32),
        "body_lin_vel_w": finite_difference(pos, traj.times).astype(f32),
        "body_ang_vel_w": angular_velocity(quat, traj.times).astype(f32),
        "joint_names": np.array(robot.joint_names),
        "body_names": np.array(body_names(robot)),
    }


def export_beyondmimic(ctx: ExportContext) -> list[Path]:
    """One ``out/export/beyondmimic/<retargeter>/<clip>.npz`` per ok clip and retargeter."""
    written = []
    for r, name, path in ctx.runs():
        arrays = beyondmimic_arrays(ctx.robot, clip_trajectory(ctx.robot, path))
        written.append(_atomic_npz(ctx.out / EXPORT_DIR / "beyondmimic" / name / f"{r['clip']}.npz", arrays))
    return written


def csv_rows(robot: "RobotBundle", traj: JointTrajectory) -> np.ndarray:
    """``(T, 7 + n)``: root x y z (m), root quaternion x y z w, the joints in the robot's order."""
    pos, quat = root_pose(robot, traj)
    return np.concatenate([pos, quat[:, [1, 2, 3, 0]], traj.q], axis=1)


def export_csv(ctx: ExportContext) -> list[Path]:
    """One ``out/export/csv/<retargeter>/<clip>.csv`` per ok clip and retargeter: no header, 6 decimals."""
    written = []
    for r, name, path in ctx.runs():
        rows = csv_rows(ctx.robot, clip_trajectory(ctx.robot, path))
        target = ctx.out / EXPORT_DIR / "csv" / name / f"{r['clip']}.csv"
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".part")
        np.savetxt(tmp, rows, fmt="%.6f", delimiter=",")
        os.replace(tmp, target)
        written.append(target)
    return written


#: the built-in exports (registered by the ``files`` plugin): name -> the function writing it
EXPORTS: dict[str, Callable[[ExportContext], list[Path]]] = {
    "npz": export_npz, "beyondmimic": export_beyondmimic, "csv": export_csv,
}


def find_exports(names: list[str]) -> list:
    """The registrations of the exports ``names`` (each once): an unknown name lists the installed
    exports, one whose extra is missing names the pip command (checked before a batch runs)."""
    from retargetkit import registry

    regs = [registry.lookup("export", n) for n in dict.fromkeys(names)]
    for reg in regs:
        if reg.extra is not None:
            registry.require_extra(f"the {reg.name} export", *reg.extra)
    return regs


def run_exports(names: list[str], ctx: ExportContext) -> dict[str, list[Path]]:
    """Each registered export of ``names`` in turn; every name is looked up first (an unknown one
    lists the installed exports, one whose extra is missing names the pip command), so a bad name
    writes nothing."""
    return {reg.name: reg.target(ctx) for reg in find_exports(names)}
