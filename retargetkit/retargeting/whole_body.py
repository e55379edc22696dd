"""Whole-body targets of a floating-base robot: the root, the legs and planted feet, from a human motion.

Every point of the human is taken in robot axes and metres, against the clip's own ground (from
the feet, :func:`retargetkit.retargeting.contacts.detect_contacts`), and scaled by one factor
``s`` = robot leg length / human leg length (hip to knee to ankle, from the bone chains, not
from a pose)::

    root     = home_pelvis_xy + s * (h_pelvis - h_pelvis(0))_xy,   z: s * (h_pelvis_z - ground)
    knee     = root + s * (h_knee - h_pelvis)
    sole     = (xy: s * (h_sole - h_pelvis(0)) + home_pelvis_xy, z: s * height of the lowest foot point)

One factor for all of them keeps the targets consistent with each other: a scaled human whose
feet are planted has planted scaled feet under a scaled pelvis. While the human foot is in
contact the robot sole is *planted*: held where it landed (its xy and yaw at the landing frame),
flat, on the floor; the IK holds it as a constraint. The upper body keeps the fixed-base
targets (:class:`retargetkit.retargeting.targets.TargetBuilder`, heading removed per frame),
turned back by the heading and carried by the root target.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from retargetkit.errors import ProfileError
from retargetkit.kinematics.motion import Motion
from retargetkit.retargeting.contacts import SIDES, ContactThresholds, FootContacts, detect_contacts, foot_points
from retargetkit.retargeting.targets import TargetBuilder, Targets
from retargetkit.robots.types import RobotBundle

#: human roles the whole body reads besides the upper body's
LEG_ROLES = tuple(f"{s}_{p}" for s in SIDES for p in ("upper_leg", "lower_leg", "foot"))


def yaw_matrices(yaw: np.ndarray) -> np.ndarray:
    """``(T, 3, 3)`` rotations by ``yaw`` about z."""
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros((len(yaw), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1], out[:, 2, 2] = c, -s, s, c, 1.0
    return out


@dataclass
class FootTargets:
    """One sole's targets: ``position (T, 3)``, ``yaw (T,)`` and the contact flags ``(T,)``;
    while in contact the position and yaw are those of the landing frame and the sole is flat
    on the floor (z = 0)."""

    position: np.ndarray
    yaw: np.ndarray
    contact: np.ndarray
    #: ``(T,)`` frames the robot sole is held: the contact frames and the one after each contact,
    #: so that the sole leaves the floor after the human's last contact frame, not on it
    planted: np.ndarray | None = None

    def rotation(self) -> np.ndarray:
        """``(T, 3, 3)`` flat sole rotations at the target yaw."""
        return yaw_matrices(self.yaw)


@dataclass
class WholeBodyTargets:
    """Targets of a floating-base robot over a clip (robot world: metres, z up, floor at z = 0).

    ``upper`` holds the upper body's targets already in the world (turned by the heading and
    carried by the root target); ``relative`` arm vectors and rotations are world-axes too.
    """

    root_position: np.ndarray            #: (T, 3) pelvis
    root_yaw: np.ndarray                 #: (T,) radians
    knees: dict[str, np.ndarray]         #: side -> (T, 3)
    feet: dict[str, FootTargets]
    upper: Targets
    scale: float
    contacts: FootContacts
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.root_position)


class WholeBodyTargetBuilder:
    """Builds :class:`WholeBodyTargets` for one (human skeleton, floating-base robot) pair.

    Args:
        robot: a bundle with ``floating_base``, both ``feet`` and the frames ``pelvis``,
            ``*_hip``, ``*_knee``, ``*_ankle`` and the soles' ``*_foot``.
        human: the human skeleton with its leg roles.
        upper: the upper body's target builder (its heading must be ``per_frame``).
        thresholds: when a human foot lands and lifts off.
    """

    def __init__(self, robot: RobotBundle, human, upper: TargetBuilder,
                 thresholds: ContactThresholds = ContactThresholds()):
        missing = [r for r in LEG_ROLES if not human.has_role(r)]
        if missing:
            raise ProfileError(f"human skeleton (profile {human.profile or 'none'}) lacks leg roles for the whole "
                               f"body: {', '.join(missing)}")
        self.robot, self.human, self.upper, self.thresholds = robot, human, upper, thresholds
        kin = robot.kinematics
        kin.set_q(robot.home)
        self.home = {f: kin.frame_position(f) for f in robot.frames}
        self.home_pelvis = self.home["pelvis"]
        self.home_hips = 0.5 * (self.home["left_hip"] + self.home["right_hip"])
        self.robot_hip_height = float(self.home_hips[2] - min(self.home[f"{s}_foot"][2] for s in SIDES))

    def leg_scale(self, motion: Motion, contacts: FootContacts) -> float:
        """``s``: the robot's hip height standing over the human's (hip to knee to ankle along the bone
        chains, plus the human ankle's median height above the ground while its foot is in contact)."""
        hj = self.human
        length = lambda a, b: hj.chain_length(hj.role_index(a), hj.role_index(b)) * hj.scale_to_m
        pos = motion.positions() * hj.scale_to_m @ self.upper.axes.T
        legs, ankles = [], []
        for side in SIDES:
            legs.append(length(f"{side}_upper_leg", f"{side}_lower_leg") + length(f"{side}_lower_leg", f"{side}_foot"))
            z = pos[:, hj.role_index(f"{side}_foot"), 2] - contacts.ground
            c = np.asarray(contacts.contact[side], dtype=bool)
            ankles.append(float(np.median(z[c] if c.any() else z)))
        return self.robot_hip_height / max(float(np.mean(legs)) + max(float(np.mean(ankles)), 0.0), 1e-6)

    scale = 1.0  #: the last clip's leg scale

    def build(self, motion: Motion, contacts: FootContacts | None = None) -> WholeBodyTargets:
        """Targets for every frame of ``motion``; ``contacts``: the human's (default: detected over the clip)."""
        contacts = contacts or detect_contacts(motion, self.thresholds)
        A = self.upper.axes
        s = self.scale = self.leg_scale(motion, contacts)
        hj = self.human
        pos = motion.positions() @ A.T * hj.scale_to_m          # (T, J, 3) robot axes, metres
        pelvis = pos[:, hj.role_index("pelvis")]
        hips = 0.5 * (pos[:, hj.role_index("left_upper_leg")] + pos[:, hj.role_index("right_upper_leg")])
        # the contacts' ground is metres along the human's up axis, which A takes to robot z
        origin = np.array([hips[0, 0], hips[0, 1], contacts.ground])
        home_xy = np.array([self.home_hips[0], self.home_hips[1], 0.0])
        place = lambda p: home_xy + s * (p - origin)
        yaw = np.unwrap(self.upper.pelvis_yaw(pos))
        # the robot's pelvis where its hips go, at its own pelvis-over-hips offset turned by the heading
        root = place(hips) + np.einsum("tij,j->ti", yaw_matrices(yaw), self.home_pelvis - self.home_hips)
        knees = {side: place(pos[:, hj.role_index(f"{side}_lower_leg")]) for side in SIDES}
        points = {side: p @ A.T for side, p in foot_points(motion).items()}   # metres, robot axes
        feet = {side: self._foot(place(points[side]), contacts, side, yaw) for side in SIDES}
        upper = self._upper_in_world(self.upper.build(motion), root)
        out = WholeBodyTargets(root, yaw, knees, feet, upper, s, contacts, {"scale": s, "ground_m": float(contacts.ground)})
        upper.whole_body = out
        return out

    def _foot(self, points: np.ndarray, contacts: FootContacts, side: str, pelvis_yaw: np.ndarray) -> FootTargets:
        """A sole's targets from the placed foot points ``(T, K, 3)`` (foot joint first, toe last)."""
        heel, toe = points[:, 0], points[:, -1]
        centre = 0.5 * (heel + toe)
        d = toe - heel
        yaw = np.unwrap(np.arctan2(d[:, 1], d[:, 0])) if points.shape[1] > 1 else pelvis_yaw.copy()
        height = np.maximum(self.scale * contacts.height[side], 0.0)
        position = np.column_stack([centre[:, 0], centre[:, 1], height])
        contact = np.asarray(contacts.contact[side], dtype=bool)
        # planted: from each landing frame on, hold the landing frame's xy and yaw, flat on the floor
        start = contact & ~np.concatenate([[False], contact[:-1]])
        landing = np.maximum.accumulate(np.where(start, np.arange(len(contact)), 0))
        held = contact.copy()
        position[held] = np.column_stack([position[landing[held], 0], position[landing[held], 1],
                                          np.zeros(int(held.sum()))])
        yaw = yaw.copy()
        yaw[held] = yaw[landing[held]]
        planted = contact | np.concatenate([[False], contact[:-1]])
        return FootTargets(position, yaw, contact, planted)

    def _upper_in_world(self, tg: Targets, root: np.ndarray) -> Targets:
        """The upper body's heading-removed targets turned by the heading and carried by the root."""
        R = yaw_matrices(tg.yaw)
        rest_pelvis = self.upper.rest.get("pelvis", self.upper.rest["waist"])
        positions = root[:, None, :] + np.einsum("tij,tkj->tki", R, tg.positions - rest_pelvis)
        hand = {f: R @ r for f, r in tg.hand_rotations.items()}
        torso = None if tg.torso_rotation is None else R @ tg.torso_rotation
        return Targets(tg.frames, positions, torso, tg.scales, tg.fps, dict(tg.info), hand, tg.arm_bases, tg.yaw)
