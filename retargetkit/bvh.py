"""BVH reader and writer.

Reads any channel layout per joint (0-3 position channels, any order of
rotation channels), End Sites, tabs, CRLF and scientific notation. Every
problem raises :class:`~retargetkit.errors.BVHError` naming the file and line.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from . import rotations as rot
from .errors import BVHError
from .motion import Motion
from .skeleton import Skeleton

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
_CHANNEL_CANON = {c.lower(): c for c in POSITION_CHANNELS + ROTATION_CHANNELS}

DEFAULT_ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
DEFAULT_JOINT_CHANNELS = ("Zrotation", "Yrotation", "Xrotation")


@dataclass
class _Joint:
    name: str
    parent: int
    offset: tuple[float, float, float] | None = None
    channels: tuple[str, ...] | None = None
    line: int = 0


class _Lines:
    """Non-empty lines of a BVH text with their 1-based line numbers."""

    def __init__(self, text: str, path: str):
        self.path = path
        self.items: list[tuple[int, list[str]]] = []
        for no, raw in enumerate(text.splitlines(), start=1):
            tokens = raw.split()
            if tokens:
                self.items.append((no, tokens))
        self.pos = 0
        self.last_line = len(text.splitlines())

    def error(self, message: str, line: int | None = None) -> BVHError:
        return BVHError(message, self.path, line)

    def peek(self) -> tuple[int, list[str]]:
        if self.pos >= len(self.items):
            raise self.error("unexpected end of file (truncated?)", self.last_line)
        return self.items[self.pos]

    def next(self) -> tuple[int, list[str]]:
        item = self.peek()
        self.pos += 1
        return item

    def at_end(self) -> bool:
        return self.pos >= len(self.items)


def _float(token: str, lines: _Lines, line: int, what: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise lines.error(f"{what}: expected a number, got {token!r}", line) from None
    if not math.isfinite(value):
        raise lines.error(f"{what}: value {token!r} is not finite", line)
    return value


def _parse_offset(lines: _Lines, owner: str) -> tuple[float, float, float]:
    line, tokens = lines.next()
    if tokens[0].upper() != "OFFSET":
        raise lines.error(f"expected 'OFFSET x y z' in {owner!r}, got {' '.join(tokens)!r}", line)
    if len(tokens) != 4:
        raise lines.error(f"OFFSET of {owner!r} needs 3 numbers, got {len(tokens) - 1}", line)
    x, y, z = (_float(t, lines, line, f"OFFSET of {owner!r}") for t in tokens[1:])
    return (x, y, z)


def _parse_channels(lines: _Lines, owner: str) -> tuple[str, ...]:
    line, tokens = lines.next()
    if tokens[0].upper() != "CHANNELS":
        raise lines.error(f"expected 'CHANNELS n ...' in {owner!r}, got {' '.join(tokens)!r}", line)
    if len(tokens) < 2:
        raise lines.error(f"CHANNELS of {owner!r} needs a count", line)
    try:
        n = int(tokens[1])
    except ValueError:
        raise lines.error(f"CHANNELS of {owner!r}: count must be an integer, got {tokens[1]!r}", line) from None
    names = tokens[2:]
    if n < 0 or n != len(names):
        raise lines.error(f"CHANNELS of {owner!r} declares {n} channels but lists {len(names)}", line)
    out = []
    for c in names:
        canon = _CHANNEL_CANON.get(c.lower())
        if canon is None:
            raise lines.error(
                f"unknown channel {c!r} in {owner!r} (expected X/Y/Z position or rotation)", line
            )
        if canon in out:
            raise lines.error(f"channel {c!r} repeated in {owner!r}", line)
        out.append(canon)
    return tuple(out)


def _parse_hierarchy(lines: _Lines) -> tuple[list[_Joint], dict[str, tuple[float, float, float]]]:
    line, tokens = lines.next()
    if tokens[0].upper() != "HIERARCHY":
        raise lines.error(f"expected 'HIERARCHY' at the start, got {tokens[0]!r}", line)
    joints: list[_Joint] = []
    end_sites: dict[str, tuple[float, float, float]] = {}
    line, tokens = lines.next()
    if tokens[0].upper() != "ROOT" or len(tokens) < 2:
        raise lines.error("expected 'ROOT <name>'", line)

    def parse_joint(name: str, parent: int, line: int) -> None:
        if any(j.name == name for j in joints):
            raise lines.error(f"duplicate joint name {name!r}", line)
        index = len(joints)
        joint = _Joint(name, parent, line=line)
        joints.append(joint)
        l2, t2 = lines.next()
        if t2 != ["{"]:
            raise lines.error(f"expected '{{' after joint {name!r}", l2)
        joint.offset = _parse_offset(lines, name)
        joint.channels = _parse_channels(lines, name)
        while True:
            l3, t3 = lines.next()
            head = t3[0].upper()
            if t3 == ["}"]:
                return
            if head == "JOINT":
                if len(t3) < 2:
                    raise lines.error("expected 'JOINT <name>'", l3)
                parse_joint(" ".join(t3[1:]), index, l3)
            elif head == "END":
                if len(t3) < 2 or t3[1].upper() != "SITE":
                    raise lines.error(f"expected 'End Site', got {' '.join(t3)!r}", l3)
                l4, t4 = lines.next()
                if t4 != ["{"]:
                    raise lines.error("expected '{' after 'End Site'", l4)
                offset = _parse_offset(lines, f"End Site of {name}")
                l5, t5 = lines.next()
                if t5 != ["}"]:
                    raise lines.error("expected '}' closing 'End Site'", l5)
                end_sites[name] = offset
            else:
                raise lines.error(f"expected JOINT, End Site or '}}' in {name!r}, got {t3[0]!r}", l3)

    parse_joint(" ".join(tokens[1:]), -1, line)
    line, tokens = lines.peek()
    if tokens[0].upper() == "ROOT":
        raise lines.error("files with more than one ROOT are not supported", line)
    return joints, end_sites


def _parse_header_value(lines: _Lines, key: str) -> tuple[int, str]:
    line, tokens = lines.next()
    text = " ".join(tokens)
    if not text.lower().startswith(key.lower()):
        raise lines.error(f"expected '{key} ...', got {text!r}", line)
    value = text[len(key):].strip()
    if not value:
        raise lines.error(f"'{key}' has no value", line)
    return line, value


def parse_bvh(text: str, path: str | os.PathLike = "<string>") -> Motion:
    """Parse BVH ``text``; ``path`` is only used in error messages."""
    path = str(path)
    if not isinstance(text, str):
        raise BVHError("expected text", path)
    lines = _Lines(text, path)
    if lines.at_end():
        raise BVHError("file is empty", path, 1)
    joints, end_sites = _parse_hierarchy(lines)
    if lines.at_end():
        raise lines.error("missing MOTION section", lines.last_line)
    line, tokens = lines.next()
    if tokens[0].upper() != "MOTION":
        raise lines.error(f"expected 'MOTION', got {tokens[0]!r}", line)
    line, value = _parse_header_value(lines, "Frames:")
    try:
        n_frames = int(value)
    except ValueError:
        raise lines.error(f"Frames: expected an integer, got {value!r}", line) from None
    if n_frames < 0:
        raise lines.error(f"Frames: must not be negative, got {n_frames}", line)
    line, value = _parse_header_value(lines, "Frame Time:")
    frame_time = _float(value, lines, line, "Frame Time")
    if frame_time <= 0:
        raise lines.error(f"Frame Time must be positive, got {value}", line)

    channels = [j.channels or () for j in joints]
    n_channels = sum(len(c) for c in channels)
    rows = lines.items[lines.pos:]
    if n_channels == 0 and not rows:
        return _build_motion(joints, end_sites, channels, np.zeros((n_frames, 0)), 1.0 / frame_time, path)
    if len(rows) < n_frames:
        last = rows[-1][0] if rows else line
        raise lines.error(f"Frames: declares {n_frames} frames but the file has {len(rows)} (truncated?)", last)
    if len(rows) > n_frames:
        raise lines.error(f"Frames: declares {n_frames} frames but there are more lines of data", rows[n_frames][0])
    for no, tokens in rows:
        if len(tokens) != n_channels:
            raise lines.error(f"expected {n_channels} values (the CHANNELS total), got {len(tokens)}", no)
    try:
        data = np.array([t for _, tokens in rows for t in tokens], dtype=np.float64).reshape(n_frames, n_channels)
    except ValueError:
        for no, tokens in rows:
            for t in tokens:
                _float(t, lines, no, "motion data")
        raise  # pragma: no cover - the loop above raises first
    if not np.all(np.isfinite(data)):
        bad = int(np.argwhere(~np.isfinite(data))[0][0])
        raise lines.error("motion data: value is not finite (NaN or inf)", rows[bad][0])
    return _build_motion(joints, end_sites, channels, data, 1.0 / frame_time, path)


def _build_motion(joints, end_sites, channels, data, fps, path) -> Motion:
    names = tuple(j.name for j in joints)
    parents = tuple(j.parent for j in joints)
    offsets = np.array([j.offset for j in joints], dtype=np.float64)
    skeleton = Skeleton(names, parents, offsets, units="cm", end_sites=end_sites)
    T, J = data.shape[0], len(joints)
    quats = rot.identity((T, J))
    translations = np.broadcast_to(offsets, (T, J, 3)).copy()
    any_position = False
    col = 0
    for j, chans in enumerate(channels):
        block = data[:, col:col + len(chans)]
        col += len(chans)
        rot_order = "".join(c[0] for c in chans if c in ROTATION_CHANNELS)
        rot_cols = [k for k, c in enumerate(chans) if c in ROTATION_CHANNELS]
        for k, c in enumerate(chans):
            if c in POSITION_CHANNELS:
                translations[:, j, POSITION_CHANNELS.index(c)] = block[:, k]
                if j > 0:
                    any_position = True
        if rot_order:
            q = rot.identity((T,))
            for axis_name, k in zip(rot_order, rot_cols):
                axis = np.zeros(3)
                axis["XYZ".index(axis_name)] = 1.0
                q = rot.multiply(q, rot.from_axis_angle(axis, np.deg2rad(block[:, k])))
            quats[:, j] = q
    return Motion(
        skeleton=skeleton,
        rotations=quats,
        root_translation=translations[:, 0].copy(),
        fps=fps,
        joint_translations=translations if any_position else None,
        channels=tuple(tuple(c) for c in channels),
    )


def read_bvh(path: str | os.PathLike) -> Motion:
    """Read a BVH file into a :class:`Motion` (units as in the file, assumed cm)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise BVHError("file not found", str(p)) from None
    except IsADirectoryError:
        raise BVHError("is a directory, expected a BVH file", str(p)) from None
    except OSError as e:
        raise BVHError(f"cannot read: {e.strerror}", str(p)) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    if "\x00" in text:
        raise BVHError("binary data, not a BVH text file", str(p), 1)
    return parse_bvh(text, str(p))


