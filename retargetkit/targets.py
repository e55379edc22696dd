"""Human-to-robot scaling: where each robot frame should be, from a human motion.

The human motion is turned into robot-world targets (metres, robot axes) by
chaining per-limb scaled bone vectors from the robot's waist::

    chest    = waist    + L_spine * unit(h_chest - h_pelvis)
    head     = chest    + L_neck  * unit(h_head  - h_chest)
    shoulder = chest    + R_torso @ (robot shoulder offset from the chest)
    elbow    = shoulder + s_upper    * (h_elbow    - h_shoulder)
    wrist    = elbow    + s_forearm  * (h_wrist    - h_elbow)
    hand     = wrist    + palm_length * unit(h_wrist - h_elbow)

The trunk takes its directions from the human and its lengths ``L`` from the
robot (at its T-pose), and the shoulders sit where the robot's own shoulders
are, turned by the human's torso orientation ``R_torso`` (from the shoulder
line and the spine): human chest joints sit at different heights relative
to the shoulders in different mocap skeletons, and copying that offset would
put every arm target above or below the robot's shoulders. Arm segments are
scaled by ``s`` = robot segment length over the human one (sum of bone
lengths along the chain). Every scale can be overridden (for trunk and
shoulders the override multiplies the robot length). The human's heading
(pelvis yaw) is removed, because the robot's base does not turn, and the
human's root translation is dropped (targets are root-relative).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from . import rotations as rot
from .errors import ConfigError, ProfileError
from .motion import Motion
from .robot import RobotBundle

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
SCALE_KEYS = ("spine", "neck", "shoulder", "upper_arm", "forearm")
#: Human roles the target builder reads.
REQUIRED_ROLES = ("pelvis", "chest", "head", "left_upper_arm", "left_forearm", "left_hand",
                  "right_upper_arm", "right_forearm", "right_hand")

_AXIS = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}


def axis_vector(name: str) -> np.ndarray:
    sign = -1.0 if name.startswith("-") else 1.0
    return sign * _AXIS[name.lstrip("-+").upper()]


def human_to_robot_axes(up: str = "Y", forward: str = "Z") -> np.ndarray:
    """3x3 matrix taking human (BVH) coordinates to robot ones (x forward, y left, z up)."""
    u, f = axis_vector(up), axis_vector(forward)
    if abs(float(u @ f)) > 1e-9:
        raise ConfigError(f"up {up!r} and forward {forward!r} must be different axes")
    left = np.cross(u, f)
    return np.stack([f, left, u])


@dataclass
class Targets:
    """Robot-world targets for named robot frames over time.

    Attributes:
        frames: robot frame names (keys of ``bundle.frames``).
        positions: ``(T, K, 3)`` metres.
        torso_rotation: ``(T, 3, 3)`` target world rotation of the ``torso`` frame's body, or None.
        scales: the segment scales used.
    """

    frames: tuple[str, ...]
    positions: np.ndarray
    torso_rotation: np.ndarray | None
    scales: dict[str, float]
    fps: float
    info: dict = field(default_factory=dict)

    def position(self, frame: str) -> np.ndarray:
        return self.positions[:, self.frames.index(frame)]

    def __len__(self) -> int:
        return self.positions.shape[0]


def _frame_basis(lateral: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Rotation (columns forward, left, up) from a left-pointing and an up-pointing vector."""
    up = up / np.maximum(np.linalg.norm(up, axis=-1, keepdims=True), 1e-9)
    left = lateral - np.sum(lateral * up, axis=-1, keepdims=True) * up
    left = left / np.maximum(np.linalg.norm(left, axis=-1, keepdims=True), 1e-9)
    fwd = np.cross(left, up)
    return np.stack([fwd, left, up], axis=-1)


def _profile_axes(human) -> tuple[str, str]:
    """Up and forward axes of the human skeleton (set by its profile), else of its installed
    profile by name, else the BVH convention (Y, Z)."""
    if human.up is not None and human.forward is not None:
        return human.up, human.forward
    try:
        from .profiles import get_profile

        prof = get_profile(human.profile)
        return prof.up, prof.forward
    except Exception:  # no such profile installed: BVH convention
        return "Y", "Z"


