"""Sony mocopi UDP stream ("sony motion format"): TLV chunks, decoding and encoding.

Layout (see ``../shared/reference/mocopi-protocol.md``): every item is a chunk
``uint32 LE length | 4 ASCII chars tag | value``; ``length`` counts the value
only. The tags ``head sndf skdf bons bndt fram btrs btdt`` are containers
(their value is a sequence of chunks), all others are leaves. A datagram is
``head``, ``sndf`` and then either ``skdf`` (skeleton definition) or
``fram`` (one frame).

Decoding is tolerant of optional and unknown chunks (an unknown tag is
skipped by its length, wherever it appears) and strict about everything
else: a datagram that is truncated, has trailing bytes, a leaf of the wrong
size, a missing required leaf, duplicate bones, a broken bone tree or
non-finite numbers raises :class:`ProtocolError` -- and no other exception
type, whatever the bytes.

The messages decode into :class:`SkeletonDefinition` and :class:`FrameMessage`;
``encode`` turns them back into bytes (the two captured datagrams re-encode
byte for byte).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import Iterable, NamedTuple, Union

import numpy as np

from retargetkit.errors import RetargetkitError

FORMAT_NAME = "sony motion format"
DEFAULT_PORT = 12351
CONTAINERS = frozenset({"head", "sndf", "skdf", "bons", "bndt", "fram", "btrs", "btdt"})
ROOT_PARENT = 0xFFFF  # pbid of the root bone (-1 as int16)
#: Deepest container nesting a valid datagram has is 4 (skdf/bons/bndt/leaf); allow some slack.
MAX_DEPTH = 8
#: |quaternion| must be within this of 1 (float32 data is normalized to ~1e-7).
QUAT_NORM_TOLERANCE = 0.1

_HDR = struct.Struct("<I4s")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")
_TRAN_FLOATS = 7  # qx qy qz qw px py pz
_TRAN_BYTES = 4 * _TRAN_FLOATS


class ProtocolError(RetargetkitError):
    """A datagram is not a well-formed mocopi message."""


# -- chunk level ------------------------------------------------------------------
class Chunk(NamedTuple):
    """One TLV item: a leaf (``children is None``, bytes in ``value``) or a
    container (``children`` parsed; ``value`` holds its raw bytes too)."""

    tag: str
    value: bytes = b""
    children: "tuple[Chunk, ...] | None" = None

    @property
    def is_container(self) -> bool:
        return self.children is not None


_PRINTABLE = bytes(range(0x20, 0x7F))


def _parse(buf: bytes, start: int, end: int, depth: int, lazy: frozenset[str]) -> tuple[Chunk, ...]:
    if depth > MAX_DEPTH:
        raise ProtocolError(f"chunk at byte {start}: containers nested deeper than {MAX_DEPTH}")
    out = []
    pos = start
    unpack = _HDR.unpack_from
    while pos < end:
        if end - pos < 8:
            raise ProtocolError(f"byte {pos}: {end - pos} trailing byte(s), too short for a chunk header (truncated?)")
        length, raw_tag = unpack(buf, pos)
        if raw_tag.translate(None, _PRINTABLE):
            raise ProtocolError(f"chunk at byte {pos}: tag {raw_tag!r} is not 4 ASCII characters")
        tag = raw_tag.decode("ascii")
        body = pos + 8
        if length > end - body:
            raise ProtocolError(
                f"chunk {tag!r} at byte {pos}: length {length} runs past the end of its container "
                f"({end - body} byte(s) left; truncated?)"
            )
        stop = body + length
        if tag in CONTAINERS:
            kids = () if tag in lazy else _parse(buf, body, stop, depth + 1, lazy)
            out.append(Chunk(tag, buf[body:stop], kids))
        else:
            out.append(Chunk(tag, buf[body:stop], None))
        pos = stop
    return tuple(out)


def parse_chunks(data: bytes | bytearray | memoryview, start: int = 0, end: int | None = None) -> tuple[Chunk, ...]:
    """The chunks in ``data[start:end]``, containers parsed recursively.

    Every byte must belong to a chunk: a header or value that runs past
    ``end`` (truncation) or left-over bytes raise :class:`ProtocolError`.
    """
    buf = data if isinstance(data, bytes) else bytes(data)
    return _parse(buf, start, len(buf) if end is None else end, 0, frozenset())


def encode_chunk(tag: str, value: bytes) -> bytes:
    """One chunk: header and ``value`` (for containers, the children's bytes)."""
    raw = tag.encode("ascii")
    if len(raw) != 4:
        raise ValueError(f"a chunk tag has 4 characters, got {tag!r}")
    return _HDR.pack(len(value), raw) + value


def encode_chunks(chunks: Iterable[Chunk]) -> bytes:
    """Bytes of a chunk tree (inverse of :func:`parse_chunks`)."""
    parts = []
    for c in chunks:
        parts.append(encode_chunk(c.tag, encode_chunks(c.children) if c.children is not None else c.value))
    return b"".join(parts)


# -- messages -----------------------------------------------------------------------
@dataclass(frozen=True)
class Header:
    """The ``head`` container: format name and version."""

    format: str = FORMAT_NAME
    version: int = 1


@dataclass(frozen=True)
class SenderInfo:
    """The ``sndf`` container. ``ipad`` is kept verbatim (its layout is not
    settled; the first 4 bytes look like an IPv4 address), ``port`` is ``rcvp``."""

    ipad: bytes | None = bytes(8)
    port: int | None = DEFAULT_PORT

    @property
    def address(self) -> str | None:
        """``ipad``'s first 4 bytes as a dotted quad (a guess at its meaning)."""
        if self.ipad is None or len(self.ipad) < 4:
            return None
        return ".".join(str(b) for b in self.ipad[:4])

    @staticmethod
    def for_address(ip: str, port: int) -> "SenderInfo":
        parts = [int(p) for p in ip.split(".")]
        return SenderInfo(bytes(parts) + bytes(4), port)


def _transforms_array(transforms: object, n: int, what: str) -> np.ndarray:
    arr = np.asarray(transforms, dtype="<f4")
    if arr.size == 0:
        arr = arr.reshape(0, _TRAN_FLOATS)
    if arr.shape != (n, _TRAN_FLOATS):
        raise ValueError(f"{what}: transforms must be ({n}, 7) [qx qy qz qw px py pz], got {arr.shape}")
    if arr.flags.writeable:  # keep the message immutable without touching the caller's array
        arr = arr.copy()
        arr.setflags(write=False)
    return arr


def _same_array(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.tobytes() == b.tobytes()


class _BoneTable:
    """Accessors of a message's per-bone ``transforms`` (``qx qy qz qw px py pz``)."""

    bone_ids: tuple[int, ...]
    transforms: np.ndarray

    @property
    def n_bones(self) -> int:
        return len(self.bone_ids)

    @property
    def rotations_xyzw(self) -> np.ndarray:
        return self.transforms[:, :4]

    @property
    def positions(self) -> np.ndarray:
        """Local translations ``(N, 3)`` in metres (rest translations for a definition)."""
        return self.transforms[:, 4:]


@dataclass(frozen=True, eq=False)
class SkeletonDefinition(_BoneTable):
    """An ``skdf`` message: the bones and their rest (T-pose) local transforms.

    ``transforms[i]`` is bone ``bone_ids[i]``'s ``tran``: quaternion
    ``qx qy qz qw`` then translation ``px py pz`` in metres, relative to its
    parent (float32, as sent). ``parents[i]`` is the parent's bone id, ``-1``
    for the root.
    """

    bone_ids: tuple[int, ...]
    parents: tuple[int, ...]
    transforms: np.ndarray
    header: Header | None = field(default_factory=Header)
    sender: SenderInfo | None = field(default_factory=SenderInfo)

    def __post_init__(self) -> None:
        ids = tuple(int(i) for i in self.bone_ids)
        parents = tuple(int(p) for p in self.parents)
        if len(parents) != len(ids):
            raise ValueError(f"{len(ids)} bone ids but {len(parents)} parents")
        object.__setattr__(self, "bone_ids", ids)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "transforms", _transforms_array(self.transforms, len(ids), "SkeletonDefinition"))

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, SkeletonDefinition)
            and self.bone_ids == other.bone_ids
            and self.parents == other.parents
            and _same_array(self.transforms, other.transforms)
            and self.header == other.header
            and self.sender == other.sender
        )

    def same_skeleton(self, other: "SkeletonDefinition | None") -> bool:
        """Same bones, parents and rest transforms (header/sender ignored)."""
        return (
            other is not None
            and self.bone_ids == other.bone_ids
            and self.parents == other.parents
            and _same_array(self.transforms, other.transforms)
        )

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, eq=False)
class FrameMessage(_BoneTable):
    """A ``fram`` message: one pose.

    ``fnum`` is the frame counter; ``time`` the raw 32-bit ``time`` leaf (its
    meaning is not settled: uint32 to some receivers, float32 to others;
    ``None`` when absent); ``uttm`` the sender's Unix time in seconds (newer
    apps only). ``transforms[i]`` is bone ``bone_ids[i]``'s local
    ``qx qy qz qw px py pz`` (metres). ``extra`` keeps unknown leaves of
    ``fram`` (e.g. ``tmcd``) so that they re-encode.
    """

    fnum: int
    bone_ids: tuple[int, ...]
    transforms: np.ndarray
    time: int | None = 0
    uttm: float | None = None
    header: Header | None = field(default_factory=Header)
    sender: SenderInfo | None = field(default_factory=SenderInfo)
    extra: tuple[tuple[str, bytes], ...] = ()

    def __post_init__(self) -> None:
        ids = tuple(map(int, self.bone_ids))
        object.__setattr__(self, "bone_ids", ids)
        object.__setattr__(self, "transforms", _transforms_array(self.transforms, len(ids), "FrameMessage"))
        if not 0 <= int(self.fnum) <= 0xFFFFFFFF:
            raise ValueError(f"fnum must fit in uint32, got {self.fnum}")

    def time_as_float32(self) -> float | None:
        """``time`` read as float32 (the other reading of that leaf)."""
        return None if self.time is None else float(np.frombuffer(_U32.pack(self.time), "<f4")[0])

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, FrameMessage)
            and self.fnum == other.fnum
            and self.bone_ids == other.bone_ids
            and _same_array(self.transforms, other.transforms)
            and self.time == other.time
            and (self.uttm == other.uttm or (self.uttm is not None and other.uttm is not None
                                             and math.isnan(self.uttm) and math.isnan(other.uttm)))
            and self.header == other.header
            and self.sender == other.sender
            and self.extra == other.extra
        )

    __hash__ = None  # type: ignore[assignment]


