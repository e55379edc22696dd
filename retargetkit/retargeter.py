"""Retargeters: human motion in, robot joint trajectory out."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Callable

import numpy as np

from retargetkit.kinematics.motion import Motion
from retargetkit.robots.bundle import RobotBundle
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.trajectory import JointTrajectory


class Retargeter(ABC):
    """Maps motion of a human skeleton to joint values of a robot.

    A retargeter is built for one robot and one human skeleton. Offline use
    calls :meth:`retarget` on a whole clip; live use calls :meth:`reset`
    once, then :meth:`step` with each new frame. Outputs are always within
    the robot's joint ranges and finite.
    """

    #: Roles of the human skeleton this retargeter needs.
    required_roles: tuple[str, ...] = ()

    def __init__(self, robot: RobotBundle, human: Skeleton):
        self.robot = robot
        self.human = human
        missing = [r for r in self.required_roles if not human.has_role(r)]
        if missing:
            from retargetkit.errors import ProfileError

            raise ProfileError(
                f"{type(self).__name__} needs human roles {', '.join(missing)} which skeleton "
                f"profile {human.profile or '(none)'} does not provide"
            )

    @abstractmethod
    def reset(self, q0: np.ndarray | None = None) -> None:
        """Start a new sequence (warm start from ``q0`` or the robot's home)."""

    @abstractmethod
    def step(self, motion: Motion) -> np.ndarray:
        """Joint values ``(n,)`` for the last frame of ``motion`` (earlier frames are context)."""

    def root_pose(self) -> tuple[np.ndarray, np.ndarray] | None:
        """A floating base's pose after the last :meth:`step` (position m, quaternion w x y z); None
        for a fixed base (the default)."""
        return None

    def retarget(self, motion: Motion, progress: Callable[[int], None] | None = None) -> JointTrajectory:
        """Whole-clip retargeting; the default calls :meth:`step` frame by frame.

        ``progress(n)``, where given, is called as frames are done with the number done since
        the last call (the calls add up to ``motion.n_frames``)."""
        return self.retarget_live(motion, progress)

    def retarget_live(self, motion: Motion, progress: Callable[[int], None] | None = None) -> JointTrajectory:
        """:meth:`step` fed ``motion`` one frame at a time after a :meth:`reset`, what teleop sends, as a
        trajectory (with the root poses where :meth:`root_pose` gives them). ``progress``: as :meth:`retarget`'s."""
        import time

        self.reset()
        q = np.empty((motion.n_frames, self.robot.n_joints))
        dt = np.empty(motion.n_frames)
        roots = []
        for t in range(motion.n_frames):
            t0 = time.perf_counter()
            q[t] = self.step(motion.slice(t, t + 1))
            dt[t] = time.perf_counter() - t0
            roots.append(self.root_pose())
            if progress is not None:
                progress(1)
        if roots and all(r is not None for r in roots):
            return JointTrajectory(self.robot.joint_names, motion.times, q, compute_s=dt,
                                   root_pos=np.stack([r[0] for r in roots]), root_quat=np.stack([r[1] for r in roots]))
        return JointTrajectory(self.robot.joint_names, motion.times, q, compute_s=dt)

    def targets(self, motion: Motion):
        """The :class:`retargetkit.retargeting.targets.Targets` this retargeter follows on ``motion`` (its own
        heading and scale settings), which its target metrics and ``targets.csv`` are measured
        against; None (the default) for a retargeter without targets of its own, which is then
        measured against a default :class:`~retargetkit.retargeting.targets.TargetBuilder`."""
        return None
