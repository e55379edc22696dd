"""Whole-body targets of a floating-base robot: the root, the legs and planted feet, from a human motion.

Every point of the human is taken in robot axes and metres, against the clip's own ground (from
the feet, :func:`retargetkit.retargeting.contacts.detect_contacts`), and scaled by one factor
``s`` = robot leg length / human leg length (hip to knee to ankle, from the bone chains, not
from a pose)::

    root     = home_pelvis_xy + s * (h_pelvis - h_pelvis(0))_xy,   z: s * (h_pelvis_z - ground)
    knee     = root + s * (h_knee - h_pelvis)
    sole     = (xy: its toe edge on s * (h_toe - h_pelvis(0)) + home_pelvis_xy, z: s * height of the lowest foot point)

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
from retargetkit.retargeting.contacts import (SIDES, ContactThresholds, ContactTracker, FootContacts, detect_contacts,
                                              foot_points, split_up)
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
        scale: the human-to-robot scale of the root and the legs (None: :meth:`leg_scale`, from the
            leg lengths).
    """

    def __init__(self, robot: RobotBundle, human, upper: TargetBuilder,
                 thresholds: ContactThresholds = ContactThresholds(), scale: float | None = None):
        missing = [r for r in LEG_ROLES if not human.has_role(r)]
        if missing:
            raise ProfileError(f"human skeleton (profile {human.profile or 'none'}) lacks leg roles for the whole "
                               f"body: {', '.join(missing)}")
        self.robot, self.human, self.upper, self.thresholds = robot, human, upper, thresholds
        self.scale = scale
        kin = robot.kinematics
        kin.set_q(robot.home)
        self.home = {f: kin.frame_position(f) for f in robot.frames}
        self.home_pelvis = self.home["pelvis"]
        self.home_hips = 0.5 * (self.home["left_hip"] + self.home["right_hip"])
        self.robot_hip_height = float(self.home_hips[2] - min(self.home[f"{s}_foot"][2] for s in SIDES))

    def leg_scale(self, pos: np.ndarray, contacts: FootContacts) -> float:
        """``s``: the configured ``scale``, else the robot's hip height standing over the human's (hip
        to knee to ankle along the bone chains, plus the human ankle's median height above the ground
        while its foot is in contact); ``pos``: the human's joint positions (:meth:`_positions`)."""
        hj = self.human
        length = lambda a, b: hj.chain_length(hj.role_index(a), hj.role_index(b)) * hj.scale_to_m
        legs, ankles = [], []
        for side in SIDES:
            legs.append(length(f"{side}_upper_leg", f"{side}_lower_leg") + length(f"{side}_lower_leg", f"{side}_foot"))
            z = pos[:, hj.role_index(f"{side}_foot"), 2] - contacts.ground
            c = np.asarray(contacts.contact[side], dtype=bool)
            ankles.append(float(np.median(z[c] if c.any() else z)))
        if self.scale is not None:
            return float(self.scale)
        return self.robot_hip_height / max(float(np.mean(legs)) + max(float(np.mean(ankles)), 0.0), 1e-6)

    def build(self, motion: Motion, contacts: FootContacts | None = None) -> WholeBodyTargets:
        """Targets for every frame of ``motion``; ``contacts``: the human's (default: detected over the clip)."""
        points = foot_points(motion)
        contacts = contacts or detect_contacts(motion, self.thresholds, points)
        pos = self._positions(motion)
        return self._assemble(motion, pos, points, contacts, self.leg_scale(pos, contacts), self._hips(pos)[0, :2],
                              self._hold_offline)

    def _positions(self, motion: Motion) -> np.ndarray:
        """``(T, J, 3)`` human joint positions in robot axes and metres."""
        return motion.positions() @ self.upper.axes.T * self.human.scale_to_m

    def _hips(self, pos: np.ndarray) -> np.ndarray:
        hj = self.human
        return 0.5 * (pos[:, hj.role_index("left_upper_leg")] + pos[:, hj.role_index("right_upper_leg")])

    def _assemble(self, motion: Motion, pos: np.ndarray, points: dict[str, np.ndarray], contacts: FootContacts,
                  s: float, origin_xy: np.ndarray, hold) -> WholeBodyTargets:
        """The targets of ``motion``'s frames (``pos``: :meth:`_positions`, ``points``: its
        :func:`~retargetkit.retargeting.contacts.foot_points`), placed at scale ``s`` from
        the human hips' ``origin_xy`` and the contacts' ground; ``hold(side, position, yaw, contact)``
        holds the soles of the contact frames (offline: at the landing frame's place)."""
        hj = self.human
        # the contacts' ground is metres along the human's up axis, which the axes take to robot z
        origin = np.array([origin_xy[0], origin_xy[1], contacts.ground])
        home_xy = np.array([self.home_hips[0], self.home_hips[1], 0.0])
        place = lambda p: home_xy + s * (p - origin)
        yaw = np.unwrap(self.upper.pelvis_yaw(pos))
        # the robot's pelvis where its hips go, at its own pelvis-over-hips offset turned by the heading
        root = place(self._hips(pos)) + np.einsum("tij,j->ti", yaw_matrices(yaw), self.home_pelvis - self.home_hips)
        # each leg hangs from the robot's own hip (its hip width, not the scaled human's: a narrow
        # human gait would cross the robot's legs), along the human leg's scaled vector
        R = yaw_matrices(yaw)
        hip = {side: root + np.einsum("tij,j->ti", R, self.home[f"{side}_hip"] - self.home_pelvis) for side in SIDES}
        human_hip = {side: pos[:, hj.role_index(f"{side}_upper_leg")] for side in SIDES}
        knees = {side: hip[side] + s * (pos[:, hj.role_index(f"{side}_lower_leg")] - human_hip[side]) for side in SIDES}
        points = {side: p @ self.upper.axes.T for side, p in points.items()}   # metres, robot axes
        feet = {}
        for side in SIDES:
            placed = hip[side][:, None] + s * (points[side] - human_hip[side][:, None])
            position, foot_yaw = self._sole(placed, s * contacts.height[side], yaw,
                                            self.robot.feet[side].length / 2.0)
            feet[side] = hold(side, position, foot_yaw, np.asarray(contacts.contact[side], dtype=bool))
        upper = self._upper_in_world(self.upper.build(motion), root)
        out = WholeBodyTargets(root, yaw, knees, feet, upper, s, contacts, {"scale": s, "ground_m": float(contacts.ground)})
        upper.whole_body = out
        return out

    @staticmethod
    def _sole(points: np.ndarray, height: np.ndarray, pelvis_yaw: np.ndarray,
              front: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """A sole's target position ``(T, 3)`` and yaw ``(T,)`` from the placed foot points ``(T, K, 3)``:
        the sole's toe edge (``front`` m ahead of its frame) on the human's foremost foot point (the
        toe's tip, else the toes), at the scaled height of the foot's lowest point. Placed by its toe
        edge, as it is planted: a foot that pivots on its forefoot (a turn, a landing) moves the
        robot's toes as little as the human's, whatever the two feet's lengths."""
        heel, toe = points[:, 0], points[:, -1]
        d = toe - heel
        flat = np.linalg.norm(d[:, :2], axis=1)
        length = np.linalg.norm(d, axis=1)
        # the foot's own heading, relative to the pelvis's, weighed in smoothly: fully while the foot
        # lies flat enough (its horizontal length over 0.7 of its length) and points within 60 deg of
        # the pelvis, not at all when it stands near vertical (toe-off, a kick: no heading of its own)
        # or points sideways or back (a foot pitched past vertical reads 180 deg off); a switch
        # would jump the target by the whole offset in one frame
        relative = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - pelvis_yaw)))
        flatness = np.clip((flat / np.maximum(length, 1e-9) - 0.3) / 0.4, 0.0, 1.0) * (length > 1e-6)
        weight = flatness * np.clip(2.0 * np.cos(relative), 0.0, 1.0) if points.shape[1] > 1 else 0.0
        yaw = pelvis_yaw + weight * relative
        centre = toe[:, :2] - front * np.column_stack([np.cos(yaw), np.sin(yaw)])
        return np.column_stack([centre, np.maximum(height, 0.0)]), yaw

    @staticmethod
    def _hold_offline(side: str, position: np.ndarray, yaw: np.ndarray, contact: np.ndarray) -> FootTargets:
        """From each landing frame on, the landing frame's xy and yaw, on the floor; planted also the
        frame after each contact."""
        start = contact & ~np.concatenate([[False], contact[:-1]])
        landing = np.maximum.accumulate(np.where(start, np.arange(len(contact)), 0))
        position, yaw = position.copy(), yaw.copy()
        position[contact] = np.column_stack([position[landing[contact], 0], position[landing[contact], 1],
                                             np.zeros(int(contact.sum()))])
        yaw[contact] = yaw[landing[contact]]
        return FootTargets(position, yaw, contact, contact | np.concatenate([[False], contact[:-1]]))

    def _upper_in_world(self, tg: Targets, root: np.ndarray) -> Targets:
        """The upper body's heading-removed targets turned by the heading and carried by the root."""
        R = yaw_matrices(tg.yaw)
        rest_pelvis = self.upper.rest.get("pelvis", self.upper.rest["waist"])
        positions = root[:, None, :] + np.einsum("tij,tkj->tki", R, tg.positions - rest_pelvis)
        hand = {f: R @ r for f, r in tg.hand_rotations.items()}
        torso = None if tg.torso_rotation is None else R @ tg.torso_rotation
        return Targets(tg.frames, positions, torso, tg.scales, tg.fps, dict(tg.info), hand, tg.arm_bases, tg.yaw)


