"""The ``gmr`` sink: ``<dir>/<retargeter>.pkl`` per retargeter of an offline run (GMR's motion pickle)."""

from __future__ import annotations

import logging
import os
import shutil
from pathlib import Path

from retargetkit.robots.bundle import RobotBundle
from retargetkit.sink import RetargetResult, RobotSink
from retargetkit.trajectory import JointCommand, JointTrajectory

from .motion import SUFFIX, gmr_motion, write_motion

log = logging.getLogger("retargetkit.gmr")

STAGING = ".retargetkit-gmr-partial"


class GmrSink(RobotSink):
    """Writes each offline result to a staging folder in ``dir`` and moves it into place when the run
    succeeds; live commands are not recorded (they carry no root pose)."""

    def __init__(self, directory: Path):
        self.dir = directory
        self._staging = directory / STAGING
        self._staged: list[str] = []
        self._written: list[str] = []
        self._warned_live = False

    def open(self, robot: RobotBundle, retargeters: list[str]) -> None:
        self.robot = robot

    def write_result(self, result: RetargetResult) -> None:
        traj = result.trajectory
        ordered = JointTrajectory(self.robot.joint_names, traj.times, self.robot.trajectory_q(traj),
                                  root_pos=traj.root_pos, root_quat=traj.root_quat)
        write_motion(self._staging / f"{result.name}{SUFFIX}", gmr_motion(self.robot, ordered))
        self._staged.append(result.name)

    def send(self, name: str, command: JointCommand) -> None:
        if not self._warned_live:
            self._warned_live = True
            log.warning("the gmr sink writes offline results only (retargetkit run); live commands are not "
                        "recorded: replay the teleop recording with retargetkit run")

    def close(self, error: BaseException | None = None) -> None:
        if not self._staging.exists():
            return
        try:
            if error is None:
                for name in self._staged:
                    final = self.dir / f"{name}{SUFFIX}"
                    os.replace(self._staging / final.name, final)
                    self._written.append(str(final))
        finally:
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staged = []

    def outputs(self) -> list[str]:
        return list(self._written)
