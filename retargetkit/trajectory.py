"""Joint trajectories: what a retargeter produces and a sink consumes."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class JointTrajectory:
    """Robot joint values over time.

    Attributes:
        joint_names: robot joint names, as in the robot model.
        times: ``(T,)`` seconds.
        q: ``(T, n)`` radians (or metres for slide joints).
        compute_s: optional ``(T,)`` seconds spent computing each frame.
        info: free-form extras (e.g. the intermediate-skeleton motion).
        root_pos: ``(T, 3)`` world position of a floating base (m), or None for a fixed base.
        root_quat: ``(T, 4)`` its world orientation, unit quaternions ``(w, x, y, z)`` (MuJoCo's order).
    """

    joint_names: tuple[str, ...]
    times: np.ndarray
    q: np.ndarray
    compute_s: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)
    root_pos: np.ndarray | None = None
    root_quat: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=np.float64)
        self.q = np.asarray(self.q, dtype=np.float64).reshape(len(self.times), len(self.joint_names))
        if (self.root_pos is None) != (self.root_quat is None):
            raise ValueError("root_pos and root_quat come together")
        if self.root_pos is not None:
            self.root_pos = np.asarray(self.root_pos, dtype=np.float64).reshape(len(self.times), 3)
            self.root_quat = np.asarray(self.root_quat, dtype=np.float64).reshape(len(self.times), 4)

    @property
    def has_root(self) -> bool:
        """True for a floating base's trajectory (root pose per frame)."""
        return self.root_pos is not None

    @property
    def n_frames(self) -> int:
        return len(self.times)

    @property
    def fps(self) -> float:
        if len(self.times) < 2:
            return 0.0
        return float((len(self.times) - 1) / (self.times[-1] - self.times[0]))

    def column(self, name: str) -> np.ndarray:
        return self.q[:, self.joint_names.index(name)]


@dataclass(frozen=True)
class JointCommand:
    """One command for a robot: joint values at a time, with a sequence number; for a floating base
    also the retargeter's root pose (position m, quaternion w x y z), which no robot is commanded
    with: it is for sinks that record or show the whole body (a bag's ``/tf``, a viewer)."""

    seq: int
    time: float
    joint_names: tuple[str, ...]
    q: np.ndarray
    root_pos: np.ndarray | None = None
    root_quat: np.ndarray | None = None
