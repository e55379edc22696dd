"""Limb-relative end-effector error between a human motion and a robot motion.

For each end effector (``head``, ``left_hand``, ``right_hand``: the joint of
that body role, i.e. the head joint and the wrists) the vector from its limb
base to it is taken in both skeletons:

* human: base of the head is the pelvis; base of a hand is its
  ``*_upper_arm`` joint (the shoulder); base of a foot (a legged robot's, :data:`FOOT_ROLES`,
  fitted on their own) is its ``*_upper_leg`` joint (the hip);
* robot (its intermediate skeleton): base of the head is the first actuated
  joint on the way from the root to the head (the waist: the base is fixed);
  base of a hand is its ``*_upper_arm`` joint.

The human vectors are scaled by the ratio of the limb lengths (robot / human,
rest chain lengths), one rotation shared by every end effector and frame is
fitted (Kabsch) to take the human vectors onto the robot's (which absorbs the
two skeletons' axis conventions), and the RMS distance per end effector is
reported in cm at the robot's scale. This is what the GAN retargeter is
trained to match; it is independent of any IK target builder.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retargetkit.robots.bundle import RobotBundle
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.trajectory import JointTrajectory

EE_ROLES = ("head", "left_hand", "right_hand")
#: a legged robot's feet (the ankles), each from its hip (``*_upper_leg``); fitted on their own
FOOT_ROLES = ("left_foot", "right_foot")


@dataclass(frozen=True)
class Limb:
    """One end effector of a skeleton: its joint, its limb base and the rest limb length (m)."""

    role: str
    joint: int
    base: int
    length: float


def _role_joint(sk: Skeleton, role: str) -> int:
    """The body-role joint (wrist, head joint) first; else the declared end effector."""
    return sk.index(sk.roles[role]) if role in sk.roles else sk.role_index(role)


def _limb(sk: Skeleton, role: str, head_base: int) -> Limb:
    j = _role_joint(sk, role)
    side = role.split("_")[0]
    if role == "head":
        base = head_base
    elif role in FOOT_ROLES:
        base = sk.role_index(f"{side}_upper_leg")
    else:
        base = sk.role_index(f"{side}_upper_arm")
    return Limb(role, j, base, sk.chain_length(base, j) * sk.scale_to_m)


def human_limbs(human: Skeleton, roles: tuple[str, ...] = EE_ROLES) -> list[Limb]:
    """Limbs of a profiled human skeleton (head from the pelvis, hands from the upper arms)."""
    pelvis = human.role_index("pelvis")
    return [_limb(human, r, pelvis) for r in roles]


def robot_limbs(robot: RobotBundle, roles: tuple[str, ...] = EE_ROLES) -> list[Limb]:
    """Limbs of the robot's intermediate skeleton (head from the first actuated joint below it)."""
    inter = robot.intermediate
    sk = inter.skeleton
    head = _role_joint(sk, "head")
    base = next((j for j in sk.chain(0, head) if np.linalg.norm(inter.axis[j]) > 0), 0)
    return [_limb(sk, r, base) for r in roles]


def robot_positions_m(robot: RobotBundle, traj: JointTrajectory) -> np.ndarray:
    """``(T, J, 3)`` joint positions (m) of the robot's intermediate skeleton driven by ``traj``."""
    return robot.trajectory_motion(traj).positions() * robot.intermediate.skeleton.scale_to_m


def kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation ``R`` minimising ``|R a_i - b_i|`` over the rows of two ``(N, 3)`` arrays."""
    h = a.T @ b
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def limb_relative_errors_cm(human_pos: np.ndarray, human: list[Limb], robot_pos: np.ndarray,
                            robot: list[Limb]) -> dict[str, float]:
    """RMS cm (robot scale) per end-effector role.

    ``human_pos`` and ``robot_pos`` are ``(T, J, 3)`` metres (any axes, any
    origin); ``human`` and ``robot`` list the same roles in the same order.
    """
    dh, dr = [], []
    for eh, er in zip(human, robot):
        dh.append((human_pos[:, eh.joint] - human_pos[:, eh.base]) * (er.length / max(eh.length, 1e-9)))
        dr.append(robot_pos[:, er.joint] - robot_pos[:, er.base])
    R = kabsch(np.concatenate(dh), np.concatenate(dr))
    return {e.role: float(np.sqrt(np.mean(np.sum((a @ R.T - b) ** 2, -1)))) * 100.0
            for e, a, b in zip(robot, dh, dr)}


def human_reference_positions(robot: RobotBundle, motion, heading: str = "per_frame") -> np.ndarray:
    """``(T, J, 3)`` the human's joints (robot axes, metres) that a retargeter's robot is compared with:
    ``heading`` removed for a fixed base (its base never turns), kept for a floating one (it turns with
    the human)."""
    from retargetkit.retargeting.targets import TargetBuilder

    return TargetBuilder(robot, motion.skeleton, heading="keep" if robot.floating_base else heading).human_world(motion)


def limb_relative_metrics(robot: RobotBundle, motion, traj: JointTrajectory,
                          human_pos: np.ndarray | None = None) -> dict[str, dict[str, float]]:
    """``{"limb_relative_cm": {head, left_hand, right_hand}}`` and, for a floating base on a human with
    legs, ``"foot_limb_relative_cm"``: what ``retargetkit eval`` reports as ``ee_error_cm`` /
    ``foot_error_cm``, the same for every retargeter (``human_pos``: :func:`human_reference_positions`,
    computed when not given)."""
    hp = human_reference_positions(robot, motion) if human_pos is None else human_pos
    r_pos = robot_positions_m(robot, traj)
    out = {"limb_relative_cm": limb_relative_errors_cm(hp, human_limbs(motion.skeleton), r_pos, robot_limbs(robot))}
    if robot.floating_base and all(motion.skeleton.has_role(f"{s}_upper_leg") for s in ("left", "right")):
        out["foot_limb_relative_cm"] = limb_relative_errors_cm(hp, human_limbs(motion.skeleton, FOOT_ROLES), r_pos,
                                                               robot_limbs(robot, FOOT_ROLES))
    return out


__all__ = ["EE_ROLES", "Limb", "human_limbs", "robot_limbs", "robot_positions_m", "kabsch", "limb_relative_errors_cm",
           "human_reference_positions", "limb_relative_metrics"]
