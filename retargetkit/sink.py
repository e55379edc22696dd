"""Robot sinks: where joint trajectories and live commands go."""

from __future__ import annotations

from abc import ABC
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

from retargetkit.errors import RetargetkitError
from retargetkit.kinematics.motion import Motion
from retargetkit.robots.bundle import RobotBundle
from retargetkit.trajectory import JointCommand, JointTrajectory


@dataclass
class RetargetResult:
    """One retargeter's output for an offline run.

    ``metrics`` holds the evaluation's figures (``retargetkit.evaluation.metrics``) and what every
    sink declared for this result through :meth:`RobotSink.metrics` (the MuJoCo sink's physics
    tracking errors under ``mujoco``), merged by the runner before any sink's ``write_result``,
    so every sink, the ``files`` sink's ``metrics.json`` included, sees all of them.
    ``targets`` are the scaled human targets (robot world, metres) used by metrics and viewers.
    """

    name: str
    trajectory: JointTrajectory
    human: Motion
    robot: RobotBundle
    metrics: dict[str, Any] = field(default_factory=dict)
    targets: Any = None


class RobotSink(ABC):
    """Consumes robot motion: offline results or live commands.

    Offline, for each result the runner calls :meth:`metrics` on every sink, merges what they
    return into ``result.metrics``, then calls :meth:`write_result` on every sink.
    """

    def open(self, robot: RobotBundle, retargeters: list[str]) -> None:
        """Called once before any output."""

    def metrics(self, result: RetargetResult) -> Mapping[str, Any]:
        """Offline: this sink's figures about ``result`` (default none), declared before any sink writes.

        Called for every sink before any ``write_result`` of ``result``; the runner merges the
        returned keys into ``result.metrics`` (a key that the evaluation or another sink already
        has is an error), so that ``metrics.json`` holds them. A sink whose figures come from
        producing its outputs (the MuJoCo sink times its render) may produce them here.
        ``result.metrics`` is read here, not written.
        """
        return {}

    def write_result(self, result: RetargetResult) -> None:
        """Offline: one retargeter's whole result, its metrics complete."""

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


def sink_metrics(sinks: Iterable[RobotSink], result: RetargetResult) -> dict[str, Any]:
    """Every sink's :meth:`RobotSink.metrics` of ``result``, merged; ``result`` is left as it is.

    A key already in ``result.metrics`` or declared by two sinks is an error naming both claimants
    (``sinks[i]``: the sink's place in the pipeline).
    """
    merged: dict[str, Any] = {}
    owner: dict[str, str] = {}
    for i, sink in enumerate(sinks):
        name = f"sinks[{i}] ({type(sink).__name__})"
        declare = getattr(sink, "metrics", None)
        if not callable(declare):  # a sink written before metrics() existed, with an attribute of that name
            continue
        got = declare(result)
        if not isinstance(got, Mapping):
            raise RetargetkitError(f"{name}: metrics() returned {type(got).__name__}, not a mapping of metrics")
        for key, value in got.items():
            if key in result.metrics or key in merged:
                first = owner.get(key, "the evaluation")
                raise RetargetkitError(f"metrics key {key!r} of result {result.name!r} is claimed by both {first} "
                                       f"and {name}")
            merged[key] = value
            owner[key] = name
    return merged
