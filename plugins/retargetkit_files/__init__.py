"""The ``files`` sink: one folder per retargeter with joints.csv, motion.bvh and metrics.json.

Offline runs also write ``targets.csv`` (``time``, then ``<frame>_x/_y/_z``
per scaled-human target frame, metres, robot world) and ``ee.csv``
(``time``, then ``<role>_x/_y/_z`` per robot end effector, metres, robot
world), which ``retargetkit report`` plots.

These file names and the CSV columns (``time`` in seconds, then one column
per robot joint in radians, named as in the robot model) are a public
contract. Offline results are written into a hidden staging folder and moved
into place when the run succeeds, so a failed run never leaves a
half-written result where a finished one is expected.
"""

from __future__ import annotations

import csv
import os
import json
import shutil
from pathlib import Path
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from retargetkit.formats.bvh import write_bvh
from retargetkit.config import PluginConfig
from retargetkit.context import BuildContext
from retargetkit.hookspecs import hookimpl
from retargetkit.kinematics.motion import Motion
from retargetkit.robots.bundle import RobotBundle
from retargetkit.sink import RetargetResult, RobotSink
from retargetkit.trajectory import JointCommand, JointTrajectory


def write_joints_csv(path: Path, traj: JointTrajectory) -> None:
    """``time,<joint...>`` rows, radians, 6 decimals."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", *traj.joint_names])
        for t, row in zip(traj.times, traj.q):
            w.writerow([f"{t:.6f}", *(f"{v:.6f}" for v in row)])


def write_positions_csv(path: Path, times: np.ndarray, names: list[str], positions: np.ndarray | None) -> None:
    """``time,<name>_x,<name>_y,<name>_z...`` rows (metres, 6 decimals); nothing if ``positions`` is None."""
    if positions is None:
        return
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", *(f"{n}_{a}" for n in names for a in "xyz")])
        for t, row in zip(times, positions.reshape(len(positions), -1)):
            w.writerow([f"{t:.6f}", *(f"{v:.6f}" for v in row)])


def _target_positions(result: RetargetResult):
    targets = result.targets
    if targets is None or not hasattr(targets, "positions"):
        return result.trajectory.times, [], None
    return result.trajectory.times, list(targets.frames), np.asarray(targets.positions)


def _ee_positions(result: RetargetResult):
    robot, traj = result.robot, result.trajectory
    roles = list(robot.end_effectors)
    if not roles:
        return traj.times, [], None
    q = np.tile(robot.home, (traj.n_frames, 1))
    for i, n in enumerate(traj.joint_names):
        q[:, robot.joint_index(n)] = traj.q[:, i]
    return traj.times, roles, robot.kinematics.trajectory(q, [robot.end_effectors[r] for r in roles])


def read_joints_csv(path: str | Path) -> JointTrajectory:
    """Read a ``joints.csv`` back."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, data = rows[0], np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
    return JointTrajectory(tuple(header[1:]), data[:, 0], data[:, 1:])


def robot_motion(robot: RobotBundle, traj: JointTrajectory, fps: float) -> Motion:
    """The trajectory as a motion of the robot's intermediate BVH skeleton (:meth:`RobotBundle.trajectory_motion`)."""
    return robot.trajectory_motion(traj, fps)


class FilesSink(RobotSink):
    """Writes each retargeter's result into ``dir/<retargeter>/``."""

    def __init__(self, directory: Path, bvh: bool = True):
        self.dir = directory
        self.bvh = bvh
        self._staging = self.dir / ".retargetkit-partial"
        self._results: list[RetargetResult] = []
        self._written: list[str] = []
        self._live: dict[str, Any] = {}

    def open(self, robot: RobotBundle, retargeters: list[str]) -> None:
        self.robot = robot
        if self._staging.exists():
            shutil.rmtree(self._staging)
        self._staging.mkdir(parents=True)

    def write_result(self, result: RetargetResult) -> None:
        folder = self._staging / result.name
        folder.mkdir(parents=True, exist_ok=True)
        write_joints_csv(folder / "joints.csv", result.trajectory)
        write_positions_csv(folder / "targets.csv", *_target_positions(result))
        write_positions_csv(folder / "ee.csv", *_ee_positions(result))
        if self.bvh:
            write_bvh(robot_motion(result.robot, result.trajectory, result.human.fps), folder / "motion.bvh")
        self._results.append(result)

    # -- live -------------------------------------------------------------------
    def send(self, name: str, command: JointCommand) -> None:
        entry = self._live.get(name)
        if entry is None:
            folder = self.dir / name
            folder.mkdir(parents=True, exist_ok=True)
            f = open(folder / "joints.csv", "w", newline="")
            w = csv.writer(f)
            w.writerow(["time", *command.joint_names, "seq"])
            entry = self._live[name] = (f, w)
            self._written.append(str(folder / "joints.csv"))
        f, w = entry
        w.writerow([f"{command.time:.6f}", *(f"{v:.6f}" for v in command.q), command.seq])
        f.flush()

    def close(self, error: BaseException | None = None) -> None:
        for f, _ in self._live.values():
            f.close()
        self._live.clear()
        if not self._staging.exists():
            return
        if error is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            return
        for result in self._results:
            folder = self._staging / result.name
            with open(folder / "metrics.json", "w") as f:
                json.dump(_jsonable(result.metrics), f, indent=2)
            final = self.dir / result.name
            final.mkdir(parents=True, exist_ok=True)  # other sinks may write there too
            for item in sorted(folder.iterdir()):
                os.replace(item, final / item.name)
                self._written.append(str(final / item.name))
        shutil.rmtree(self._staging, ignore_errors=True)

    def outputs(self) -> list[str]:
        return list(self._written)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


@dataclass
class FilesSinkConfig(PluginConfig):
    """``sinks: [{type: files, dir: out, bvh: true}]``."""

    dir: str = "out"
    bvh: bool = True     # also write motion.bvh (the robot's intermediate skeleton)


def build_files_sink(cfg: FilesSinkConfig, context: BuildContext) -> FilesSink:
    return FilesSink(Path(cfg.dir).expanduser(), cfg.bvh)


@hookimpl
def retargetkit_register_sinks(register):
    register("files", build_files_sink, description="joints.csv, motion.bvh, metrics.json per retargeter",
             config=FilesSinkConfig)
