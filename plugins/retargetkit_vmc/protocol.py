"""The VMC protocol subset retargetkit reads: OSC packets -> :class:`VMCFrame`.

VMC (Virtual Motion Capture protocol) is OSC over UDP. The messages used:

* ``/VMC/Ext/Root/Pos`` ``s name, f px py pz, f qx qy qz qw`` (optionally 6 more floats:
  scale and offset, VMC 2.1; ignored): the avatar's root in the world.
* ``/VMC/Ext/Bone/Pos`` ``s name, f px py pz, f qx qy qz qw``: one Unity ``HumanBodyBones`` bone,
  its local position (m) and local rotation relative to its parent bone.
* ``/VMC/Ext/OK`` ``i loaded [, i calibration_state, i calibration_mode [, i tracking_status]]``.
* ``/VMC/Ext/T`` ``f time`` (s, the sender's clock).

Every other address (blend shapes, trackers, cameras, ...) is skipped, and so is every bone
that is not one of :data:`BODY_BONES` (fingers, eyes, jaw, unknown names). Values are in
Unity's axes (left-handed, Y up); :mod:`.convert` turns them right-handed.

Frames: a datagram that is a bundle (nested bundles included) closes a frame: the frame holds
the pose messages of that bundle and of any single messages that came before it. A single
``/VMC/Ext/T`` message outside a bundle closes a frame too. A frame with no pose in it (a
bundle of blend shapes only) is no frame (``None``).

**Guarantee.** :meth:`VMCDecoder.feed` returns a :class:`VMCFrame` or ``None`` for any bytes, or
raises :class:`VMCProtocolError` -- no other exception, in bounded time: a datagram over 65535
bytes or not a multiple of 4, bundles nested deeper than :data:`MAX_DEPTH`, more than :data:`MAX_ELEMENTS` elements,
a recognised message with arguments of the wrong count or type, non-finite or huge numbers
(beyond :data:`MAX_COORD`) and rotations far from unit length are refused, and the decoder's
state is unchanged by a refused datagram. ``tests/test_vmc_fuzz.py`` fuzzes this.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from retargetkit.errors import RetargetkitError

DEFAULT_PORT = 39539  # the VMC protocol's performer -> marionette port
ROOT_ADDRESS = "/VMC/Ext/Root/Pos"
BONE_ADDRESS = "/VMC/Ext/Bone/Pos"
OK_ADDRESS = "/VMC/Ext/OK"
TIME_ADDRESS = "/VMC/Ext/T"
MAX_DATAGRAM = 65535
MAX_DEPTH = 8          # bundles inside bundles
MAX_ELEMENTS = 4096    # messages and bundles in one datagram
MAX_COORD = 1.0e4      # |position| per axis, metres
QUAT_NORM_TOLERANCE = 0.1
BUNDLE_TAG = b"#bundle\0"

#: The Unity HumanBodyBones retargetkit uses (the body without fingers, eyes and jaw), parents first.
BODY_BONES: tuple[str, ...] = (
    "Hips", "Spine", "Chest", "UpperChest", "Neck", "Head",
    "LeftShoulder", "LeftUpperArm", "LeftLowerArm", "LeftHand",
    "RightShoulder", "RightUpperArm", "RightLowerArm", "RightHand",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToes",
    "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToes",
)
#: Each body bone's parent in Unity's humanoid hierarchy (-1: the root, Hips).
BODY_PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 3, 4, 3, 6, 7, 8, 3, 10, 11, 12, 0, 14, 15, 16, 0, 18, 19, 20)
#: Bones Unity's humanoid requires (the others may be absent).
REQUIRED_BONES: tuple[str, ...] = (
    "Hips", "Spine", "Head", "LeftUpperArm", "LeftLowerArm", "LeftHand", "RightUpperArm", "RightLowerArm",
    "RightHand", "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "RightUpperLeg", "RightLowerLeg", "RightFoot",
)
_BODY = frozenset(BODY_BONES)


class VMCProtocolError(RetargetkitError):
    """A datagram is not a well-formed VMC (OSC) packet."""


@dataclass(frozen=True)
class Pose:
    """A position (3,) and a unit quaternion (4,) ``x y z w``, in Unity's axes (as sent)."""

    position: np.ndarray
    rotation: np.ndarray


