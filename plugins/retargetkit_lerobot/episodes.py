"""Robot trajectories as LeRobot episodes: the state columns (the root pose of a floating base, then
the joints), one integer frame rate per dataset, and the clip's metadata."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from retargetkit.errors import RetargetkitError
from retargetkit.formats.exports import root_pose
from retargetkit.formats.runfolder import ROOT_COLUMNS, jsonable
from retargetkit.trajectory import JointTrajectory

from .dataset import DatasetLayout, Episode

if TYPE_CHECKING:
    from retargetkit.robots.bundle import RobotBundle

#: how far a clip's rate may be from a whole number of frames per second (relative)
FPS_TOLERANCE = 1e-4


def state_names(robot: "RobotBundle") -> list[str]:
    """``observation.state``'s columns: ``root_x .. root_qz`` for a floating base, then the joints."""
    return (list(ROOT_COLUMNS) if robot.floating_base else []) + list(robot.joint_names)


def layout_for(robot: "RobotBundle", fps: int) -> DatasetLayout:
    """The dataset layout of ``robot`` at ``fps``: the action is the next frame's joints."""
    return DatasetLayout(fps=fps, state_names=state_names(robot), action_names=list(robot.joint_names),
                         robot_type=robot.name)


def state_of(robot: "RobotBundle", traj: JointTrajectory) -> np.ndarray:
    """``(T, S)``: the root pose (the trajectory's, else the model's reference pose, for a floating
    base) and the joints, in :func:`state_names`' order; ``traj`` in the robot's joint order."""
    if not robot.floating_base:
        return traj.q
    pos, quat = root_pose(robot, traj)
    return np.concatenate([pos, quat, traj.q], axis=1)


def whole_fps(traj: JointTrajectory, where: str) -> int | None:
    """The clip's frame rate as a whole number (None for a single frame): evenly spaced frames at
    a whole rate, else one line naming ``where``."""
    if traj.n_frames < 2:
        return None
    dt = np.diff(traj.times)
    fps = 1.0 / float(np.median(dt))
    whole = int(round(fps))
    if whole < 1 or abs(fps - whole) > FPS_TOLERANCE * fps:
        raise RetargetkitError(f"{where}: {fps:.6g} frames/s; a LeRobot dataset needs a whole frame rate "
                               "(resample the source, e.g. source: {type: bvh, fps: 30})")
    off = np.abs((traj.times - traj.times[0]) * whole - np.arange(traj.n_frames))
    if off.max() > 0.5:
        bad = int(np.argmax(off))
        raise RetargetkitError(f"{where}: frame {bad} is at {traj.times[bad]:.6f} s, not on the {whole} frames/s "
                               "grid; a LeRobot dataset needs evenly spaced frames")
    return whole


def dataset_fps(rates: Mapping[str, int | None], what: str) -> int:
    """The one rate of clips ``rates`` (clip -> whole fps, None for a single frame); clips at
    different rates are one line naming two of them."""
    known = {c: r for c, r in rates.items() if r is not None}
    if not known:
        raise RetargetkitError(f"{what}: every clip has a single frame; a LeRobot dataset needs a frame rate")
    first = next(iter(known))
    for clip, rate in known.items():
        if rate != known[first]:
            raise RetargetkitError(f"{what}: clip {clip!r} is at {rate} frames/s but {first!r} at {known[first]}; "
                                   "a LeRobot dataset has one rate (resample the source: source: {type: bvh, fps: N})")
    return known[first]


def episode(robot: "RobotBundle", traj: JointTrajectory, clip: str, retargeter: str, source_path: str,
            metrics: Mapping[str, Any]) -> Episode:
    """One episode: the task is the clip's name; metadata columns ``clip``, ``retargeter``,
    ``source_path`` and ``metrics_json`` (the clip's metrics for that retargeter, JSON)."""
    return Episode(state=state_of(robot, traj), task=clip,
                   metadata={"clip": clip, "retargeter": retargeter, "source_path": str(source_path),
                             "metrics_json": json.dumps(jsonable(dict(metrics)), sort_keys=True)})
