"""Foot contacts and the ground, from a motion's world foot positions (the whole body's inputs).

A foot is in contact while it is low and slow: each of its points (the foot joint, the toes, the
toe's End Site) is read in metres above the clip's ground, and the foot's speed is the horizontal
speed of its lowest point. Hysteresis keeps a contact from chattering: a foot lands when it is
below ``land_height`` and slower than ``land_speed``, and lifts off only when it rises above
``lift_height`` or moves faster than ``lift_speed``.

The ground is found per clip, from the feet (not a fixed offset): a low percentile of the lowest
foot point over the clip, so that a dropped frame or a toe poking through the floor does not set
it. Offline, :func:`detect_contacts` sees the whole clip; live, :class:`ContactTracker` decides
frame by frame from what it has seen (causal).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from retargetkit.kinematics import rotations as rot_
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import axis_vector

SIDES = ("left", "right")


@dataclass(frozen=True)
class ContactThresholds:
    """When a foot lands and lifts off (metres, metres per second)."""

    land_height: float = 0.04
    lift_height: float = 0.06
    land_speed: float = 0.25
    lift_speed: float = 0.45
    ground_percentile: float = 5.0

    def __post_init__(self) -> None:
        if not (0 <= self.land_height <= self.lift_height and 0 <= self.land_speed <= self.lift_speed):
            raise ValueError("contact thresholds: need 0 <= land_height <= lift_height and 0 <= land_speed <= lift_speed")


@dataclass
class FootContacts:
    """Per-foot contact flags ``(T,)`` of a clip and the ground they were read against."""

    contact: dict[str, np.ndarray]
    ground: float                      #: metres along the up axis, in the motion's world
    height: dict[str, np.ndarray] = field(default_factory=dict)  #: lowest foot point above the ground (m)
    speed: dict[str, np.ndarray] = field(default_factory=dict)   #: its horizontal speed (m/s)


def split_up(points: np.ndarray, up: str | None) -> tuple[np.ndarray, np.ndarray]:
    """``points (..., 3)`` as heights ``(...)`` along ``up`` (None: Y) and horizontal parts ``(..., 3)``."""
    u = axis_vector(up or "Y")
    height = points @ u
    return height, points - height[..., None] * u


def foot_points(motion: Motion) -> dict[str, np.ndarray]:
    """World positions ``(T, K, 3)`` in metres of each foot's points: the ``<side>_foot`` joint, its
    ``<side>_toes`` where the profile has one, and the toe's End Site where the file has one."""
    sk = motion.skeleton
    pos, rot = motion.world()
    scale = sk.scale_to_m
    out = {}
    for side in SIDES:
        if not sk.has_role(f"{side}_foot"):
            raise ValueError(f"the skeleton has no {side}_foot role: no foot contacts")
        idx = [sk.role_index(f"{side}_foot")]
        if sk.has_role(f"{side}_toes"):
            idx.append(sk.role_index(f"{side}_toes"))
        points = [pos[:, i] for i in idx]
        tip = sk.names[idx[-1]]
        if tip in sk.end_sites:  # the toe's tip: on the floor when the foot is flat
            offset = np.broadcast_to(np.asarray(sk.end_sites[tip], dtype=np.float64), pos[:, 0].shape)
            points.append(pos[:, idx[-1]] + rot_.rotate(rot[:, idx[-1]], offset))
        out[side] = np.stack(points, axis=1) * scale
    return out


def heights_and_speeds(points: np.ndarray, fps: float, up: str | None) -> tuple[np.ndarray, np.ndarray]:
    """The lowest point's height ``(T,)`` along ``up`` and its horizontal speed ``(T,)`` (m/s); each
    point's speed is taken along its own path (which point is lowest changes as the foot rolls)."""
    h, horizontal = split_up(points, up)
    low = np.argmin(h, axis=1)
    rows = np.arange(len(points))
    if len(points) < 2:
        return h[rows, low], np.zeros(len(points))
    speed = np.linalg.norm(np.gradient(horizontal, 1.0 / fps, axis=0), axis=-1)  # (T, K)
    return h[rows, low], speed[rows, low]


def ground_height(lowest: dict[str, np.ndarray], percentile: float = 5.0) -> float:
    """The clip's ground along the up axis: a low percentile of the lowest foot point per frame."""
    both = np.minimum(*lowest.values()) if len(lowest) == 2 else next(iter(lowest.values()))
    return float(np.percentile(both, percentile))


class ContactTracker:
    """One foot's contact state, frame by frame (causal, with hysteresis)."""

    def __init__(self, thresholds: ContactThresholds = ContactThresholds()):
        self.t = thresholds
        self.in_contact = False

    def update(self, height: float, speed: float) -> bool:
        """The contact state after a frame whose lowest foot point is ``height`` m above the ground
        and moves at ``speed`` m/s horizontally."""
        if self.in_contact:
            self.in_contact = not (height > self.t.lift_height or speed > self.t.lift_speed)
        else:
            self.in_contact = height < self.t.land_height and speed < self.t.land_speed
        return self.in_contact


def detect_contacts(motion: Motion, thresholds: ContactThresholds = ContactThresholds(),
                    points: dict[str, np.ndarray] | None = None) -> FootContacts:
    """Both feet's contacts over a whole clip, against the clip's own ground (``points``: its
    :func:`foot_points`, when the caller has them)."""
    points = foot_points(motion) if points is None else points
    hs = {side: heights_and_speeds(p, motion.fps, motion.skeleton.up) for side, p in points.items()}
    ground = ground_height({side: h for side, (h, _) in hs.items()}, thresholds.ground_percentile)
    contact, height, speed = {}, {}, {}
    for side, (h, v) in hs.items():
        tracker = ContactTracker(thresholds)
        height[side], speed[side] = h - ground, v
        contact[side] = np.array([tracker.update(a, b) for a, b in zip(height[side], v)], dtype=bool)
    return FootContacts(contact, ground, height, speed)
