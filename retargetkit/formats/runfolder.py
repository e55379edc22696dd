"""The run folder: what a run writes per retargeter, read and written only here.

``<dir>/<retargeter>/`` holds (a public contract; docs/viewer.md, README):

* ``joints.csv``: ``time`` (s); for a floating base's trajectory the root pose next,
  ``root_x,root_y,root_z`` (m, world) and ``root_qw,root_qx,root_qy,root_qz`` (unit quaternion,
  MuJoCo's w-first order); then one column per robot joint (rad, named as in the robot model);
  6 decimals. A fixed base's file has no root columns. Live recordings add a last ``seq``
  column (the command's sequence number).
* ``metrics.json``: the result's metrics (``retargetkit.evaluation.metrics`` and every sink's
  ``metrics()``), indented JSON.
* ``motion.bvh``: the trajectory on the robot's intermediate BVH skeleton (its root following a
  floating base).
* ``targets.csv``: ``time``, then ``<frame>_x,<frame>_y,<frame>_z`` per scaled-human target frame
  (metres, robot world); ``ee.csv`` the same per robot end-effector role.

The ``files`` sink, ``retargetkit batch``, the report and the gan's robot data all go through
these functions.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from retargetkit.errors import RetargetkitError
from retargetkit.formats.bvh import write_bvh
from retargetkit.trajectory import JointCommand, JointTrajectory

if TYPE_CHECKING:
    from retargetkit.sink import RetargetResult

JOINTS_CSV = "joints.csv"
METRICS_JSON = "metrics.json"
MOTION_BVH = "motion.bvh"
TARGETS_CSV = "targets.csv"
EE_CSV = "ee.csv"
SEQ = "seq"
#: the root-pose columns of a floating base's ``joints.csv``, right after ``time``
ROOT_COLUMNS = ("root_x", "root_y", "root_z", "root_qw", "root_qx", "root_qy", "root_qz")
#: how far from 1 a root quaternion's norm may be as read (6 decimals are written)
QUAT_NORM_TOLERANCE = 1e-3


def _row(time: float, values) -> list[str]:
    """One CSV row of a run-folder table: the time and the values, 6 decimals."""
    return [f"{time:.6f}", *(f"{v:.6f}" for v in values)]


# -- joints.csv -------------------------------------------------------------------------------
def write_joints_csv(path: str | Path, traj: JointTrajectory) -> None:
    """``time,[root_x..root_qz,]<joint...>`` rows (the root columns for a trajectory with a root),
    metres and radians, 6 decimals."""
    values = traj.q if not traj.has_root else np.concatenate([traj.root_pos, traj.root_quat, traj.q], axis=1)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", *(ROOT_COLUMNS if traj.has_root else ()), *traj.joint_names])
        w.writerows(_row(t, row) for t, row in zip(traj.times, values))


class LiveJointsWriter:
    """A live ``joints.csv``: ``time,<joint...>,seq``, one row per command, flushed as it comes."""

    def __init__(self, path: str | Path, joint_names: Sequence[str]):
        self.path = Path(path)
        self._f = open(self.path, "w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(["time", *joint_names, SEQ])

    def write(self, command: JointCommand) -> None:
        self._w.writerow([*_row(command.time, command.q), command.seq])
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def _read_table(path: Path) -> tuple[list[str], np.ndarray]:
    """A run-folder CSV: a header starting with ``time`` and rows of numbers."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or not rows[0] or rows[0][0] != "time":
        raise RetargetkitError(f"{path}: expected a header starting with 'time'")
    try:
        data = np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
    except ValueError:
        raise RetargetkitError(f"{path}: rows must hold {len(rows[0])} numbers each") from None
    return rows[0], data