Message = Union[SkeletonDefinition, FrameMessage]


# -- decoding -----------------------------------------------------------------------
def _fields(container: Chunk, where: str, repeated: str | None = None) -> tuple[dict[str, Chunk], list[Chunk]]:
    """Children of ``container`` by tag (each at most once), and the list of
    the ``repeated`` tag's children."""
    single: dict[str, Chunk] = {}
    many: list[Chunk] = []
    for c in container.children or ():
        if c.tag == repeated:
            many.append(c)
        elif c.tag in single:
            raise ProtocolError(f"{where}: duplicate {c.tag!r} chunk")
        else:
            single[c.tag] = c
    return single, many


def _leaf(fields: dict[str, Chunk], tag: str, size: int | None, where: str, required: bool = True) -> bytes | None:
    c = fields.get(tag)
    if c is None:
        if required:
            raise ProtocolError(f"{where}: missing {tag!r}")
        return None
    if c.is_container:  # cannot happen for non-container tags; kept for safety
        raise ProtocolError(f"{where}: {tag!r} must be a leaf")
    if size is not None and len(c.value) != size:
        raise ProtocolError(f"{where}: {tag!r} must be {size} bytes, got {len(c.value)}")
    return c.value


def _container(fields: dict[str, Chunk], tag: str, where: str) -> Chunk:
    c = fields.get(tag)
    if c is None:
        raise ProtocolError(f"{where}: missing {tag!r}")
    return c


