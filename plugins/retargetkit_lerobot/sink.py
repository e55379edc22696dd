"""The ``lerobot`` sink of ``retargetkit run``: each retargeter's result as a one-episode LeRobot v3
dataset, ``dir/<retargeter>/``, written when the run succeeds (nothing on a failed run)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from retargetkit.config import PluginConfig
from retargetkit.context import BuildContext
from retargetkit.errors import RetargetkitError
from retargetkit.robots.bundle import RobotBundle
from retargetkit.sink import RetargetResult, RobotSink
from retargetkit.trajectory import JointTrajectory

from .dataset import DatasetLayout, Episode, os_error_reason, write_dataset
from .episodes import episode, layout_for, whole_fps
from . import EXTRA


class LeRobotSink(RobotSink):
    """Collects the offline results and writes one dataset per retargeter on a successful close."""

    def __init__(self, directory: Path, task: str):
        self.dir, self.task = directory, task
        self._planned: list[tuple[Path, DatasetLayout, list[Episode]]] = []
        self._written: list[str] = []

    def open(self, robot: RobotBundle, retargeters: list[str]) -> None:
        self.robot = robot
        try:  # an unwritable place fails before any retargeting
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            why = os_error_reason(e)
            raise RetargetkitError(f"{self.dir}: cannot write the LeRobot dataset there ({why})") from None

    def write_result(self, result: RetargetResult) -> None:
        traj = result.trajectory
        traj = JointTrajectory(self.robot.joint_names, traj.times, self.robot.trajectory_q(traj),
                               root_pos=traj.root_pos, root_quat=traj.root_quat)
        target = self.dir / result.name
        fps = whole_fps(traj, f"{target} ({result.name})") or int(round(result.human.fps))
        ep = episode(self.robot, traj, self.task, result.name, "", result.metrics)  # (a sink is not told the source)
        self._planned.append((target, layout_for(self.robot, fps), [ep]))

    def close(self, error: BaseException | None = None) -> None:
        if error is not None:
            self._planned.clear()
            return
        for target, layout, episodes in self._planned:
            self._written.append(str(write_dataset(target, layout, episodes)))
        self._planned.clear()

    def outputs(self) -> list[str]:
        return list(self._written)


@dataclass
class LeRobotSinkConfig(PluginConfig):
    """``sinks: [{type: lerobot, dir: out/lerobot, task: wave}]``."""

    dir: str = "out/lerobot"
    task: str = ""  # the episode's task text (default: the pipeline file's name)


def build_lerobot_sink(cfg: LeRobotSinkConfig, context: BuildContext) -> LeRobotSink:
    from retargetkit.registry import require_extra

    require_extra("the lerobot sink", *EXTRA)
    if context.mode != "offline":
        raise RetargetkitError(f"{context.key or 'sinks'}: the lerobot sink writes offline runs only "
                               "(retargetkit run / batch --export lerobot), not live ones")
    task = cfg.task or (Path(context.config_path).stem if context.config_path else "retargetkit")
    return LeRobotSink(Path(cfg.dir).expanduser(), task)
