"""Human-to-robot scaling: where each robot frame should be, from a human motion.

The human motion is turned into robot-world targets (metres, robot axes) by
chaining per-limb scaled bone vectors from the robot's waist::

    chest    = waist    + L_spine * unit(h_chest - h_pelvis)
    head     = chest    + L_neck  * unit(h_head  - h_chest)       (head_target: chain)
             = waist    + s_head * (h_head - h_pelvis)            (head_target: limb, default)
    shoulder = chest    + R_torso @ (robot shoulder offset from the chest)
    elbow    = shoulder + s_upper    * (h_elbow    - h_shoulder)
    wrist    = elbow    + s_forearm  * (h_wrist    - h_elbow)
    hand     = wrist    + R_hand @ palm           (palm: the robot's wrist-to-palm vector in the
                                                   hand body at its T-pose; R_hand: the human
                                                   hand's rotation from its T-pose; without a
                                                   usable T-pose: palm length * unit(h_wrist - h_elbow))

The trunk takes its directions from the human and its lengths ``L`` from the
robot (at its T-pose), and the shoulders sit where the robot's own shoulders
are, turned by the human's torso orientation ``R_torso`` (from the shoulder
line and the spine): human chest joints sit at different heights relative
to the shoulders in different mocap skeletons, and copying that offset would
put every arm target above or below the robot's shoulders. Arm segments are
scaled by ``s`` = robot segment length over the human one (sum of bone
lengths along the chain). Every scale can be overridden (for trunk and
shoulders the override multiplies the robot length). The human's root
translation is dropped (targets are root-relative) and its heading (pelvis
yaw) is removed, because the robot's base does not turn (:class:`HeadingTracker`):
by default every frame's (``per_frame``, as the limb-relative evaluation and the
GAN do), or only its slow part (``low_pass``, a causal first-order filter with
a 1 s time constant: turning round is removed while a hip twist stays in the
targets for the robot's torso yaw to take).

The arm targets are also given relative to the shoulder targets
(:attr:`Targets.arm_bases`): an IK that tracks ``elbow - shoulder`` instead of
the world point puts the hands where the human's are relative to the robot's
*actual* shoulders, which a robot whose trunk cannot follow the human's
(Torobo cannot lean sideways) otherwise misses by the trunk's error.
Hand orientation targets (:attr:`Targets.hand_rotations`) come from the human
hand bones relative to the profile's T-pose (``tpose``), where that T-pose is
one (arms sideways, spine up).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.errors import ConfigError, ProfileError
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import axis_vector
from retargetkit.robots.bundle import RobotBundle
from retargetkit.robots.schema import UPPER_FRAME_NAMES

#: robot frame -> (parent frame, human role of the segment start, human role of the end, scale key)
SEGMENTS: dict[str, tuple[str, str, str, str]] = {
    "torso": ("waist", "pelvis", "chest", "spine"),
    "head": ("torso", "chest", "head", "neck"),
    "left_shoulder": ("torso", "chest", "left_upper_arm", "shoulder"),
    "right_shoulder": ("torso", "chest", "right_upper_arm", "shoulder"),
    "left_elbow": ("left_shoulder", "left_upper_arm", "left_forearm", "upper_arm"),
    "right_elbow": ("right_shoulder", "right_upper_arm", "right_forearm", "upper_arm"),
    "left_wrist": ("left_elbow", "left_forearm", "left_hand", "forearm"),
    "right_wrist": ("right_elbow", "right_forearm", "right_hand", "forearm"),
}
HANDS = {"left_hand": ("left_wrist", "left_forearm", "left_hand"), "right_hand": ("right_wrist", "right_forearm", "right_hand")}
assert set(SEGMENTS) | set(HANDS) | {"waist"} == set(UPPER_FRAME_NAMES), "the target chain covers the upper-body frames"
#: arm frame -> the shoulder frame its relative target is taken from
ARM_BASES = {f"{side}_{part}": f"{side}_shoulder" for side in ("left", "right") for part in ("elbow", "wrist", "hand")}
HEADINGS = ("low_pass", "per_frame", "first_frame", "keep")
SCALE_KEYS = ("spine", "neck", "shoulder", "upper_arm", "forearm")
#: Human roles the target builder reads.
REQUIRED_ROLES = ("pelvis", "chest", "head", "left_upper_arm", "left_forearm", "left_hand",
                  "right_upper_arm", "right_forearm", "right_hand")

def human_to_robot_axes(up: str = "Y", forward: str = "Z") -> np.ndarray:
    """3x3 matrix taking human (BVH) coordinates to robot ones (x forward, y left, z up)."""
    u, f = axis_vector(up), axis_vector(forward)
    if abs(float(u @ f)) > 1e-9:
        raise ConfigError(f"up {up!r} and forward {forward!r} must be different axes")
    left = np.cross(u, f)
    return np.stack([f, left, u])


class HeadingTracker:
    """Which yaw to remove from each human frame; stateful, so a stream gives what a clip gives.

    ``per_frame``: the pelvis yaw of every frame; ``first_frame``: that of the first
    frame since :meth:`reset`; ``keep``: none; ``low_pass``: the pelvis yaw through a
    causal first-order low-pass filter with time constant ``tau`` seconds (turning
    round is removed, a hip twist faster than ``tau`` is kept).
    """

    def __init__(self, mode: str = "per_frame", tau: float = 1.0):
        if mode not in HEADINGS:
            raise ConfigError(f"heading must be one of {', '.join(HEADINGS)}, got {mode!r}")
        if not tau > 0:
            raise ConfigError(f"heading time constant must be positive, got {tau!r}")
        self.mode, self.tau = mode, float(tau)
        self.reset()

    def reset(self) -> None:
        self._last_raw: float | None = None  # last unwrapped pelvis yaw
        self._state: float | None = None      # first-frame yaw or filter state

    def __call__(self, yaw: np.ndarray, fps: float) -> np.ndarray:
        """Yaw to remove ``(T,)`` for the next frames' pelvis yaw ``(T,)`` (radians, any wrap)."""
        yaw = np.array(yaw, dtype=np.float64)
        if len(yaw) == 0:
            return yaw
        bad = ~np.isfinite(yaw)
        if bad.any():  # a frame without a heading keeps the last one (a NaN state would stick)
            yaw[bad] = self._last_raw if self._last_raw is not None else 0.0
        if self._last_raw is not None:  # continue the unwrapping across calls
            yaw = np.unwrap(np.concatenate([[self._last_raw], yaw]))[1:]
        else:
            yaw = np.unwrap(yaw)
        first = self._state is None
        self._last_raw = float(yaw[-1])
        if self.mode == "per_frame":
            return yaw
        if self.mode == "keep":
            return np.zeros_like(yaw)
        if first:
            self._state = float(yaw[0])
        if self.mode == "first_frame":
            return np.full_like(yaw, self._state)
        a = 1.0 - np.exp(-1.0 / (max(fps, 1e-6) * self.tau))
        out = np.empty_like(yaw)
        y = self._state
        for t, v in enumerate(yaw):
            y += a * (v - y)
            out[t] = y
        self._state = float(y)
        return out