class WholeBodyStream:
    """The whole body's targets live, frame by frame and causal: the ground is a low percentile of
    the lowest foot point over the frames seen (the last ``history``), each foot's contact goes
    through a :class:`~retargetkit.retargeting.contacts.ContactTracker`, and the leg scale and
    the origin are fixed on the first frame after :meth:`reset`."""

    def __init__(self, builder: WholeBodyTargetBuilder, history: int = 300):
        self.builder, self.history = builder, history
        self.reset()

    def reset(self) -> None:
        from collections import deque

        self._lowest: deque[float] = deque(maxlen=self.history)
        self._trackers = {s: ContactTracker(self.builder.thresholds) for s in SIDES}
        self._prev: dict[str, np.ndarray] = {}
        self._held: dict[str, tuple[np.ndarray, float]] = {}
        self._was: dict[str, bool] = {s: False for s in SIDES}
        self._scale: float | None = None
        self._origin: np.ndarray | None = None

    def __call__(self, motion: Motion) -> WholeBodyTargets:
        """The targets of ``motion``'s newest frame (``len() == 1``)."""
        b = self.builder
        last = motion.slice(motion.n_frames - 1, motion.n_frames)
        points = foot_points(last)
        up = last.skeleton.up
        heights, speeds = {}, {}
        for side, p in points.items():
            h, horizontal = split_up(p[0], up)
            k = int(np.argmin(h))
            prev = self._prev.get(side)
            speeds[side] = 0.0 if prev is None else float(np.linalg.norm(horizontal[k] - prev[k]) * motion.fps)
            self._prev[side] = horizontal
            heights[side] = float(h[k])
        self._lowest.append(min(heights.values()))
        ground = float(np.percentile(np.asarray(self._lowest), b.thresholds.ground_percentile))
        contact = {s: np.array([self._trackers[s].update(heights[s] - ground, speeds[s])]) for s in SIDES}
        contacts = FootContacts(contact, ground, {s: np.array([heights[s] - ground]) for s in SIDES},
                                {s: np.array([speeds[s]]) for s in SIDES})
        pos = b._positions(last)
        if self._scale is None:
            self._scale = b.leg_scale(pos, contacts)
            self._origin = b._hips(pos)[0, :2]
        return b._assemble(last, pos, points, contacts, self._scale, self._origin, self._hold)

    def _hold(self, side: str, position: np.ndarray, yaw: np.ndarray, contact: np.ndarray) -> FootTargets:
        """Hold a contact sole at its landing frame's place (planted also the frame after a contact)."""
        position, yaw = position.copy(), yaw.copy()
        if contact[0]:
            if side not in self._held:
                self._held[side] = (position[0, :2].copy(), float(yaw[0]))
            xy, y = self._held[side]
            position[0] = [xy[0], xy[1], 0.0]
            yaw[0] = y
        else:
            self._held.pop(side, None)
        planted = np.array([bool(contact[0]) or self._was[side]])
        self._was[side] = bool(contact[0])
        return FootTargets(position, yaw, contact, planted)