@dataclass(frozen=True)
class VMCFrame:
    """What one frame carried: the bones updated in it (the others are to be held), the root,
    the sender's time and its ``OK`` state, where present."""

    bones: Mapping[str, Pose]
    root: Pose | None = None
    time: float | None = None
    ok: tuple[int, ...] | None = None
    skipped: int = 0  # messages or bones not used (other addresses, fingers, unknown names)


@dataclass
class _Pending:
    bones: dict[str, Pose] = field(default_factory=dict)
    root: Pose | None = None
    time: float | None = None
    ok: tuple[int, ...] | None = None
    skipped: int = 0

    def has_pose(self) -> bool:
        return bool(self.bones) or self.root is not None

    def frame(self) -> VMCFrame:
        return VMCFrame(dict(self.bones), self.root, self.time, self.ok, self.skipped)


# -- OSC framing ------------------------------------------------------------------
def _scan(data: bytes) -> None:
    """Check the bundle structure (sizes, nesting, element count) without recursion."""
    if not data:
        raise VMCProtocolError("empty datagram")
    if len(data) > MAX_DATAGRAM:
        raise VMCProtocolError(f"datagram of {len(data)} bytes (at most {MAX_DATAGRAM})")
    if len(data) % 4:
        raise VMCProtocolError(f"datagram of {len(data)} bytes (OSC packets are a multiple of 4)")
    if not data.startswith(BUNDLE_TAG):
        if data[:1] != b"/":
            raise VMCProtocolError("not an OSC packet (expected '/' or '#bundle')")
        return
    stack = [(0, len(data), 1)]
    elements = 0
    while stack:
        start, end, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise VMCProtocolError(f"bundles nested deeper than {MAX_DEPTH}")
        if end - start < 16:
            raise VMCProtocolError("truncated bundle header")
        pos = start + 16
        while pos < end:
            if pos + 4 > end:
                raise VMCProtocolError("truncated bundle element size")
            (n,) = struct.unpack_from(">i", data, pos)
            pos += 4
            if n <= 0 or n % 4 or pos + n > end:
                raise VMCProtocolError(f"bundle element size {n} does not fit the bundle")
            elements += 1
            if elements > MAX_ELEMENTS:
                raise VMCProtocolError(f"more than {MAX_ELEMENTS} elements in one datagram")
            if data[pos:pos + 8] == BUNDLE_TAG:
                stack.append((pos, pos + n, depth + 1))
            elif data[pos:pos + 1] != b"/":
                raise VMCProtocolError("bundle element is neither a message nor a bundle")
            pos += n


def osc_messages(data: bytes) -> tuple[bool, list[tuple[str, list[Any]]]]:
    """``(is_bundle, [(address, arguments), ...])`` of a datagram, in the order sent.

    Parsing is python-osc's; raises :class:`VMCProtocolError` only.
    """
    from pythonosc.osc_bundle import OscBundle
    from pythonosc.osc_message import OscMessage

    data = bytes(data)
    _scan(data)
    out: list[tuple[str, list[Any]]] = []
    try:
        if not data.startswith(BUNDLE_TAG):
            m = OscMessage(data)
            return False, [(m.address, list(m.params))]
        todo = [OscBundle(data)]  # depth and size already bounded by _scan
        while todo:
            b = todo.pop()
            nested = []
            for content in b:
                if isinstance(content, OscBundle):
                    nested.append(content)
                else:
                    out.append((content.address, list(content.params)))
            todo.extend(reversed(nested))
    except VMCProtocolError:
        raise
    except Exception as e:  # python-osc's ParseError and whatever else odd bytes make it raise
        raise VMCProtocolError(f"bad OSC packet: {type(e).__name__}: {e}"[:200]) from None
    return True, out