def _decode_header(c: Chunk | None) -> Header | None:
    if c is None:
        return None
    f, _ = _fields(c, "head")
    ftyp = _leaf(f, "ftyp", None, "head")
    if ftyp != FORMAT_NAME.encode("ascii"):
        raise ProtocolError(f"head: format {ftyp[:40]!r} is not {FORMAT_NAME!r}")
    vrsn = _leaf(f, "vrsn", 1, "head")
    return Header(FORMAT_NAME, vrsn[0])


def _decode_sender(c: Chunk | None) -> SenderInfo | None:
    if c is None:
        return None
    f, _ = _fields(c, "sndf")
    ipad = _leaf(f, "ipad", None, "sndf", required=False)
    if ipad is not None and len(ipad) > 16:
        raise ProtocolError(f"sndf: 'ipad' must be at most 16 bytes, got {len(ipad)}")
    rcvp = _leaf(f, "rcvp", 2, "sndf", required=False)
    return SenderInfo(ipad, None if rcvp is None else _U16.unpack(rcvp)[0])


def _check_transforms(arr: np.ndarray, ids: Iterable[int], where: str) -> None:
    q = arr[:, :4].astype(np.float64)
    norms = np.sqrt(np.einsum("ij,ij->i", q, q))
    ok = np.abs(norms - 1.0) <= QUAT_NORM_TOLERANCE  # False for NaN
    if ok.all() and np.isfinite(arr[:, 4:]).all():
        return
    finite = np.isfinite(arr).all(axis=1)
    if not finite.all():
        bad = int(np.argmin(finite))
        raise ProtocolError(f"{where}: bone {list(ids)[bad]}: 'tran' holds NaN or infinity")
    bad = int(np.argmin(ok))
    raise ProtocolError(f"{where}: bone {list(ids)[bad]}: rotation is not a unit quaternion (norm {norms[bad]:.3g})")


