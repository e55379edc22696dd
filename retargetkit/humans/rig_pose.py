"""Units and axes of a rig nobody wrote a profile for, from its pose.

:func:`detect_axes_and_units` takes the up axis from the animation (the
median pelvis-to-head direction over the frames: some files rest Y-up and
are animated Z-up), the facing from the shoulders or hips at the first
frame, and the units from the rest-pose height: the unit among m, cm, mm,
inches and CMU units that makes the performer closest to 1.7 m tall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from retargetkit.kinematics.skeleton import UNIT_SCALE, Skeleton


def sample_positions(motion, n: int = 100) -> np.ndarray | None:
    """About ``n`` frames' world positions ``(T, J, 3)`` spread over ``motion`` (None when it has no frames),
    enough for :func:`detect_axes_and_units`."""
    return motion.positions()[::max(1, motion.n_frames // n)] if motion.n_frames else None


def rest_positions(skeleton: Skeleton) -> np.ndarray:
    """``(J, 3)`` joint positions of the rest pose (offsets summed down the tree), in the file's units."""
    pos = np.zeros((skeleton.n_joints, 3))
    for j, p in enumerate(skeleton.parents):
        pos[j] = skeleton.offsets[j] + (pos[p] if p >= 0 else 0.0)
    return pos




_AXIS_NAMES = ("X", "Y", "Z")


def _snap(v: np.ndarray, exclude: int | None = None) -> tuple[str, float]:
    """The signed world axis nearest to direction ``v`` (and the cosine to it)."""
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    if n < 1e-12:
        return "Y", 0.0
    v = v / n
    a = np.abs(v)
    if exclude is not None:
        a[exclude] = -1.0
    k = int(np.argmax(a))
    return ("-" if v[k] < 0 else "") + _AXIS_NAMES[k], float(a[k])


def _axis_index(axis: str) -> int:
    return _AXIS_NAMES.index(axis[-1])


@dataclass
class AxesAndUnits:
    up: str
    forward: str
    units: str
    height_m: float
    height_units: float  # the rest-pose height in the file's units
    notes: list[str] = field(default_factory=list)


#: units tried for a file, and the 1.7 m the performer's height is compared with
UNIT_CANDIDATES = ("m", "cm", "mm", "in", "cmu")
TYPICAL_HEIGHT_M = 1.7


def units_for_height(height: float) -> str:
    """The unit that makes a rest pose ``height`` units tall closest to a 1.7 m person (in log scale)."""
    if not height > 0 or not math.isfinite(height):
        return "cm"
    return min(UNIT_CANDIDATES, key=lambda u: abs(math.log(height * UNIT_SCALE[u] / TYPICAL_HEIGHT_M)))


def detect_axes_and_units(skeleton: Skeleton, roles: dict[str, str], positions: np.ndarray | None = None
                          ) -> AxesAndUnits:
    """Up and forward from the animation (``positions``: ``(T, J, 3)``; else the rest pose), units from the height."""
    sk = skeleton
    rest = rest_positions(sk)
    anim = rest[None] if positions is None or len(positions) == 0 else np.asarray(positions)
    notes: list[str] = []
    idx = {r: sk.index(j) for r, j in roles.items()}
    top = idx.get("head", idx.get("neck", idx.get("chest", idx.get("spine"))))
    pelvis = idx.get("pelvis", 0)
    if top is not None and top != pelvis:
        up_vecs = anim[:, top] - anim[:, pelvis]
    else:  # no upper body: the legs hang down
        feet = [idx[r] for r in ("left_foot", "right_foot", "left_lower_leg", "right_lower_leg") if r in idx]
        up_vecs = anim[:, pelvis][:, None] - anim[:, feet] if feet else None
        up_vecs = None if up_vecs is None else up_vecs.mean(axis=1)
        notes.append("no head: up taken from the legs" if feet else "no head or legs: up assumed Y")
    if up_vecs is None:
        up, cos = "Y", 1.0
    else:
        unit = up_vecs / np.maximum(np.linalg.norm(up_vecs, axis=-1, keepdims=True), 1e-12)
        up, cos = _snap(np.median(unit, axis=0))
    u = _axis_index(up)
    # facing: left-to-right across the shoulders (else the hips) at the first frame, crossed with up
    forward = None
    for a, b in (("left_upper_arm", "right_upper_arm"), ("left_shoulder", "right_shoulder"),
                 ("left_upper_leg", "right_upper_leg")):
        if a in idx and b in idx:
            left = anim[0, idx[a]] - anim[0, idx[b]]
            upv = np.zeros(3)
            upv[u] = -1.0 if up.startswith("-") else 1.0
            f = np.cross(left, upv)
            if np.linalg.norm(f) > 1e-9:
                forward, _ = _snap(f, exclude=u)
                break
    if forward is None:
        forward = "Z" if u != 2 else "Y"
        notes.append(f"no left/right pair: forward assumed {forward}")
    # height of the rest pose along its own up axis (rest poses may be upright in another axis than the animation)
    rest_top = idx.get("head")
    if rest_top is not None and rest_top != pelvis:
        rest_up, _ = _snap(rest[rest_top] - rest[pelvis])
    else:
        rest_up = up
    k = _axis_index(rest_up)
    pts = [rest[:, k]]
    for joint, off in sk.end_sites.items():
        pts.append(np.array([rest[sk.index(joint), k] + off[k]]))
    allk = np.concatenate(pts)
    height_units = float(allk.max() - allk.min())
    has_legs = any(r in idx for r in ("left_foot", "right_foot"))
    if not has_legs and rest_top is not None:
        height_units = abs(float(rest[rest_top, k] - rest[pelvis, k])) / 0.42  # pelvis to head is about 0.42 of stature
        notes.append("no legs: height estimated from the pelvis-to-head length")
    units = units_for_height(height_units)
    return AxesAndUnits(up, forward, units, round(height_units * UNIT_SCALE[units], 3), height_units, notes)


__all__ = ["AxesAndUnits", "TYPICAL_HEIGHT_M", "UNIT_CANDIDATES", "detect_axes_and_units", "rest_positions",
           "sample_positions", "units_for_height"]