# -- VMC messages -------------------------------------------------------------------
def _number(x: Any, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise VMCProtocolError(f"{what}: expected a number, got {type(x).__name__}")
    v = float(x)
    if not math.isfinite(v):
        raise VMCProtocolError(f"{what}: not finite ({v})")
    return v


def _pose(args: list[Any], address: str) -> tuple[str, Pose]:
    if len(args) not in (8, 14):
        raise VMCProtocolError(f"{address}: expected a name and 7 numbers, got {len(args)} arguments")
    name = args[0]
    if not isinstance(name, str):
        raise VMCProtocolError(f"{address}: expected the bone name first, got {type(name).__name__}")
    vals = args[1:8]
    if not all(type(v) is float for v in vals):  # python-osc gives float for f and d; check the rest one by one
        vals = [_number(v, f"{address} {name[:40]!r}") for v in vals]
    px, py, pz, qx, qy, qz, qw = vals
    if not (abs(px) <= MAX_COORD and abs(py) <= MAX_COORD and abs(pz) <= MAX_COORD):  # NaN fails this too
        raise VMCProtocolError(f"{address} {name[:40]!r}: position beyond {MAX_COORD:g} m or not finite")
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not abs(n - 1.0) <= QUAT_NORM_TOLERANCE:  # inf and NaN fail this too
        raise VMCProtocolError(f"{address} {name[:40]!r}: rotation of norm {n:.3g} is not a unit quaternion")
    return name, Pose(np.array((px, py, pz)), np.array((qx / n, qy / n, qz / n, qw / n)))


def _apply(pending: _Pending, address: str, args: list[Any]) -> None:
    if address == BONE_ADDRESS:
        name, pose = _pose(args, address)
        if name in _BODY:
            pending.bones[name] = pose
        else:
            pending.skipped += 1
    elif address == ROOT_ADDRESS:
        pending.root = _pose(args, address)[1]
    elif address == TIME_ADDRESS:
        if len(args) != 1:
            raise VMCProtocolError(f"{address}: expected 1 number, got {len(args)} arguments")
        t = _number(args[0], address)
        if abs(t) > 1e12:
            raise VMCProtocolError(f"{address}: time {t:g} out of range")
        pending.time = t
    elif address == OK_ADDRESS:
        if len(args) not in (1, 3, 4) or any(isinstance(a, bool) or not isinstance(a, int) for a in args):
            raise VMCProtocolError(f"{address}: expected 1, 3 or 4 integers")
        pending.ok = tuple(int(a) for a in args)
    else:
        pending.skipped += 1


class VMCDecoder:
    """Turns datagrams into frames (see the module docstring for when a frame closes)."""

    def __init__(self) -> None:
        self._pending = _Pending()

    def feed(self, data: bytes) -> VMCFrame | None:
        """The frame ``data`` closes, or None; raises :class:`VMCProtocolError` only."""
        is_bundle, messages = osc_messages(data)
        # a refused datagram leaves the state as it was: work on a copy
        p = _Pending(dict(self._pending.bones), self._pending.root, self._pending.time, self._pending.ok,
                     self._pending.skipped)
        closes = is_bundle
        for address, args in messages:
            _apply(p, address, args)
            if not is_bundle and address == TIME_ADDRESS:
                closes = True
        if not closes:
            self._pending = p
            return None
        self._pending = _Pending()
        return p.frame() if p.has_pose() else None


def decode(data: bytes) -> VMCFrame | None:
    """The frame of one self-contained datagram (a bundle, or a single message closing a frame)."""
    return VMCDecoder().feed(data)


__all__ = ["VMCProtocolError", "VMCDecoder", "VMCFrame", "Pose", "decode", "osc_messages", "BODY_BONES",
           "BODY_PARENTS", "REQUIRED_BONES", "DEFAULT_PORT"]