def _bones(items: list[Chunk], where: str, with_parent: bool) -> tuple[list[int], list[int], np.ndarray]:
    ids: list[int] = []
    parents: list[int] = []
    trans: list[bytes] = []
    for k, b in enumerate(items):
        w = f"{where}[{k}]"
        f, _ = _fields(b, w)
        ids.append(_U16.unpack(_leaf(f, "bnid", 2, w))[0])
        if with_parent:
            p = _U16.unpack(_leaf(f, "pbid", 2, w))[0]
            parents.append(-1 if p == ROOT_PARENT else p)
        trans.append(_leaf(f, "tran", _TRAN_BYTES, w))
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise ProtocolError(f"{where}: duplicate bone id(s) {', '.join(map(str, dup))}")
    arr = np.frombuffer(b"".join(trans), dtype="<f4").reshape(len(ids), _TRAN_FLOATS)
    _check_transforms(arr, ids, where)
    return ids, parents, arr


def _check_tree(ids: list[int], parents: list[int]) -> None:
    known = set(ids)
    roots = [i for i, p in zip(ids, parents) if p == -1]
    if len(roots) != 1:
        raise ProtocolError(f"skdf: expected exactly one root bone (pbid 0xFFFF), got {len(roots)}")
    parent_of = dict(zip(ids, parents))
    for i, p in parent_of.items():
        if p != -1 and p not in known:
            raise ProtocolError(f"skdf: bone {i}: parent {p} is not a bone of this skeleton")
    # every bone must reach the root without a cycle
    depth: dict[int, int] = {roots[0]: 0}
    for i in ids:
        path = []
        j = i
        while j not in depth:
            path.append(j)
            j = parent_of[j]
            if len(path) > len(ids):
                raise ProtocolError(f"skdf: bone {i}: parent links form a cycle")
        d = depth[j]
        for n in reversed(path):
            d += 1
            depth[n] = d


