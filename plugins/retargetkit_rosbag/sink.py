"""The ``rosbag`` sink: robot motion as a ROS 2 bag (MCAP storage), offline and live.

Per frame (offline) or command (live): a ``sensor_msgs/msg/JointState`` on ``/joint_states``, and
for a floating-base robot with a root pose a ``tf2_msgs/msg/TFMessage`` on ``/tf`` with the base
transform ``world_frame -> robot.base_body``. Stamps (header and log time) are the clip's time
offline and the teleop loop's time (seconds since it started) live. docs/rosbag.md.
"""

from __future__ import annotations

import logging
from pathlib import Path

from retargetkit.errors import ConfigError
from retargetkit.robots.bundle import RobotBundle
from retargetkit.sink import RetargetResult, RobotSink
from retargetkit.trajectory import JointCommand, JointTrajectory

from .bag import BagFile
from .messages import JOINT_STATE, TF_MESSAGE, joint_state, stamp_ns, tf_message

log = logging.getLogger("retargetkit.rosbag")

JOINT_STATES_TOPIC = "/joint_states"
TF_TOPIC = "/tf"
SUFFIX = ".mcap"


def write_trajectory(bag: BagFile, traj: JointTrajectory, base_frame: str | None, world_frame: str) -> None:
    """Every frame of ``traj`` into ``bag``: joint states with finite-difference velocities and, when
    ``base_frame`` is given and the trajectory has a root pose, the base transform."""
    from retargetkit.formats.exports import finite_difference

    velocities = finite_difference(traj.q, traj.times) if traj.n_frames > 1 else None
    with_tf = base_frame is not None and traj.has_root
    for t in range(traj.n_frames):
        ns = stamp_ns(traj.times[t])
        bag.write(JOINT_STATES_TOPIC, JOINT_STATE,
                  joint_state(ns, traj.joint_names, traj.q[t], None if velocities is None else velocities[t]), ns)
        if with_tf:
            bag.write(TF_TOPIC, TF_MESSAGE, tf_message(ns, world_frame, base_frame, traj.root_pos[t], traj.root_quat[t]), ns)


class RosbagSink(RobotSink):
    """Writes ``path`` (one ``.mcap``: one retargeter's motion) or ``path/<retargeter>.mcap`` (a folder)."""

    def __init__(self, path: Path, retargeter: str | None = None, world_frame: str = "world",
                 config_path: str | None = None, key: str = ""):
        self.path = path
        self.retargeter = retargeter
        self.world_frame = world_frame
        self._config_path, self._key = config_path, key
        self._bags: dict[str, Path] = {}
        self._finished_offline: list[BagFile] = []
        self._live: dict[str, BagFile] = {}
        self._written: list[str] = []
        self._warned_root = False

    @property
    def single_file(self) -> bool:
        return self.path.suffix == SUFFIX

    def open(self, robot: RobotBundle, retargeters: list[str]) -> None:
        self.robot = robot
        self.base_frame = robot.base_body if robot.floating_base else None
        if not self.single_file:
            self._bags = {n: self.path / f"{n}{SUFFIX}" for n in retargeters}
            return
        if self.retargeter is not None and self.retargeter not in retargeters:
            raise ConfigError(f"retargeter {self.retargeter!r} is not in the pipeline ({', '.join(retargeters)})",
                              self._config_path, f"{self._key}.retargeter" if self._key else "retargeter")
        name = self.retargeter or (retargeters[0] if retargeters else None)
        self._bags = {} if name is None else {name: self.path}

    # -- offline ------------------------------------------------------------------------------
    def write_result(self, result: RetargetResult) -> None:
        target = self._bags.get(result.name)
        if target is None:
            return
        bag = BagFile(target)
        self._finished_offline.append(bag)
        write_trajectory(bag, result.trajectory, self.base_frame, self.world_frame)
        bag.end()  # complete, still at its temporary name until the run succeeds

    # -- live ---------------------------------------------------------------------------------
    def send(self, name: str, command: JointCommand) -> None:
        bag = self._live.get(name)
        if bag is None:
            target = self._bags.get(name)
            if target is None:
                return
            bag = self._live[name] = BagFile(target)
        ns = stamp_ns(command.time)
        bag.write(JOINT_STATES_TOPIC, JOINT_STATE, joint_state(ns, command.joint_names, command.q), ns)
        if self.base_frame is None:
            return
        if command.root_pos is not None and command.root_quat is not None:
            bag.write(TF_TOPIC, TF_MESSAGE,
                      tf_message(ns, self.world_frame, self.base_frame, command.root_pos, command.root_quat), ns)
        elif not self._warned_root:
            self._warned_root = True
            log.warning("rosbag sink: %s's commands carry no root pose; %s has no /tf transform of %r until one does",
                        name, bag.path, self.base_frame)

    def close(self, error: BaseException | None = None) -> None:
        bags = self._finished_offline + list(self._live.values())
        self._finished_offline, self._live = [], {}
        failed: BaseException | None = None
        for bag in bags:
            try:
                if error is not None:
                    bag.discard()
                else:
                    self._written.append(str(bag.finish()))
            except Exception as e:  # the others are still closed; the first failure is raised
                failed = failed or e
                bag.discard()
        if failed is not None:
            raise failed

    def outputs(self) -> list[str]:
        return list(self._written)