class TargetBuilder:
    """Builds :class:`Targets` for one (human skeleton, robot) pair.

    Args:
        robot: the bundle (its frames ``waist``, ``torso``, ``head``, ``*_shoulder``,
            ``*_elbow``, ``*_wrist``, ``*_hand`` are used where present).
        human: the human skeleton with roles.
        scale: overrides per segment key (``spine``, ``neck``, ``shoulder``,
            ``upper_arm``, ``forearm``) or ``all`` (multiplies every scale).
        heading: ``per_frame`` (remove the pelvis yaw of every frame),
            ``first_frame`` (remove the first frame's only) or ``keep``.
        up, forward: the human files' axes (default: those of the skeleton's
            profile, else Y up and Z forward).
    """

    def __init__(self, robot: RobotBundle, human, scale: Mapping[str, float] | None = None,
                 heading: str = "per_frame", up: str | None = None, forward: str | None = None):
        missing = [r for r in REQUIRED_ROLES if not human.has_role(r)]
        if missing:
            raise ProfileError(
                f"human skeleton (profile {human.profile or 'none'}) lacks roles needed for retargeting: {', '.join(missing)}"
            )
        if heading not in ("per_frame", "first_frame", "keep"):
            raise ConfigError(f"heading must be per_frame, first_frame or keep, got {heading!r}")
        self.robot = robot
        self.human = human
        self.heading = heading
        if up is None or forward is None:
            prof_up, prof_forward = _profile_axes(human)
            up, forward = up or prof_up, forward or prof_forward
        self.axes = human_to_robot_axes(up, forward)
        self.to_m = human.scale_to_m
        kin = robot.kinematics
        q_t = robot.q_from_mapping(robot.intermediate.tpose)
        self.rest = {k: v for k, v in kin.frame_positions(q_t).items()}
        self.frames = tuple(f for f in list(SEGMENTS) + list(HANDS) if f in robot.frames)
        if "waist" not in self.rest or "torso" not in self.rest:
            raise ConfigError(f"robot {robot.name!r} needs frames 'waist' and 'torso' for IK targets")
        # torso body rotation at the T-pose relative to the canonical (forward, left, up) basis
        kin.set_q(q_t)
        torso_body = kin.body_id(robot.frames["torso"].body)
        self.torso_rest_rot = kin.data.xmat[torso_body].reshape(3, 3).copy()
        self.scales = self._scales(scale or {})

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

    def human_world(self, motion: Motion) -> np.ndarray:
        """Human joint positions ``(T, J, 3)`` in robot axes and metres, heading removed."""
        pos = motion.positions() @ self.axes.T * self.to_m
        hj = self.human
        pelvis = pos[:, hj.role_index("pelvis")]
        if hj.has_role("left_upper_leg") and hj.has_role("right_upper_leg"):
            lateral = pos[:, hj.role_index("left_upper_leg")] - pos[:, hj.role_index("right_upper_leg")]
        else:
            lateral = pos[:, hj.role_index("left_upper_arm")] - pos[:, hj.role_index("right_upper_arm")]
        yaw = np.arctan2(-lateral[:, 0], lateral[:, 1])  # lateral points +y when facing +x
        good = np.isfinite(yaw)
        if good.any() and not good.all():  # a bad frame must not spoil every later one
            yaw = np.interp(np.arange(len(yaw)), np.flatnonzero(good), yaw[good])
        yaw = np.unwrap(yaw)
        if self.heading == "first_frame":
            yaw = np.full_like(yaw, yaw[0])
        elif self.heading == "keep":
            yaw = np.zeros_like(yaw)
        c, s = np.cos(-yaw), np.sin(-yaw)
        rz = np.zeros((len(yaw), 3, 3))
        rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1.0
        rel = pos - pelvis[:, None, :]
        return np.einsum("tij,tkj->tki", rz, rel)

    def build(self, motion: Motion) -> Targets:
        """Targets for every frame of ``motion``."""
        h = self.human_world(motion)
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
            if key in ("spine", "neck"):
                d = role(hb) - role(ha)
                d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
                out[frame] = out[parent] + self._multiplier(key) * np.linalg.norm(rest_vec) * d
            elif key == "shoulder":
                out[frame] = out[parent] + self._multiplier(key) * np.einsum("tij,j->ti", basis, rest_vec)
            else:
                out[frame] = out[parent] + self.scales[key] * (role(hb) - role(ha))
        for frame, (parent, ha, hb) in HANDS.items():
            if frame not in self.rest or parent not in out:
                continue
            palm = float(np.linalg.norm(self.rest[frame] - self.rest[parent]))
            d = role(hb) - role(ha)
            d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
            out[frame] = out[parent] + palm * d
        # torso orientation from the human's shoulder line and spine
        torso_rot = basis @ self.torso_rest_rot  # rest basis of the robot is the identity
        frames = tuple(f for f in self.frames if f in out)
        positions = np.stack([out[f] for f in frames], axis=1)
        return Targets(frames, positions, torso_rot, dict(self.scales), motion.fps)


__all__ = ["TargetBuilder", "Targets", "human_to_robot_axes", "REQUIRED_ROLES", "SCALE_KEYS", "rot"]