def _yaw_matrices(yaw: np.ndarray) -> np.ndarray:
    """``(T, 3, 3)`` rotations by ``-yaw`` about z (they remove the heading)."""
    c, s = np.cos(-yaw), np.sin(-yaw)
    rz = np.zeros((len(yaw), 3, 3))
    rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1.0
    return rz


@dataclass
class Targets:
    """Robot-world targets for named robot frames over time.

    Attributes:
        frames: robot frame names (keys of ``bundle.frames``).
        positions: ``(T, K, 3)`` metres.
        torso_rotation: ``(T, 3, 3)`` target world rotation of the ``torso`` frame's body, or None.
        scales: the segment scales used.
        hand_rotations: hand frame -> ``(T, 3, 3)`` target world rotation of its body (empty
            when the human profile has no usable T-pose; ``info["hand_rotations"]`` says why).
        arm_bases: arm frame -> the shoulder frame its relative target is measured from.
        yaw: ``(T,)`` the human heading removed from each frame (radians), or None.
        whole_body: a floating base's :class:`~retargetkit.retargeting.whole_body.WholeBodyTargets`
            these upper-body targets belong to, or None.
    """

    frames: tuple[str, ...]
    positions: np.ndarray
    torso_rotation: np.ndarray | None
    scales: dict[str, float]
    fps: float
    info: dict = field(default_factory=dict)
    hand_rotations: dict[str, np.ndarray] = field(default_factory=dict)
    arm_bases: dict[str, str] = field(default_factory=dict)
    yaw: np.ndarray | None = None
    whole_body: Any = None

    def position(self, frame: str) -> np.ndarray:
        return self.positions[:, self.frames.index(frame)]

    def relative(self, frame: str) -> np.ndarray:
        """``(T, 3)`` target of ``frame`` relative to its arm base (the world target if it has none)."""
        base = self.arm_bases.get(frame)
        return self.position(frame) - (self.position(base) if base is not None else 0.0)

    def __len__(self) -> int:
        return self.positions.shape[0]


