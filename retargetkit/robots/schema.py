"""The ``robot.yaml`` schema, read by the generic config reader; what needs the MJCF model (joint and
body names, ranges) is checked by :mod:`retargetkit.robots.loader`.

A bundle is a folder with a ``robot.yaml`` next to its MJCF model; the file::

    name: torobo
    model: torobo.xml                 # MJCF, relative to robot.yaml
    height: 1.32                      # m, floor (or lowest point) to the top of the head
    base_body: base_link
    base: fixed                       # or floating: the base body has a free joint (legged robots);
                                      # its reference pose (MuJoCo qpos0) is the home root pose
    feet:                             # a floating base's soles: a *_foot frame and the sole's size (m)
      left: {frame: left_foot, size: [0.2, 0.06]}   # length along the foot body's x, width along y
    legs: {left: [left_hip_pitch_joint, ...]}   # hinges from the hip to the ankle (no toe)
    velocity_limits: {default: 3.0, torso/joint_1: 1.5}   # rad/s
    home: {left_arm/joint_2: -0.2}    # rad, joints not named are 0
    frames:                           # named robot frames: body + offset (m)
      head: {body: head/link_3, pos: [0.1, 0, 0]}
    end_effectors: {head: head, left_hand: left_hand, right_hand: right_hand}
    intermediate_skeleton:
      units: cm
      axes_from_robot: [[0, 1, 0], [0, 0, 1], [1, 0, 0]]  # BVH = M @ robot
      tpose: {left_arm/joint_2: -1.5708}                  # q at the T-pose
      joints:
        - {name: Root, offset: [0, 0, 0]}
        - {name: WaistYaw, parent: Root, offset: [0, 42.5, 0],
           robot_joint: torso/joint_1, axis: [0, 1, 0], sign: 1}
        - {name: HeadEnd, parent: HeadPitch, offset: [0, 0, 10], end_effector: head}
      roles: {pelvis: Root, chest: Chest}

Each actuated skeleton joint drives one robot joint:
``q = tpose[robot_joint] + sign * theta`` where ``theta`` is the joint's
rotation about ``axis`` (in the skeleton's rest frame). Joints without a
``robot_joint`` are fixed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from retargetkit.config import Checker, Config, bounds
from retargetkit.kinematics.skeleton import BODY_ROLES, END_EFFECTOR_ROLES

#: the named upper-body frames (IK targets, metrics, viewers)
UPPER_FRAME_NAMES = (
    "waist", "torso", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hand", "right_hand",
)
#: the named frames of a legged robot: the pelvis (the floating base's body), hips, knees, ankles
#: and the soles (``*_foot``: the centre of the sole, on its underside)
LEG_FRAME_NAMES = (
    "pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_foot", "right_foot",
)
#: the named robot frames the core knows; others are refused
FRAME_NAMES = UPPER_FRAME_NAMES + LEG_FRAME_NAMES
BASES = ("fixed", "floating")
SIDES = ("left", "right")


def check_roles(c: Checker, key: str, roles: Mapping[str, str], allowed: Sequence[str], role_kind: str,
                targets: Sequence[str], target_kind: str) -> None:
    """Every ``role: target`` of the mapping at ``key`` names an ``allowed`` role and one of ``targets``."""
    for role, target in roles.items():
        if role not in allowed:
            raise c.error(f"unknown {role_kind} (allowed: {', '.join(allowed)})", c.key_of(f"{key}.{role}"))
        if target not in targets:
            raise c.error(f"unknown {target_kind} {target!r} ({target_kind.split()[-1]}s: {', '.join(targets)})",
                          c.key_of(f"{key}.{role}"))


@dataclass
class FrameSpec(Config):
    """``frames.<name>``: a point fixed to a robot body (offset in the body frame, m)."""

    body: str
    pos: tuple[float, ...] = field(default=(0.0, 0.0, 0.0), metadata={"length": 3})


@dataclass
class SoleSpec(Config):
    """``feet.<side>``: a sole, a box of ``size`` (length along the foot body's x, width along its
    y; m) centred on the frame ``frame`` (a ``*_foot`` frame on the sole's underside), flat on the
    floor at the robot's home pose."""

    frame: str
    size: tuple[float, ...] = field(metadata={"length": 2, **bounds(0.005)})


@dataclass(kw_only=True)
class JointSpec(Config):
    """One joint of ``intermediate_skeleton.joints``; with a ``robot_joint`` it is actuated about ``axis``."""

    name: str
    parent: str | None = None
    offset: tuple[float, ...] = field(metadata={"length": 3})
    robot_joint: str | None = None
    axis: tuple[float, ...] | None = field(default=None, metadata={"length": 3})
    sign: int = field(default=1, metadata={"choices": (1, -1)})
    end_effector: str | None = None

    def check(self, c: Checker, context: Any = None) -> None:
        given = c.mapping()
        if self.robot_joint is None:
            if "axis" in given or "sign" in given:
                raise c.error("axis/sign need a robot_joint (this joint is fixed)", c.key)
        elif self.axis is None:
            raise c.error("missing required key", c.key_of("axis"))
        elif abs(np.linalg.norm(self.axis) - 1.0) > 1e-4:
            raise c.error(f"axis must be a unit vector, |axis| = {np.linalg.norm(self.axis):.6g}", c.key_of("axis"))
        if self.end_effector is not None and self.end_effector not in END_EFFECTOR_ROLES:
            raise c.error(f"unknown end-effector role {self.end_effector!r} (allowed: {', '.join(END_EFFECTOR_ROLES)})",
                          c.key_of("end_effector"))


@dataclass(kw_only=True)
class IntermediateSpec(Config):
    """``intermediate_skeleton``: the paper's intermediate BVH skeleton of the robot."""

    units: str = field(default="cm", metadata={"choices": ("cm", "m", "mm")})
    #: 3x3 rotation: BVH = M @ robot
    axes_from_robot: Any = field(default_factory=lambda: np.eye(3).tolist())
    tpose: dict[str, float] = field(default_factory=dict)  # robot q at the T-pose
    joints: list[JointSpec]
    roles: dict[str, str] = field(default_factory=dict)

    def check(self, c: Checker, context: Any = None) -> None:
        try:
            m = np.asarray(self.axes_from_robot, dtype=np.float64)
        except (TypeError, ValueError):
            m = np.zeros(0)
        if m.shape != (3, 3) or not np.allclose(m @ m.T, np.eye(3), atol=1e-6) or np.linalg.det(m) < 0:
            raise c.error("expected a 3x3 rotation matrix", c.key_of("axes_from_robot"))
        self.axes_from_robot = m
        if not self.joints:
            raise c.error("expected a non-empty list of joints", c.key_of("joints"))
        check_roles(c, "roles", self.roles, BODY_ROLES, "role", [j.name for j in self.joints], "skeleton joint")


@dataclass(kw_only=True)
class RobotYaml(Config):
    """A bundle's ``robot.yaml``."""

    name: str
    description: str = ""
    license: str = ""
    model: str  # MJCF, relative to robot.yaml
    #: m, the robot standing: the floor (z = 0), or its lowest point where lower, to the top of its
    #: geometry (a floating base: at home, the soles on the floor)
    height: float = field(metadata=bounds(0.01))
    base_body: str = "world"
    #: ``floating``: the base body has a free joint (a legged robot whose pelvis travels)
    base: str = field(default="fixed", metadata={"choices": BASES})
    feet: dict[str, SoleSpec] = field(default_factory=dict)  # side -> sole
    legs: dict[str, list[str]] = field(default_factory=dict)  # side -> hinges from the hip to the ankle
    #: rad/s per joint; ``default`` for the joints not named
    velocity_limits: dict[str, float] = field(default_factory=dict, metadata=bounds(1e-6))
    acceleration_limits: dict[str, float] = field(default_factory=dict, metadata=bounds(1e-6))
    home: dict[str, float] = field(default_factory=dict)  # rad, joints not named are 0
    frames: dict[str, FrameSpec] = field(default_factory=dict)
    end_effectors: dict[str, str] = field(default_factory=dict)  # role -> frame
    intermediate_skeleton: IntermediateSpec
    plugins: dict[str, Any] = field(default_factory=dict)  # each checked by the plugin that owns the section

    def check(self, c: Checker, context: Any = None) -> None:
        for name in self.frames:
            if name not in FRAME_NAMES:
                raise c.error(f"unknown frame name {name!r} (known: {', '.join(FRAME_NAMES)})", c.key_of(f"frames.{name}"))
        check_roles(c, "end_effectors", self.end_effectors, END_EFFECTOR_ROLES, "end-effector role", list(self.frames),
                    "frame")
        for key, table in (("feet", self.feet), ("legs", self.legs)):
            for side in table:
                if side not in SIDES:
                    raise c.error(f"expected left or right, got {side!r}", c.key_of(f"{key}.{side}"))
        for side, sole in self.feet.items():
            if sole.frame not in self.frames:
                raise c.error(f"unknown frame {sole.frame!r} (frames: {', '.join(self.frames)})",
                              c.key_of(f"feet.{side}.frame"))
        if self.base == "floating" and set(self.feet) != set(SIDES):
            raise c.error("a floating base needs both feet (feet.left and feet.right)", c.key_of("feet"))
