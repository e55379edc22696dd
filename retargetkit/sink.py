"""Robot sinks: where joint trajectories and live commands go."""

from __future__ import annotations

from abc import ABC
from dataclasses import dataclass, field
from typing import Any

from retargetkit.kinematics.motion import Motion
from retargetkit.robots.bundle import RobotBundle
from retargetkit.trajectory import JointCommand, JointTrajectory


@dataclass
class RetargetResult:
    """One retargeter's output for an offline run.

    ``metrics`` is shared by the sinks in pipeline order: a sink may add its
    own figures (the MuJoCo sink adds physics tracking errors) and the
    ``files`` sink writes them all to ``metrics.json`` when it closes.
    ``targets`` are the scaled human targets (robot world, metres) used by
    metrics and viewers.
    """

    name: str
    trajectory: JointTrajectory
    human: Motion
    robot: RobotBundle
    metrics: dict[str, Any] = field(default_factory=dict)
    targets: Any = None


class RobotSink(ABC):
    """Consumes robot motion: offline results or live commands."""

    def open(self, robot: RobotBundle, retargeters: list[str]) -> None:
        """Called once before any output."""

    def write_result(self, result: RetargetResult) -> None:
        """Offline: one retargeter's whole result."""

    def send(self, name: str, command: JointCommand) -> None:
        """Live: one command from retargeter ``name``."""

    def close(self, error: BaseException | None = None) -> None:
        """Flush and release resources; always called, with the error if the run failed.

        A sink must not leave a half-written result where a finished one is
        expected when ``error`` is set.
        """

    def outputs(self) -> list[str]:
        """Paths (or URLs) this sink produced, for the user to open."""
        return []