def _frame_basis(lateral: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Rotation (columns forward, left, up) from a left-pointing and an up-pointing vector."""
    up = up / np.maximum(np.linalg.norm(up, axis=-1, keepdims=True), 1e-9)
    left = lateral - np.sum(lateral * up, axis=-1, keepdims=True) * up
    left = left / np.maximum(np.linalg.norm(left, axis=-1, keepdims=True), 1e-9)
    fwd = np.cross(left, up)
    return np.stack([fwd, left, up], axis=-1)


class TargetBuilder:
    """Builds :class:`Targets` for one (human skeleton, robot) pair.

    Args:
        robot: the bundle (its frames ``waist``, ``torso``, ``head``, ``*_shoulder``,
            ``*_elbow``, ``*_wrist``, ``*_hand`` are used where present).
        human: the human skeleton with roles.
        scale: overrides per segment key (``spine``, ``neck``, ``shoulder``,
            ``upper_arm``, ``forearm``) or ``all`` (multiplies every scale).
        heading: which pelvis yaw to remove (:class:`HeadingTracker`): ``per_frame``
            (default), ``low_pass``, ``first_frame`` or ``keep``.
        heading_tau: the ``low_pass`` time constant (s).
        head_target: ``limb`` (default): the head at ``waist + s * (h_head - h_pelvis)``, the
            whole pelvis-to-head vector at the robot's waist-to-head length, as the limb-relative
            error measures it; ``chain``: the spine and neck directions at the robot's segment
            lengths (a forward-bent neck then hardly moves the robot's head).
        up, forward: the human files' axes (default: those of the skeleton's
            profile, else Y up and Z forward).
    """

    def __init__(self, robot: RobotBundle, human, scale: Mapping[str, float] | None = None,
                 heading: str = "per_frame", up: str | None = None, forward: str | None = None,
                 heading_tau: float = 1.0, head_target: str = "limb"):
        missing = [r for r in REQUIRED_ROLES if not human.has_role(r)]
        if missing:
            raise ProfileError(
                f"human skeleton (profile {human.profile or 'none'}) lacks roles needed for retargeting: {', '.join(missing)}"
            )
        HeadingTracker(heading, heading_tau)  # validates both
        self.robot = robot
        self.human = human
        self.heading, self.heading_tau = heading, float(heading_tau)
        if head_target not in ("limb", "chain"):
            raise ConfigError(f"head_target must be limb or chain, got {head_target!r}")
        self.head_target = head_target
        if up is None or forward is None:
            from retargetkit.humans.profiles import skeleton_axes

            prof_up, prof_forward = skeleton_axes(human)
            up, forward = up or prof_up, forward or prof_forward
        self.axes = human_to_robot_axes(up, forward)
        self.to_m = human.scale_to_m
        kin = robot.kinematics
        q_t = robot.q_from_mapping(robot.intermediate.tpose)
        self.rest = {k: v for k, v in kin.frame_positions(q_t).items()}
        chain = {f: v[0] for f, v in list(SEGMENTS.items()) + list(HANDS.items())}
        reachable = {"waist"} if "waist" in robot.frames else set()
        for f, parent in chain.items():  # parents come first: a frame whose chain is broken gets no target
            if f in robot.frames and parent in reachable:
                reachable.add(f)
        self.frames = tuple(f for f in chain if f in reachable)
        if "waist" not in self.rest or "torso" not in self.rest:
            raise ConfigError(f"robot {robot.name!r} needs frames 'waist' and 'torso' for IK targets")
        # torso body rotation at the T-pose relative to the canonical (forward, left, up) basis
        kin.set_q(q_t)
        torso_body = kin.body_id(robot.frames["torso"].body)
        self.torso_rest_rot = kin.data.xmat[torso_body].reshape(3, 3).copy()
        self.scales = self._scales(scale or {})
        self.hands = HandRotations(self, robot, human)

    def heading_tracker(self) -> HeadingTracker:
        """A fresh :class:`HeadingTracker` with this builder's settings."""
        return HeadingTracker(self.heading, self.heading_tau)

    def _human_length(self, a: str, b: str) -> float:
        return self.human.chain_length(self.human.role_index(a), self.human.role_index(b)) * self.to_m

    def _scales(self, overrides: Mapping[str, float]) -> dict[str, float]:
        for k in overrides:
            if k not in SCALE_KEYS + ("all",):
                raise ConfigError(f"unknown scale key {k!r} (allowed: {', '.join(SCALE_KEYS + ('all',))})")
        out: dict[str, float] = {}
        for frame, (parent, ha, hb, key) in SEGMENTS.items():
            if key in out or frame not in self.rest or parent not in self.rest:
                continue
            robot_len = float(np.linalg.norm(self.rest[frame] - self.rest[parent]))
            human_len = self._human_length(ha, hb)
            out[key] = robot_len / max(human_len, 1e-6)
        self._default_scales = dict(out)
        for k, v in overrides.items():
            if k != "all":
                out[k] = float(v)
        if "all" in overrides:
            out = {k: v * float(overrides["all"]) for k, v in out.items()}
        return out

    def _multiplier(self, key: str) -> float:
        """Override of a trunk/shoulder segment relative to the robot's own length (1 by default)."""
        return self.scales[key] / max(self._default_scales[key], 1e-9)

    def pelvis_yaw(self, pos: np.ndarray) -> np.ndarray:
        """``(T,)`` heading of the human (robot axes), from the hips (else the shoulders)."""
        hj = self.human
        if hj.has_role("left_upper_leg") and hj.has_role("right_upper_leg"):
            lateral = pos[:, hj.role_index("left_upper_leg")] - pos[:, hj.role_index("right_upper_leg")]
        else:
            lateral = pos[:, hj.role_index("left_upper_arm")] - pos[:, hj.role_index("right_upper_arm")]
        yaw = np.arctan2(-lateral[:, 0], lateral[:, 1])  # lateral points +y when facing +x
        good = np.isfinite(yaw)
        if good.any() and not good.all():  # a bad frame must not spoil every later one
            yaw = np.interp(np.arange(len(yaw)), np.flatnonzero(good), yaw[good])
        return yaw

    def human_world(self, motion: Motion, heading: HeadingTracker | None = None) -> np.ndarray:
        """Human joint positions ``(T, J, 3)`` in robot axes and metres, heading removed.

        ``heading``: the tracker to use (a stream passes its own); default a fresh one.
        """
        return self._human_world(motion.positions(), motion.fps, heading)[0]

    def _human_world(self, bvh_pos: np.ndarray, fps: float,
                     heading: HeadingTracker | None) -> tuple[np.ndarray, np.ndarray]:
        """(positions as :meth:`human_world`, the yaw removed per frame) from BVH-axes positions."""
        pos = bvh_pos @ self.axes.T * self.to_m
        yaw = (heading or self.heading_tracker())(self.pelvis_yaw(pos), fps)
        rel = pos - pos[:, self.human.role_index("pelvis")][:, None, :]
        return np.einsum("tij,tkj->tki", _yaw_matrices(yaw), rel), yaw

    def build(self, motion: Motion, heading: HeadingTracker | None = None) -> Targets:
        """Targets for every frame of ``motion`` (``heading``: see :meth:`human_world`)."""
        bvh_pos, quat = motion.world()  # one FK for positions and hand rotations
        h, yaw = self._human_world(bvh_pos, motion.fps, heading)
        hj = self.human
        role = lambda r: h[:, hj.role_index(r)]
        T = motion.n_frames
        out: dict[str, np.ndarray] = {"waist": np.broadcast_to(self.rest["waist"], (T, 3)).copy()}
        lateral = role("left_upper_arm") - role("right_upper_arm")
        up = role("chest") - role("pelvis")
        basis = _frame_basis(lateral, up)  # the human torso's (fwd, left, up) columns
        for frame, (parent, ha, hb, key) in SEGMENTS.items():
            if frame not in self.rest:
                continue
            rest_vec = self.rest[frame] - self.rest[parent]
            if frame == "head" and self.head_target == "limb" and "waist" in self.rest:
                # the whole pelvis-to-head vector at the robot's waist-to-head length (limb-relative)
                s_head = float(np.linalg.norm(self.rest["head"] - self.rest["waist"])) / max(
                    self._human_length("pelvis", "head"), 1e-6)
                out[frame] = out["waist"] + s_head * (role("head") - role("pelvis"))
            elif key in ("spine", "neck"):
                d = role(hb) - role(ha)
                d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
                out[frame] = out[parent] + self._multiplier(key) * np.linalg.norm(rest_vec) * d
            elif key == "shoulder":
                out[frame] = out[parent] + self._multiplier(key) * np.einsum("tij,j->ti", basis, rest_vec)
            else:
                out[frame] = out[parent] + self.scales[key] * (role(hb) - role(ha))
        hand_rot = self.hands.build(quat, yaw)
        for frame, (parent, ha, hb) in HANDS.items():
            if frame not in self.rest or parent not in out:
                continue
            if frame in hand_rot:  # the robot's palm offset, turned as the human hand turns
                out[frame] = out[parent] + np.einsum("tij,j->ti", hand_rot[frame], self.hands.palm[frame])
                continue
            palm = float(np.linalg.norm(self.rest[frame] - self.rest[parent]))
            d = role(hb) - role(ha)
            d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
            out[frame] = out[parent] + palm * d
        # torso orientation from the human's shoulder line and spine
        torso_rot = basis @ self.torso_rest_rot  # rest basis of the robot is the identity
        frames = tuple(f for f in self.frames if f in out)
        positions = np.stack([out[f] for f in frames], axis=1)
        bases = {f: b for f, b in ARM_BASES.items() if f in frames and b in frames}
        info = {"heading": self.heading, "hand_rotations": self.hands.status}
        return Targets(frames, positions, torso_rot, dict(self.scales), motion.fps, info, hand_rot, bases, yaw)


class HandRotations:
    """Target world rotations of the robot's hand bodies from the human hand bones.

    The human hand's rotation away from its T-pose (the profile's ``tpose``; joints
    it does not list rest in it) turns the robot hand body from *its* T-pose
    (``intermediate.tpose``), in robot axes with the heading removed. Only where
    the human T-pose is one (spine up, both arms sideways within 25 degrees);
    otherwise :attr:`status` says why and :meth:`build` gives nothing.
    """

    def __init__(self, builder: TargetBuilder, robot: RobotBundle, human, tol_deg: float = 25.0):
        from retargetkit.humans.adapter import tpose_rotations

        self.axes = builder.axes
        self.human = human
        self.rest: dict[str, np.ndarray] = {}
        #: hand frame -> wrist-to-palm vector in the hand body's T-pose axes, rotated into the world
        self.palm: dict[str, np.ndarray] = {}
        tq = tpose_rotations(human)
        self.status = self._tpose_problem(tq, tol_deg)
        if self.status != "ok":
            return
        self.tpose_inv = {}
        kin = robot.kinematics
        kin.set_q(robot.q_from_mapping(robot.intermediate.tpose))
        for frame, (parent, _, hand_role) in HANDS.items():
            if frame not in robot.frames or not human.has_role(hand_role):
                continue
            b = kin.body_id(robot.frames[frame].body)
            self.rest[frame] = kin.data.xmat[b].reshape(3, 3).copy()
            if frame in builder.rest and parent in builder.rest:
                # target = wrist + R_body(t) @ R_body_rest^T @ (palm - wrist at the T-pose)
                self.palm[frame] = self.rest[frame].T @ (builder.rest[frame] - builder.rest[parent])
            self.tpose_inv[frame] = rot.to_matrix(tq[human.role_index(hand_role)]).T

    def _tpose_problem(self, tq: np.ndarray, tol_deg: float) -> str:
        """"ok", or why the profile's T-pose cannot anchor hand orientations."""
        from retargetkit.kinematics.fk import forward_kinematics

        hj = self.human
        local = tq.copy()
        for j, p in enumerate(hj.parents):  # world T-pose rotations -> local ones
            if p >= 0:
                local[j] = rot.multiply(rot.conjugate(tq[p]), tq[j])
        pos, _ = forward_kinematics(hj.parents, hj.offsets[None].copy(), local[None])
        p = pos[0] @ self.axes.T
        unit = lambda v: v / max(float(np.linalg.norm(v)), 1e-9)
        checks = {"spine not upright": ("pelvis", "chest", np.array([0, 0, 1.0])),
                  "left arm not sideways": ("left_upper_arm", "left_forearm", np.array([0, 1.0, 0])),
                  "right arm not sideways": ("right_upper_arm", "right_forearm", np.array([0, -1.0, 0]))}
        bad = [name for name, (a, b, want) in checks.items()
               if float(unit(p[hj.role_index(b)] - p[hj.role_index(a)]) @ want) < np.cos(np.radians(tol_deg))]
        if bad:
            return (f"the T-pose of profile {hj.profile or '(none)'} is not one ({', '.join(bad)}); "
                    "give the profile a 'tpose' table")
        return "ok"

    def build(self, quat: np.ndarray, yaw: np.ndarray) -> dict[str, np.ndarray]:
        """Hand frame -> ``(T, 3, 3)`` target rotations from the motion's world rotations ``quat``
        (``(T, J, 4)``, :meth:`Motion.world`) and the heading removed per frame ``yaw``."""
        if not self.rest:
            return {}
        rz = _yaw_matrices(yaw)
        A = self.axes
        out = {}
        for frame, rest in self.rest.items():
            r = rot.to_matrix(quat[:, self.human.role_index(HANDS[frame][2])])
            out[frame] = rz @ A @ r @ self.tpose_inv[frame] @ A.T @ rest
        return out


__all__ = ["TargetBuilder", "Targets", "HeadingTracker", "HandRotations", "human_to_robot_axes", "REQUIRED_ROLES",
           "SCALE_KEYS", "ARM_BASES", "HEADINGS", "rot"]