# -- writing -----------------------------------------------------------------
def _writable_channels(chans: Sequence[str], is_root: bool) -> tuple[str, ...]:
    rot_order = [c for c in chans if c in ROTATION_CHANNELS]
    if len(rot_order) != 3:
        pos = [c for c in chans if c in POSITION_CHANNELS]
        return tuple(pos) + DEFAULT_JOINT_CHANNELS if (pos or not is_root) else DEFAULT_ROOT_CHANNELS
    return tuple(chans)


def format_bvh(motion: Motion, channels: Sequence[Sequence[str]] | None = None, precision: int = 6) -> str:
    """BVH text of ``motion``; channel layout from ``channels``, the motion, or a default."""
    sk = motion.skeleton
    if channels is None:
        channels = motion.channels
    if channels is None:
        channels = [DEFAULT_ROOT_CHANNELS] + [DEFAULT_JOINT_CHANNELS] * (sk.n_joints - 1)
    channels = [_writable_channels(c, j == 0) for j, c in enumerate(channels)]
    if len(channels) != sk.n_joints:
        raise ValueError(f"{len(channels)} channel lists for {sk.n_joints} joints")
    if motion.joint_translations is None and any(
        any(c in POSITION_CHANNELS for c in chans) for chans in channels[1:]
    ):
        channels = [channels[0]] + [tuple(c for c in ch if c in ROTATION_CHANNELS) for ch in channels[1:]]
    if not any(c in POSITION_CHANNELS for c in channels[0]) and not np.allclose(
        motion.root_translation, sk.offsets[0]
    ):
        channels[0] = ("Xposition", "Yposition", "Zposition") + tuple(channels[0])
    fmt = f"{{:.{precision}f}}"
    out: list[str] = ["HIERARCHY"]
    children = {j: sk.children(j) for j in range(sk.n_joints)}

    def write_joint(j: int, depth: int) -> None:
        ind = "\t" * depth
        kind = "ROOT" if j == 0 else "JOINT"
        out.append(f"{ind}{kind} {sk.names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET " + " ".join(fmt.format(v) for v in sk.offsets[j]))
        out.append(f"{ind}\tCHANNELS {len(channels[j])} " + " ".join(channels[j]))
        for c in children[j]:
            write_joint(c, depth + 1)
        if not children[j] or sk.names[j] in sk.end_sites:
            end = sk.end_sites.get(sk.names[j], (0.0, 0.0, 0.0))
            out.append(f"{ind}\tEnd Site")
            out.append(f"{ind}\t{{")
            out.append(f"{ind}\t\tOFFSET " + " ".join(fmt.format(v) for v in end))
            out.append(f"{ind}\t}}")
        out.append(f"{ind}}}")

    write_joint(0, 0)
    out.append("MOTION")
    out.append(f"Frames: {motion.n_frames}")
    out.append(f"Frame Time: {1.0 / motion.fps:.8f}")
    trans = motion.local_translations()
    cols: list[np.ndarray] = []
    for j, chans in enumerate(channels):
        order = "".join(c[0] for c in chans if c in ROTATION_CHANNELS)
        euler = rot.to_euler(motion.rotations[:, j], order) if order else None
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
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".part")
    tmp.write_text(format_bvh(motion, channels))
    os.replace(tmp, p)
