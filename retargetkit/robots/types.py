"""The robot bundle types: :class:`RobotBundle`, its named frames and its intermediate skeleton
(read from ``robot.yaml`` by :mod:`retargetkit.robots.loader`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.skeleton import Skeleton

if TYPE_CHECKING:
    from retargetkit.kinematics.motion import Motion
    from retargetkit.robots.mujoco_fk import RobotKinematics
    from retargetkit.trajectory import JointTrajectory


@dataclass(frozen=True)
class RobotFrame:
    """A point fixed to a robot body (offset in the body frame, metres)."""

    name: str
    body: str
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Sole:
    """A foot's sole: the box ``length`` x ``width`` (m) centred on ``frame``, along its body's x
    (forward) and y axes; on the floor at the home pose."""

    side: str
    frame: str
    length: float
    width: float

    def corners(self) -> np.ndarray:
        """``(4, 3)`` sole corners in the frame's axes, relative to the frame."""
        hl, hw = self.length / 2.0, self.width / 2.0
        return np.array([[hl, hw, 0.0], [hl, -hw, 0.0], [-hl, hw, 0.0], [-hl, -hw, 0.0]])


@dataclass(frozen=True)
class IntermediateSkeleton:
    """The paper's intermediate BVH skeleton of a robot and its joint mapping.

    Attributes:
        skeleton: BVH skeleton (rest pose = the robot at ``tpose``).
        robot_joint: per skeleton joint, the robot joint it drives, or None.
        axis: per skeleton joint, unit rotation axis in the rest frame (zeros if fixed).
        sign: per skeleton joint, +1 or -1.
        tpose: robot joint values at the rest pose.
        axes_from_robot: 3x3 rotation mapping robot world coordinates to BVH ones.
    """

    skeleton: Skeleton
    robot_joint: tuple[str | None, ...]
    axis: np.ndarray
    sign: np.ndarray
    tpose: Mapping[str, float]
    axes_from_robot: np.ndarray

    @property
    def actuated(self) -> list[int]:
        """Indices of skeleton joints that drive a robot joint."""
        return [i for i, r in enumerate(self.robot_joint) if r is not None]

    def rotations_from_q(self, q: Mapping[str, float] | np.ndarray, joint_names: list[str] | None = None) -> np.ndarray:
        """Local skeleton rotations ``(..., J, 4)`` for robot joint values.

        ``q`` is a mapping name -> value or an array ``(..., n)`` ordered as
        ``joint_names``.
        """
        if isinstance(q, Mapping):
            get = lambda name: np.asarray(q.get(name, 0.0), dtype=np.float64)
            shape = np.shape(next(iter(q.values()))) if q else ()
        else:
            arr = np.asarray(q, dtype=np.float64)
            index = {n: i for i, n in enumerate(joint_names or [])}
            get = lambda name: arr[..., index[name]]
            shape = arr.shape[:-1]
        out = rot.identity(shape + (self.skeleton.n_joints,))
        for j, name in enumerate(self.robot_joint):
            if name is None:
                continue
            theta = self.sign[j] * (get(name) - self.tpose.get(name, 0.0))
            out[..., j, :] = rot.from_axis_angle(self.axis[j], theta)
        return out

    def q_from_rotations(self, rotations: np.ndarray, joint_names: list[str]) -> np.ndarray:
        """Robot joint values ``(..., n)`` from skeleton rotations by twist about each axis.

        Where several skeleton joints drive one robot joint the first wins.
        Angles are wrapped to (-pi, pi] around the T-pose value; unwrapping
        over time and clamping to limits is the caller's job.
        """
        rotations = np.asarray(rotations, dtype=np.float64)
        q = np.zeros(rotations.shape[:-2] + (len(joint_names),))
        for j in reversed(self.actuated):
            name = self.robot_joint[j]
            if name not in joint_names:
                continue
            theta = rot.twist_angle(rotations[..., j, :], self.axis[j])
            q[..., joint_names.index(name)] = self.tpose.get(name, 0.0) + self.sign[j] * theta
        return q


