"""BVH reader.

Reads any channel layout per joint (0-3 position channels, any order of
rotation channels), End Sites, tabs, CRLF and scientific notation. Every
problem raises :class:`~retargetkit.errors.BVHError` naming the file and line.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retargetkit.errors import BVHError
from retargetkit.formats.bvh.channels import CHANNEL_CANON, POSITION_CHANNELS, ROTATION_CHANNELS, complete_order
from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import Skeleton

log = logging.getLogger("retargetkit.formats.bvh")


@dataclass
class _Joint:
    name: str
    parent: int
    offset: tuple[float, float, float] | None = None
    channels: tuple[str, ...] | None = None
    line: int = 0


def _split_lines(text: str) -> list[str]:
    """Physical lines as an editor numbers them: LF or CRLF ends a line (CR alone
    only in a file without any LF). Other characters that ``str.splitlines``
    treats as breaks (form feed, U+0085, U+2028, ...) do not end a line."""
    text = text.replace("\r\n", "\n")
    sep = "\n" if "\n" in text or "\r" not in text else "\r"
    lines = text.split(sep)
    if lines and lines[-1] == "":
        lines.pop()  # a final line break does not start another line
    return lines


class _Lines:
    """Non-empty lines of a BVH text with their 1-based line numbers."""

    def __init__(self, text: str, path: str):
        self.path = path
        self.items: list[tuple[int, list[str]]] = []
        physical = _split_lines(text)
        for no, raw in enumerate(physical, start=1):
            tokens = raw.split()
            if tokens:
                self.items.append((no, tokens))
        self.pos = 0
        self.last_line = max(1, len(physical))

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
    out: list[str] = []
    for c in names:
        canon = CHANNEL_CANON.get(c.lower())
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
    names: set[str] = set()
    end_sites: dict[str, tuple[float, float, float]] = {}
    line, tokens = lines.next()
    if tokens[0].upper() != "ROOT" or len(tokens) < 2:
        raise lines.error(f"expected 'ROOT <name>', got {' '.join(tokens)!r}", line)

    def open_joint(name: str, parent: int, line: int) -> int:
        if name in names:
            raise lines.error(f"duplicate joint name {name!r}", line)
        names.add(name)
        index = len(joints)
        joint = _Joint(name, parent, line=line)
        joints.append(joint)
        l2, t2 = lines.next()
        if t2 != ["{"]:
            raise lines.error(f"expected '{{' after joint {name!r}, got {' '.join(t2)!r}", l2)
        joint.offset = _parse_offset(lines, name)
        joint.channels = _parse_channels(lines, name)
        return index

    # iterative (an explicit stack of open joints), so deep trees cannot overflow recursion
    stack = [open_joint(" ".join(tokens[1:]), -1, line)]
    while stack:
        current = stack[-1]
        name = joints[current].name
        l3, t3 = lines.next()
        head = t3[0].upper()
        if t3 == ["}"]:
            stack.pop()
        elif head == "JOINT":
            if len(t3) < 2:
                raise lines.error("expected 'JOINT <name>'", l3)
            stack.append(open_joint(" ".join(t3[1:]), current, l3))
        elif head == "END":
            if len(t3) != 2 or t3[1].upper() != "SITE":
                raise lines.error(f"expected 'End Site', got {' '.join(t3)!r}", l3)
            if name in end_sites:
                raise lines.error(f"joint {name!r} has more than one End Site", l3)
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

    if lines.at_end():
        raise lines.error("missing MOTION section", lines.last_line)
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


def _parse_data(rows: list[tuple[int, list[str]]], n_channels: int, lines: _Lines) -> np.ndarray:
    """The ``(frames, channels)`` table of the MOTION section, every value checked."""
    for no, tokens in rows:
        if len(tokens) != n_channels:
            raise lines.error(f"expected {n_channels} values (the CHANNELS total), got {len(tokens)}", no)
    flat = [t for _, tokens in rows for t in tokens]
    try:
        data = np.array(flat, dtype=np.float64)  # numpy parses the strings (fast path)
    except (ValueError, TypeError, OverflowError):
        # find the culprit: raises at the first value that is not a finite number
        data = np.array([_float(t, lines, no, "motion data") for no, tokens in rows for t in tokens])
    data = data.reshape(len(rows), n_channels)
    finite = np.isfinite(data)
    if not finite.all():
        r, c = np.argwhere(~finite)[0]
        no, tokens = rows[int(r)]
        raise lines.error(f"motion data: value {tokens[int(c)]!r} is not finite (NaN or inf)", no)
    return data


def parse_bvh(text: str, path: str | os.PathLike = "<string>") -> Motion:
    """Parse BVH ``text``; ``path`` is only used in error messages.

    Every problem raises :class:`BVHError` naming ``path`` and the line.
    """
    path = str(path)
    if not isinstance(text, str):
        raise BVHError(f"expected text, got {type(text).__name__}", path)
    if text.startswith("\ufeff"):
        text = text[1:]  # byte-order mark
    if "\x00" in text:
        raise BVHError("binary data, not a BVH text file", path, text.count("\n", 0, text.index("\x00")) + 1)
    lines = _Lines(text, path)
    if lines.at_end():
        raise BVHError("file is empty", path, 1)
    joints, end_sites = _parse_hierarchy(lines)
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
    fps = 1.0 / frame_time
    if not math.isfinite(fps):
        raise lines.error(f"Frame Time {value} is too small (the frame rate overflows)", line)

    channels = [j.channels or () for j in joints]
    n_channels = sum(len(c) for c in channels)
    rows = lines.items[lines.pos:]
    if n_channels == 0:
        # nothing is animated: each frame is an empty line
        if rows:
            raise lines.error("expected 0 values (the CHANNELS total), got " f"{len(rows[0][1])}", rows[0][0])
        n_blank = lines.last_line - line
        if n_frames > n_blank:
            raise lines.error(
                f"Frames: declares {n_frames} frames but the file has {n_blank} (empty) lines of data",
                lines.last_line,
            )
        return _build_motion(joints, end_sites, channels, np.zeros((n_frames, 0)), fps, path)
    if len(rows) < n_frames:
        last = rows[-1][0] if rows else line
        raise lines.error(f"Frames: declares {n_frames} frames but the file has {len(rows)} (truncated?)", last)
    if len(rows) > n_frames:  # as assimp and other readers do: the declared count wins
        log.warning("%s:%d: Frames: declares %d frames but the file has %d lines of data; the %d extra are ignored",
                    path, rows[n_frames][0], n_frames, len(rows), len(rows) - n_frames)
        rows = rows[:n_frames]
    data = _parse_data(rows, n_channels, lines)
    return _build_motion(joints, end_sites, channels, data, fps, path)


def _build_motion(joints, end_sites, channels, data, fps, path) -> Motion:
    names = tuple(j.name for j in joints)
    parents = tuple(j.parent for j in joints)
    offsets = np.array([j.offset for j in joints], dtype=np.float64).reshape(len(joints), 3)
    skeleton = Skeleton(names, parents, offsets, units="cm", end_sites=end_sites)
    T, J = data.shape[0], len(joints)
    quats = rot.identity((T, J))
    translations = np.broadcast_to(offsets, (T, J, 3)).copy()
    any_position = False
    # joints grouped by rotation order: one vectorised Euler conversion per order
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    col = 0
    for j, chans in enumerate(channels):
        rot_cols = []
        for k, c in enumerate(chans):
            if c in POSITION_CHANNELS:
                translations[:, j, POSITION_CHANNELS.index(c)] = data[:, col + k]
                any_position = any_position or j > 0
            else:
                rot_cols.append(col + k)
        col += len(chans)
        order = "".join(c[0] for c in chans if c in ROTATION_CHANNELS)
        if order:
            group = by_order.setdefault(order, ([], []))
            group[0].append(j)
            group[1].append(rot_cols)
    for order, (js, cols) in by_order.items():
        angles = np.zeros((T, len(js), 3))
        angles[:, :, : len(order)] = data[:, np.array(cols)]  # missing axes: 0 degrees
        quats[:, js] = rot.from_euler(angles, complete_order(order))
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
    return parse_bvh(text, str(p))
