"""BVH writer: a motion as BVH text, in the motion's own channel layout where it can hold the rotations."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from retargetkit.formats.bvh.channels import (DEFAULT_JOINT_CHANNELS, DEFAULT_ROOT_CHANNELS, POSITION_CHANNELS,
                                              ROTATION_CHANNELS, complete_order)
from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.motion import Motion


def _writable_channels(chans: Sequence[str], is_root: bool, rotations: np.ndarray) -> tuple[str, ...]:
    """``chans`` if they can represent ``rotations (T, 4)``, else a layout that can."""
    for c in chans:
        if c not in POSITION_CHANNELS + ROTATION_CHANNELS:
            raise ValueError(f"unknown BVH channel {c!r}")
    order = "".join(c[0] for c in chans if c in ROTATION_CHANNELS)
    if len(order) == 3:
        return tuple(chans)
    # fewer rotation channels (e.g. none): enough if the other angles are zero
    if len(rotations) == 0 or np.allclose(
        rot.to_euler(rotations, complete_order(order))[:, len(order):], 0.0, rtol=0.0, atol=1e-7
    ):
        return tuple(chans)
    pos = [c for c in chans if c in POSITION_CHANNELS]
    return tuple(pos) + DEFAULT_JOINT_CHANNELS if (pos or not is_root) else DEFAULT_ROOT_CHANNELS


def _check_name(name: str) -> None:
    if not name or " ".join(name.split()) != name or name in ("{", "}"):
        raise ValueError(f"joint name {name!r} cannot be written to BVH (empty, or odd whitespace)")


def _format_frame_time(fps: float) -> str:
    ft = 1.0 / fps
    return f"{ft:.8f}" if ft >= 1e-3 else f"{ft:.10g}"


def format_bvh(motion: Motion, channels: Sequence[Sequence[str]] | None = None, precision: int = 6) -> str:
    """BVH text of ``motion``; channel layout from ``channels``, the motion, or a default.

    Position channels are added where the layout has none but the motion
    moves a joint away from its offset, so that what is written reads back
    as the same motion (to ``precision`` decimals).
    """
    sk = motion.skeleton
    for name in sk.names:
        _check_name(name)
    if channels is None:
        channels = motion.channels
    if channels is None:
        channels = [DEFAULT_ROOT_CHANNELS] + [DEFAULT_JOINT_CHANNELS] * (sk.n_joints - 1)
    if len(channels) != sk.n_joints:
        raise ValueError(f"{len(channels)} channel lists for {sk.n_joints} joints")
    channels = [_writable_channels(c, j == 0, motion.rotations[:, j]) for j, c in enumerate(channels)]
    if motion.joint_translations is None and any(
        any(c in POSITION_CHANNELS for c in chans) for chans in channels[1:]
    ):
        channels = [channels[0]] + [tuple(c for c in ch if c in ROTATION_CHANNELS) for ch in channels[1:]]
    trans = motion.local_translations()
    if not (np.all(np.isfinite(trans)) and np.all(np.isfinite(motion.rotations))):
        raise ValueError("cannot write a motion with NaN or infinite values")
    for j, chans in enumerate(channels):
        # a joint whose translation leaves its offset on an axis without a channel
        missing = [a for a, c in enumerate(POSITION_CHANNELS) if c not in chans]
        if missing and motion.n_frames and not np.allclose(
            trans[:, j, missing], sk.offsets[j, missing], rtol=0.0, atol=1e-9
        ):
            channels[j] = POSITION_CHANNELS + tuple(c for c in chans if c in ROTATION_CHANNELS)
    fmt = f"{{:.{precision}f}}"
    out: list[str] = ["HIERARCHY"]
    children = {j: sk.children(j) for j in range(sk.n_joints)}

    # depth-first, with an explicit stack (no recursion limit on deep trees)
    stack: list[tuple[int, int, bool]] = [(0, 0, False)]
    file_order: list[int] = []  # joints in the order the hierarchy lists them
    while stack:
        j, depth, closing = stack.pop()
        ind = "\t" * depth
        if closing:
            if not children[j] or sk.names[j] in sk.end_sites:
                end = sk.end_sites.get(sk.names[j], (0.0, 0.0, 0.0))
                out.append(f"{ind}\tEnd Site")
                out.append(f"{ind}\t{{")
                out.append(f"{ind}\t\tOFFSET " + " ".join(fmt.format(v) for v in end))
                out.append(f"{ind}\t}}")
            out.append(f"{ind}}}")
            continue
        file_order.append(j)
        kind = "ROOT" if j == 0 else "JOINT"
        out.append(f"{ind}{kind} {sk.names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET " + " ".join(fmt.format(v) for v in sk.offsets[j]))
        out.append(f"{ind}\tCHANNELS {len(channels[j])} " + " ".join(channels[j]))
        stack.append((j, depth, True))
        stack.extend((c, depth + 1, False) for c in reversed(children[j]))
    out.append("MOTION")
    out.append(f"Frames: {motion.n_frames}")
    out.append(f"Frame Time: {_format_frame_time(motion.fps)}")
    cols: list[np.ndarray] = []
    # data columns in the hierarchy's order, which is how a reader assigns them
    for j in file_order:
        chans = channels[j]
        order = "".join(c[0] for c in chans if c in ROTATION_CHANNELS)
        euler = rot.to_euler(motion.rotations[:, j], complete_order(order)) if order else None
        k_rot = 0
        for c in chans:
            if c in POSITION_CHANNELS:
                cols.append(trans[:, j, POSITION_CHANNELS.index(c)])
            else:
                cols.append(euler[:, k_rot])
                k_rot += 1
    if cols:
        table = np.stack(cols, axis=1)
        line_fmt = " ".join([fmt] * table.shape[1])
        out.extend(line_fmt.format(*row) for row in table)
    else:
        out.extend("" for _ in range(motion.n_frames))
    return "\n".join(out) + "\n"


def write_bvh(motion: Motion, path: str | os.PathLike, channels: Sequence[Sequence[str]] | None = None) -> None:
    """Write ``motion`` as a BVH file (atomically: a partial file is never left)."""
    p = Path(path)
    text = format_bvh(motion, channels)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".part")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, p)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