@dataclass(frozen=True)
class RobotBundle:
    """A robot: its MJCF model, limits, named frames and intermediate skeleton."""

    name: str
    root: Path
    model_path: Path
    height: float
    base_body: str
    joint_names: tuple[str, ...]
    joint_ranges: np.ndarray
    velocity_limits: np.ndarray
    acceleration_limits: np.ndarray
    home: np.ndarray
    frames: Mapping[str, RobotFrame]
    end_effectors: Mapping[str, str]
    intermediate: IntermediateSkeleton
    description: str = ""
    license: str = ""
    plugins: Mapping[str, Any] = field(default_factory=dict)
    #: the base body has a free joint: trajectories carry the root pose (``JointTrajectory.root_*``)
    floating_base: bool = False
    feet: Mapping[str, Sole] = field(default_factory=dict)  # side -> sole
    legs: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # side -> hinges, hip to ankle

    def plugin_section(self, name: str) -> Mapping[str, Any]:
        """robot.yaml's ``plugins.<name>`` (validated by the plugin that registered ``name``), or {}."""
        return self.plugins.get(name, {})

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def joint_index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"robot {self.name!r} has no joint {name!r} (joints: {', '.join(self.joint_names)})") from None

    def leg_joint_indices(self) -> list[int]:
        """Indices in :attr:`joint_names` of the legs' hinges, side by side as :attr:`legs` lists them, hip to
        ankle (empty for a robot without legs)."""
        return [self.joint_index(j) for side in self.legs for j in self.legs[side]]

    def q_from_mapping(self, values: Mapping[str, float]) -> np.ndarray:
        """Joint vector from a name -> value mapping (others 0); unknown names raise."""
        q = np.zeros(self.n_joints)
        for k, v in values.items():
            q[self.joint_index(k)] = float(v)
        return q

    def trajectory_q(self, traj: "JointTrajectory") -> np.ndarray:
        """``(T, n)`` joint values of ``traj`` in this robot's joint order (missing joints at home)."""
        if tuple(traj.joint_names) == tuple(self.joint_names):
            return traj.q
        q = np.tile(self.home, (traj.n_frames, 1))
        for i, n in enumerate(traj.joint_names):
            q[:, self.joint_index(n)] = traj.q[:, i]
        return q

    def trajectory_motion(self, traj: "JointTrajectory", fps: float | None = None) -> "Motion":
        """``traj`` as a motion of the intermediate BVH skeleton, at ``fps`` (default: the
        trajectory's, else 30). The root stays at its offset, or, for a trajectory with a root
        pose, follows the base body (:meth:`bvh_root`)."""
        from retargetkit.kinematics.motion import Motion

        inter = self.intermediate
        rotations = inter.rotations_from_q(self.trajectory_q(traj), list(self.joint_names))
        if traj.has_root:
            root, turn = self.bvh_root(traj.root_pos, traj.root_quat)
            rotations[:, 0] = rot.multiply(turn, rotations[:, 0])
        else:
            root = np.broadcast_to(inter.skeleton.offsets[0], (traj.n_frames, 3))
        fps = fps or traj.fps
        return Motion(inter.skeleton, rotations, root, fps if fps and fps > 0 else 30.0)

    def bvh_root(self, root_pos: np.ndarray, root_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The skeleton root's BVH position ``(T, 3)`` (skeleton units) and rotation ``(T, 4)`` for
        base poses ``root_pos`` (m) and ``root_quat`` (w, x, y, z) in robot world axes.

        The rest skeleton is the robot with its base at the model's reference pose ``(p0, R0)``
        (MuJoCo ``qpos0``), the root joint at the base body: moving the base to ``(p, R)``
        moves the root to ``offset + M (p - p0)`` (in skeleton units) and turns it by
        ``M R R0^T M^T`` (``M``: ``axes_from_robot``)."""
        from retargetkit.errors import RetargetkitError
        from retargetkit.kinematics.skeleton import UNIT_SCALE

        kin = self.kinematics
        if kin.root_adr is None:
            raise RetargetkitError(f"robot {self.name!r} has a fixed base: a trajectory with a root pose does not fit it")
        inter = self.intermediate
        M = inter.axes_from_robot
        p0 = kin.model.qpos0[kin.root_adr:kin.root_adr + 3]
        q0 = rot.normalize(kin.model.qpos0[kin.root_adr + 3:kin.root_adr + 7])
        per_unit = 1.0 / UNIT_SCALE[inter.skeleton.units]
        pos = inter.skeleton.offsets[0] + per_unit * (np.asarray(root_pos, dtype=np.float64) - p0) @ M.T
        qm = rot.from_matrix(M)
        turn = rot.multiply(rot.multiply(qm, rot.normalize(root_quat)), rot.conjugate(rot.multiply(qm, q0)))
        return pos, rot.normalize(turn)

    def clamp(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.joint_ranges[:, 0], self.joint_ranges[:, 1])

    @cached_property
    def kinematics(self) -> "RobotKinematics":
        from retargetkit.robots.mujoco_fk import RobotKinematics

        return RobotKinematics(self)
