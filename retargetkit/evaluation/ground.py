"""How a motion meets the floor: foot sliding, ground penetration and floating feet.

The thresholds are those of the whole-body retargeting literature and of holosoma-retargeting's
evaluator: a contact foot slides when its horizontal speed is above 1 cm/s, a body part penetrates
when it is more than 1 cm below the floor, a contact foot floats when it is more than 2 cm above it.
Inputs are world positions in metres along any up axis; the floor is a height on that axis.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from retargetkit.retargeting.contacts import split_up

SLIDING_SPEED = 0.01      #: m/s
PENETRATION_DEPTH = 0.01  #: m
FLOATING_HEIGHT = 0.02    #: m


def foot_sliding(foot: np.ndarray, contact: np.ndarray, fps: float, up: str | None = "Z",
                 threshold: float = SLIDING_SPEED) -> dict[str, Any]:
    """``foot (T, 3)`` (a sole's or an ankle's world position) while ``contact (T,)``: the share of
    contact frames whose horizontal speed is above ``threshold``, and the mean speed of those."""
    foot = np.asarray(foot, dtype=np.float64)
    contact = np.asarray(contact, dtype=bool)
    if foot.shape != (len(contact), 3):
        raise ValueError(f"foot positions {foot.shape} do not match {len(contact)} contact flags")
    n = int(contact.sum())
    if n == 0 or len(foot) < 2:
        return {"contact_frames": n, "sliding_share": 0.0, "sliding_speed_mean": 0.0}
    _, horizontal = split_up(foot, up)
    speed = np.linalg.norm(np.gradient(horizontal, 1.0 / fps, axis=0), axis=-1)[contact]
    sliding = speed > threshold
    return {"contact_frames": n, "sliding_share": float(sliding.mean()),
            "sliding_speed_mean": float(speed[sliding].mean()) if sliding.any() else 0.0}


def ground_penetration(lowest: np.ndarray, floor: float = 0.0, depth: float = PENETRATION_DEPTH) -> dict[str, Any]:
    """``lowest (T,)``: the height of the lowest point of any body part per frame. The share of
    frames with a point more than ``depth`` below ``floor`` and the deepest point below it (m, >= 0)."""
    below = floor - np.asarray(lowest, dtype=np.float64)
    return {"penetration_share": float((below > depth).mean()) if len(below) else 0.0,
            "penetration_max_m": float(max(below.max(), 0.0)) if len(below) else 0.0}


def floating(height: np.ndarray, contact: np.ndarray, floor: float = 0.0,
             tolerance: float = FLOATING_HEIGHT) -> dict[str, Any]:
    """``height (T,)`` of a foot's sole while ``contact (T,)``: the share of contact frames with the
    sole more than ``tolerance`` above ``floor``."""
    height = np.asarray(height, dtype=np.float64)
    contact = np.asarray(contact, dtype=bool)
    if not contact.any():
        return {"floating_share": 0.0}
    return {"floating_share": float((height[contact] - floor > tolerance).mean())}