def _top(data: bytes, lazy: frozenset[str] = frozenset()) -> tuple[dict[str, Chunk], Header | None, SenderInfo | None]:
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"expected bytes, got {type(data).__name__}")
    buf = data if isinstance(data, bytes) else bytes(data)
    if len(buf) == 0:
        raise ProtocolError("empty datagram")
    top, _ = _fields(Chunk("", b"", _parse(buf, 0, len(buf), 0, lazy)), "datagram")
    return top, _decode_header(top.get("head")), _decode_sender(top.get("sndf"))


# A ``btdt`` exactly as every known sender writes it: 54 bytes = header (8),
# bnid leaf (8 + 2), tran leaf (8 + 28). Bytes 16:18 hold the id, 26:54 the floats.
_BTDT_SIZE = 54
_BTDT_HEAD_A = np.frombuffer(_HDR.pack(46, b"btdt") + _HDR.pack(2, b"bnid"), np.uint8)
_BTDT_HEAD_B = np.frombuffer(_HDR.pack(28, b"tran"), np.uint8)


def _fast_btrs(raw: bytes) -> tuple[list[int], np.ndarray] | None:
    """Bone ids and transforms of a ``btrs`` value in the standard layout, or
    None (then the general parser decides)."""
    n, rest = divmod(len(raw), _BTDT_SIZE)
    if rest or n == 0:
        return None
    u = np.frombuffer(raw, np.uint8).reshape(n, _BTDT_SIZE)
    if not ((u[:, :16] == _BTDT_HEAD_A).all() and (u[:, 18:26] == _BTDT_HEAD_B).all()):
        return None
    ids = u[:, 16:18].copy().view("<u2").ravel().tolist()
    tran = u[:, 26:].copy().view("<f4")
    tran.setflags(write=False)
    return ids, tran


def decode(data: bytes) -> Message:
    """Decode one datagram into a :class:`SkeletonDefinition` or :class:`FrameMessage`."""
    top, header, sender = _top(data, frozenset({"btrs"}))
    if ("skdf" in top) == ("fram" in top):
        raise ProtocolError("datagram must hold exactly one of 'skdf' or 'fram'"
                            + (" (it has both)" if "skdf" in top else " (it has neither)"))
    if "skdf" in top:
        f, _ = _fields(top["skdf"], "skdf")
        _, items = _fields(_container(f, "bons", "skdf"), "bons", repeated="bndt")
        if not items:
            raise ProtocolError("skdf: no bones")
        ids, parents, arr = _bones(items, "bons.bndt", with_parent=True)
        _check_tree(ids, parents)
        return SkeletonDefinition(tuple(ids), tuple(parents), arr, header, sender)

    fram = top["fram"]
    f, _ = _fields(fram, "fram")
    fnum = _U32.unpack(_leaf(f, "fnum", 4, "fram"))[0]
    raw_time = _leaf(f, "time", 4, "fram", required=False)
    raw_uttm = _leaf(f, "uttm", 8, "fram", required=False)
    uttm = None if raw_uttm is None else _F64.unpack(raw_uttm)[0]
    if uttm is not None and not math.isfinite(uttm):
        raise ProtocolError("fram: 'uttm' is not a finite number")
    btrs = _container(f, "btrs", "fram")
    fast = _fast_btrs(btrs.value)
    if fast is not None:
        ids, arr = fast
        if len(set(ids)) != len(ids):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            raise ProtocolError(f"btrs.btdt: duplicate bone id(s) {', '.join(map(str, dup))}")
        _check_transforms(arr, ids, "btrs.btdt")
    else:
        btrs = Chunk("btrs", btrs.value, _parse(btrs.value, 0, len(btrs.value), 2, frozenset()))
        _, items = _fields(btrs, "btrs", repeated="btdt")
        if not items:
            raise ProtocolError("fram: no bones")
        ids, _, arr = _bones(items, "btrs.btdt", with_parent=False)
    extra = tuple((c.tag, c.value) for c in fram.children or () if c.tag not in _FRAM_KNOWN and not c.is_container)
    return FrameMessage(fnum, tuple(ids), arr, None if raw_time is None else _U32.unpack(raw_time)[0], uttm,
                        header, sender, extra)