def _root_pose(path: Path, header: list[str], data: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The root columns of a ``joints.csv`` (None, None without them); the quaternions normalised."""
    if not any(h in ROOT_COLUMNS for h in header):
        return None, None
    if tuple(header[1:1 + len(ROOT_COLUMNS)]) != ROOT_COLUMNS:
        raise RetargetkitError(f"{path}: expected the root columns {','.join(ROOT_COLUMNS)} right after 'time'")
    pos, quat = data[:, 1:4], data[:, 4:8]
    norm = np.linalg.norm(quat, axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > QUAT_NORM_TOLERANCE)
    if len(bad):
        raise RetargetkitError(f"{path}: row {bad[0] + 2}: the root quaternion has norm {norm[bad[0]]:.6g}, "
                               "expected a unit quaternion (root_qw,root_qx,root_qy,root_qz)")
    return pos, quat / norm[:, None]


def read_joints_csv(path: str | Path) -> JointTrajectory:
    """A ``joints.csv`` (offline or live) back as a trajectory, with its root pose where it has one;
    a live file's ``seq`` column is left out."""
    path = Path(path)
    header, data = _read_table(path)
    root_pos, root_quat = _root_pose(path, header, data)
    first = 1 if root_pos is None else 1 + len(ROOT_COLUMNS)
    keep = [i for i, h in enumerate(header) if i >= first and h != SEQ]
    return JointTrajectory(tuple(header[i] for i in keep), data[:, 0], data[:, keep], root_pos=root_pos,
                           root_quat=root_quat)


# -- targets.csv / ee.csv -----------------------------------------------------------------------
@dataclass
class Positions:
    """Named 3-D points over time, as in ``targets.csv`` and ``ee.csv``."""

    times: np.ndarray
    names: list[str]
    values: np.ndarray  # (T, K, 3)

    def get(self, name: str) -> np.ndarray | None:
        return self.values[:, self.names.index(name)] if name in self.names else None


def write_positions_csv(path: str | Path, times: np.ndarray, names: list[str], positions: np.ndarray | None) -> None:
    """``time,<name>_x,<name>_y,<name>_z...`` rows (metres, 6 decimals); nothing if ``positions`` is None."""
    if positions is None:
        return
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", *(f"{n}_{a}" for n in names for a in "xyz")])
        w.writerows(_row(t, row) for t, row in zip(times, positions.reshape(len(positions), -1)))


def read_positions_csv(path: str | Path) -> Positions:
    """A ``targets.csv`` or ``ee.csv`` back."""
    path = Path(path)
    header, data = _read_table(path)
    cols = header[1:]
    names = []
    for i in range(0, len(cols) - 2, 3):
        base = cols[i][:-2]
        if cols[i:i + 3] != [f"{base}_x", f"{base}_y", f"{base}_z"]:
            raise RetargetkitError(f"{path}: expected <name>_x,<name>_y,<name>_z column triples, got {cols[i:i + 3]}")
        names.append(base)
    return Positions(data[:, 0], names, data[:, 1:1 + 3 * len(names)].reshape(len(data), len(names), 3))


def target_positions(result: "RetargetResult") -> tuple[np.ndarray, list[str], np.ndarray | None]:
    """What ``targets.csv`` holds for ``result``: its scaled-human target frames, and a floating base's
    root target as ``pelvis`` (None without targets)."""
    targets = result.targets
    if targets is None or not hasattr(targets, "positions"):
        return result.trajectory.times, [], None
    frames, positions = list(targets.frames), np.asarray(targets.positions)
    whole = getattr(targets, "whole_body", None)
    if whole is not None:  # a floating base: the root's target too, as the pelvis
        frames, positions = frames + ["pelvis"], np.concatenate([positions, whole.root_position[:, None]], axis=1)
    return result.trajectory.times, frames, positions


def ee_positions(result: "RetargetResult") -> tuple[np.ndarray, list[str], np.ndarray | None]:
    """What ``ee.csv`` holds for ``result``: the robot's end effectors by FK (None for a robot without any)."""
    robot, traj = result.robot, result.trajectory
    roles = list(robot.end_effectors)
    if not roles:
        return traj.times, [], None
    return traj.times, roles, robot.kinematics.trajectory(robot.trajectory_q(traj),
                                                          [robot.end_effectors[r] for r in roles],
                                                          traj.root_pos, traj.root_quat)


# -- metrics.json -------------------------------------------------------------------------------
def jsonable(obj: Any) -> Any:
    """``obj`` with numpy arrays and scalars as plain lists and numbers, mapping keys as strings."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def write_metrics(path: str | Path, metrics: Mapping[str, Any]) -> None:
    """``metrics.json``: indented JSON."""
    with open(path, "w") as f:
        json.dump(jsonable(metrics), f, indent=2)


def read_metrics(path: str | Path) -> dict[str, Any]:
    """A ``metrics.json`` back; invalid JSON is a one-line error."""
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as err:
        raise RetargetkitError(f"{path}: invalid JSON ({err.msg} at line {err.lineno})") from None


# -- one retargeter's folder ----------------------------------------------------------------------
def write_result(folder: str | Path, result: "RetargetResult", bvh: bool = True) -> None:
    """Write ``result`` into ``folder`` (created): joints.csv, targets.csv, ee.csv, motion.bvh (``bvh``) and
    metrics.json. The caller stages ``folder`` and moves it into place, so that no half result is seen."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_joints_csv(folder / JOINTS_CSV, result.trajectory)
    write_positions_csv(folder / TARGETS_CSV, *target_positions(result))
    write_positions_csv(folder / EE_CSV, *ee_positions(result))
    if bvh:
        write_bvh(result.robot.trajectory_motion(result.trajectory, result.human.fps), folder / MOTION_BVH)
    write_metrics(folder / METRICS_JSON, result.metrics)