_FRAM_KNOWN = frozenset({"fnum", "time", "uttm", "btrs"})


def decode_definition(data: bytes) -> SkeletonDefinition:
    msg = decode(data)
    if not isinstance(msg, SkeletonDefinition):
        raise ProtocolError("expected a skeleton definition ('skdf'), got a frame ('fram')")
    return msg


def decode_frame(data: bytes) -> FrameMessage:
    msg = decode(data)
    if not isinstance(msg, FrameMessage):
        raise ProtocolError("expected a frame ('fram'), got a skeleton definition ('skdf')")
    return msg


# -- encoding -----------------------------------------------------------------------
def _encode_prefix(header: Header | None, sender: SenderInfo | None) -> bytes:
    out = b""
    if header is not None:
        out += encode_chunk("head", encode_chunk("ftyp", header.format.encode("ascii"))
                            + encode_chunk("vrsn", bytes([header.version])))
    if sender is not None:
        body = b""
        if sender.ipad is not None:
            body += encode_chunk("ipad", bytes(sender.ipad))
        if sender.port is not None:
            body += encode_chunk("rcvp", _U16.pack(sender.port))
        out += encode_chunk("sndf", body)
    return out


def encode_definition(d: SkeletonDefinition) -> bytes:
    """Bytes of an ``skdf`` datagram."""
    tr = d.transforms.astype("<f4", copy=False)
    bones = b"".join(
        encode_chunk("bndt", encode_chunk("bnid", _U16.pack(i))
                     + encode_chunk("pbid", _U16.pack(ROOT_PARENT if p < 0 else p))
                     + encode_chunk("tran", tr[k].tobytes()))
        for k, (i, p) in enumerate(zip(d.bone_ids, d.parents))
    )
    return _encode_prefix(d.header, d.sender) + encode_chunk("skdf", encode_chunk("bons", bones))


_BTDT_HEAD = _HDR.pack(46, b"btdt")
_BNID_HEAD = _HDR.pack(2, b"bnid")
_TRAN_HEAD = _HDR.pack(28, b"tran")


def encode_btrs(bone_ids: Iterable[int], transforms: np.ndarray) -> bytes:
    """The ``btrs`` chunk of a frame (pre-computable for replays)."""
    tr = np.asarray(transforms, dtype="<f4")
    body = b"".join(_BTDT_HEAD + _BNID_HEAD + _U16.pack(i) + _TRAN_HEAD + tr[k].tobytes()
                    for k, i in enumerate(bone_ids))
    return encode_chunk("btrs", body)


def encode_frame_parts(fnum: int, btrs: bytes, time: int | None = 0, uttm: float | None = None,
                       header: Header | None = None, sender: SenderInfo | None = None,
                       extra: Iterable[tuple[str, bytes]] = ()) -> bytes:
    """Bytes of a ``fram`` datagram around an already encoded ``btrs`` chunk."""
    body = encode_chunk("fnum", _U32.pack(fnum))
    if time is not None:
        body += encode_chunk("time", _U32.pack(time))
    if uttm is not None:
        body += encode_chunk("uttm", _F64.pack(uttm))
    for tag, value in extra:
        body += encode_chunk(tag, value)
    return _encode_prefix(header, sender) + encode_chunk("fram", body + btrs)


def encode_frame(f: FrameMessage) -> bytes:
    """Bytes of a ``fram`` datagram."""
    return encode_frame_parts(f.fnum, encode_btrs(f.bone_ids, f.transforms), f.time, f.uttm, f.header, f.sender,
                              f.extra)


def encode(msg: Message) -> bytes:
    """Bytes of either message type."""
    if isinstance(msg, SkeletonDefinition):
        return encode_definition(msg)
    if isinstance(msg, FrameMessage):
        return encode_frame(msg)
    raise TypeError(f"expected a SkeletonDefinition or FrameMessage, got {type(msg).__name__}")
