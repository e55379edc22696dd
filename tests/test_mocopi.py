"""mocopi plugin: protocol codec on the two real captured datagrams, fuzzing,
conversion against the mocopi BVH, and the live source on REAL UDP sockets
(127.0.0.1, ephemeral ports) under loss, reordering, duplicates, garbage,
skeleton changes, sender pauses and foreign senders."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from retargetkit.kinematics import rotations as rot
from retargetkit.formats.bvh import read_bvh, write_bvh
from retargetkit.context import BuildContext
from retargetkit.errors import ConfigError, RetargetkitError
from retargetkit.kinematics.motion import Motion
from retargetkit.humans.profiles import with_profile
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit_mocopi import protocol as P
from retargetkit_mocopi.convert import (
    BONE_NAMES, BONE_PARENTS, definition_from_skeleton, frame_to_motion, motion_transforms, skeleton_from_definition,
)
from retargetkit_mocopi.sender import MocopiReplay, MocopiSender, parse_address, stream
from retargetkit_mocopi.source import STAT_KEYS, FrameOrder, MocopiSource

from conftest import SHARED, run_cli, shared_path

# The parent table of ../shared/reference/mocopi-protocol.md section 6, typed from the doc.
DOC_PARENTS = {
    0: -1, 1: 0, 2: 1, 3: 2, 4: 3, 5: 4, 6: 5, 7: 6, 8: 7, 9: 8, 10: 9, 11: 7, 12: 11, 13: 12, 14: 13,
    15: 7, 16: 15, 17: 16, 18: 17, 19: 0, 20: 19, 21: 20, 22: 21, 23: 0, 24: 23, 25: 24, 26: 25,
}
GAP = 0.0005  # seconds between test datagrams, so the kernel's receive buffer never overflows


def sample(name: str) -> bytes:
    return shared_path("data", "protocol", "mocopi", name).read_bytes()


def synthetic_motion(n: int = 60, fps: float = 50.0, seed: int = 0) -> Motion:
    """A mocopi-layout motion that needs no shared data."""
    rng = np.random.default_rng(seed)
    offsets = rng.normal(size=(27, 3)) * 8.0
    offsets[0] = (0.0, 93.0, 0.0)
    sk = with_profile(Skeleton(BONE_NAMES, BONE_PARENTS, offsets, "cm"), "mocopi")
    axes = rng.normal(size=(1, 27, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    angles = 0.6 * np.sin(np.linspace(0, 3, n)[:, None] + rng.uniform(0, 6, 27)[None])
    rots = rot.from_axis_angle(np.broadcast_to(axes, (n, 27, 3)), angles)
    root = np.stack([np.linspace(0, 30, n), 93 + 3 * np.sin(np.linspace(0, 6, n)), np.zeros(n)], -1)
    return Motion(sk, rots, root, fps)


def wait_until(pred, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return pred()


def decode_or_protocol_error(data: bytes):
    """Decoding either succeeds (and is stable under re-encoding) or raises ProtocolError."""
    try:
        msg = P.decode(data)
    except P.ProtocolError as e:
        assert str(e) and "\n" not in str(e)
        return None
    again = P.decode(P.encode(msg))
    assert again == msg
    return msg


class Feed:
    """A plain UDP socket that sends datagrams to a source (optionally from a given address)."""

    def __init__(self, target: tuple[str, int], bind: str | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if bind:
            self.sock.bind((bind, 0))
        self.target = target
        self.sent = 0

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)
        self.sent += 1
        time.sleep(GAP)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture(scope="module")
def replay() -> MocopiReplay:
    return MocopiReplay(synthetic_motion(n=400), rate=50.0)


T0 = 1_700_000_000.0


def frame_bytes(replay: MocopiReplay, fnum: int, uttm: float | None = None) -> bytes:
    return replay.frame_datagram(fnum - 1, fnum, T0 + fnum / 50.0 if uttm is None else uttm)


@pytest.fixture
def source():
    src = MocopiSource(port=0, timeout=2.0)
    yield src
    src.close()


@pytest.fixture
def feed(source):
    f = Feed(source.address)
    yield f
    f.close()


def settle(src: MocopiSource, received: int) -> dict:
    assert wait_until(lambda: src.stats()["received"] >= received), src.stats()
    return src.stats()


def drain(src: MocopiSource) -> list:
    return list(src.frames(idle_timeout=0.15))


# == protocol: the real captured datagrams =================================================
def test_real_definition_decodes():
    d = P.decode(sample("sample_skdf.bin"))
    assert isinstance(d, P.SkeletonDefinition)
    assert d.n_bones == 27 and d.bone_ids == tuple(range(27))
    assert dict(zip(d.bone_ids, d.parents)) == DOC_PARENTS
    assert d.header == P.Header("sony motion format", 1) and d.sender.port == 12351
    # T-pose: every rest rotation is the identity (sent as w = -1)
    assert np.allclose(np.abs(d.rotations_xyzw[:, 3]), 1.0) and np.allclose(d.rotations_xyzw[:, :3], 0.0)
    assert d.positions[0] == pytest.approx([0, 0.932929, 0], abs=1e-6)
    assert d.positions[1] == pytest.approx([0, 0.0507867, -0.0115138], abs=1e-6)


def test_real_frame_decodes():
    f = P.decode(sample("sample_fram.bin"))
    assert isinstance(f, P.FrameMessage)
    assert f.fnum == 1 and f.n_bones == 27 and f.bone_ids == tuple(range(27))
    assert f.uttm is not None and f.uttm == pytest.approx(1703810998.55, abs=0.01)
    assert f.time == 0
    assert np.allclose(np.linalg.norm(f.rotations_xyzw, axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("name", ["sample_skdf.bin", "sample_fram.bin"])
def test_real_datagrams_reencode_byte_for_byte(name):
    raw = sample(name)
    assert P.encode(P.decode(raw)) == raw
    assert P.encode_chunks(P.parse_chunks(raw)) == raw
    assert len(raw) == {"sample_skdf.bin": 1821, "sample_fram.bin": 1591}[name]


def test_frame_without_uttm_and_with_unknown_chunks():
    f = P.decode(sample("sample_fram.bin"))
    old = P.FrameMessage(f.fnum, f.bone_ids, f.transforms, f.time, None, f.header, f.sender)
    raw = P.encode(old)
    assert len(raw) == 1591 - 16  # the pre-uttm size the protocol notes mention
    assert P.decode(raw).uttm is None
    # an optional tmcd leaf after uttm, an unknown top-level chunk, an unknown leaf in a btdt
    with_tmcd = P.FrameMessage(f.fnum, f.bone_ids, f.transforms, f.time, f.uttm, f.header, f.sender,
                               extra=(("tmcd", b"\x01\x02\x03\x04\x05\x06"),))
    g = P.decode(P.encode(with_tmcd) + P.encode_chunk("zzzz", b"future"))
    assert g.extra == (("tmcd", b"\x01\x02\x03\x04\x05\x06"),) and g.fnum == 1
    chunks = list(P.parse_chunks(sample("sample_fram.bin")))
    fram = chunks[2]
    btrs = fram.children[-1]
    bones = list(btrs.children)
    bones[3] = P.Chunk("btdt", b"", bones[3].children + (P.Chunk("note", b"hi"),))
    chunks[2] = P.Chunk("fram", b"", fram.children[:-1] + (P.Chunk("btrs", b"", tuple(bones)),))
    h = P.decode(P.encode_chunks(chunks))  # not the standard layout: the general parser decides
    assert h.bone_ids == f.bone_ids and np.array_equal(h.transforms, f.transforms)


def test_every_truncation_and_trailing_byte_is_a_protocol_error():
    for name in ("sample_skdf.bin", "sample_fram.bin"):
        raw = sample(name)
        for k in range(len(raw)):
            with pytest.raises(P.ProtocolError):
                P.decode(raw[:k])
        with pytest.raises(P.ProtocolError, match="trailing"):
            P.decode(raw + b"\x00")


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.replace(b"sony motion format", b"sony motion f0rmat"), "format"),
    (lambda d: d.replace(b"fnum", b"fnu\xff", 1), "ASCII"),
    (lambda d: d.replace(b"fnum", b"fnux", 1), "missing 'fnum'"),
    (lambda d: d.replace(b"btrs", b"btrz", 1), "missing 'btrs'"),
    (lambda d: d[:4] + b"h\x00ad" + d[8:], "ASCII"),
])
def test_malformed_frames(mutate, message):
    raw = sample("sample_fram.bin")
    bad = mutate(raw)
    assert bad != raw
    with pytest.raises(P.ProtocolError, match=message):
        P.decode(bad)


def _definition(ids, parents, tr=None):
    tr = np.tile(np.array([0, 0, 0, 1, 0, 0.1, 0], np.float32), (len(ids), 1)) if tr is None else tr
    return P.SkeletonDefinition(ids, parents, tr)


@pytest.mark.parametrize("ids, parents, message", [
    ((0, 1, 1), (-1, 0, 0), "duplicate bone id"),
    ((0, 1, 2), (-1, -1, 1), "exactly one root"),
    ((0, 1, 2), (-1, 0, 7), "parent 7"),
    ((0, 1, 2), (-1, 2, 1), "cycle"),
])
def test_malformed_definitions(ids, parents, message):
    with pytest.raises(P.ProtocolError, match=message):
        P.decode(P.encode(_definition(ids, parents)))


def test_malformed_values_and_layout():
    good = _definition((0, 1), (-1, 0))
    assert P.decode(P.encode(good)) == good
    tr = good.transforms.copy()
    tr[1, 5] = np.nan
    with pytest.raises(P.ProtocolError, match="NaN"):
        P.decode(P.encode(_definition((0, 1), (-1, 0), tr)))
    tr = good.transforms.copy()
    tr[1, :4] = (0, 0, 0, 3)
    with pytest.raises(P.ProtocolError, match="unit quaternion"):
        P.decode(P.encode(_definition((0, 1), (-1, 0), tr)))
    f = P.FrameMessage(3, (0, 1), good.transforms, 0, T0)
    raw = P.encode(f)
    with pytest.raises(P.ProtocolError, match="exactly one of"):
        P.decode(raw + P.encode(good)[P.encode(good).index(b"skdf") - 4:])
    with pytest.raises(P.ProtocolError, match="exactly one of"):
        P.decode(raw[:raw.index(b"fram") - 4])
    with pytest.raises(P.ProtocolError, match="'uttm' is not a finite"):
        P.decode(P.encode(P.FrameMessage(3, (0, 1), good.transforms, 0, float("inf"))))
    btrs = P.encode_btrs((0, 1), good.transforms)
    assert P.decode(P.encode_chunk("fram", P.encode_chunk("fnum", b"\x03\x00\x00\x00") + btrs)).fnum == 3
    with pytest.raises(P.ProtocolError, match="'fnum' must be 4 bytes"):
        P.decode(P.encode_chunk("fram", P.encode_chunk("fnum", b"\x03\x00") + btrs))
    with pytest.raises(P.ProtocolError, match="duplicate 'uttm'"):
        P.decode(P.encode_frame_parts(3, btrs, 0, T0, extra=[("uttm", bytes(8))]))
    with pytest.raises(P.ProtocolError, match="no bones"):
        P.decode(P.encode_frame_parts(3, P.encode_chunk("btrs", b"")))
    with pytest.raises(P.ProtocolError, match="empty"):
        P.decode(b"")
    with pytest.raises(P.ProtocolError, match="nested deeper"):
        blob = P.encode_chunk("tran", bytes(28))
        for _ in range(12):
            blob = P.encode_chunk("bons", blob)
        P.decode(blob)
    with pytest.raises(P.ProtocolError, match="expected bytes"):
        P.decode("not bytes")  # type: ignore[arg-type]


# == protocol: fuzzing (bounded: a few seconds in all) ======================================
#: the two datagrams captured from a real mocopi app (../shared/data/protocol/mocopi)
REAL_SAMPLES = ("sample_skdf.bin", "sample_fram.bin")
REAL_DIR = SHARED / "data" / "protocol" / "mocopi"


def _synthetic_datagrams() -> list[bytes]:
    m = synthetic_motion(n=3)
    r = MocopiReplay(m, rate=50.0)
    return [r.definition_datagram(), r.frame_datagram(0, 1, T0), r.frame_datagram(1, 2, None)]


def _real_datagrams() -> list[bytes]:
    """The captured datagrams, read at collection (no skip can drop them); none only where the shared
    data is absent, which test_fuzz_corpus_holds_the_real_datagrams reports as its skip."""
    return [(REAL_DIR / name).read_bytes() for name in REAL_SAMPLES if (REAL_DIR / name).is_file()]


REAL = _real_datagrams()
VALID = _synthetic_datagrams() + REAL  # the corpus the mutation fuzzer draws from
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)


def test_fuzz_corpus_holds_the_real_datagrams():
    for name in REAL_SAMPLES:
        shared_path("data", "protocol", "mocopi", name)  # skips, naming the file, only where it is absent
    assert REAL == [sample(name) for name in REAL_SAMPLES] and VALID[-len(REAL):] == REAL
    assert [type(P.decode(raw)) for raw in REAL] == [P.SkeletonDefinition, P.FrameMessage]


@FUZZ
@given(st.binary(max_size=2048))
def test_fuzz_random_bytes(data):
    decode_or_protocol_error(data)


@FUZZ
@given(st.data())
def test_fuzz_mutated_valid_datagrams(data):
    raw = bytearray(data.draw(st.sampled_from(VALID)))
    for _ in range(data.draw(st.integers(1, 4))):
        op = data.draw(st.sampled_from(["flip", "set32", "delete", "insert", "truncate"]))
        pos = data.draw(st.integers(0, max(0, len(raw) - 1)))
        if op == "flip" and raw:
            raw[pos] ^= 1 << data.draw(st.integers(0, 7))
        elif op == "set32":  # most likely a length field: small, huge or off by a little
            value = data.draw(st.sampled_from([0, 1, 2, 27, 28, 46, 0xFFFF, 0xFFFFFFFF]))
            raw[pos:pos + 4] = value.to_bytes(4, "little")
        elif op == "delete":
            del raw[pos:pos + data.draw(st.integers(1, 16))]
        elif op == "insert":
            raw[pos:pos] = data.draw(st.binary(min_size=1, max_size=16))
        else:
            del raw[pos:]
    decode_or_protocol_error(bytes(raw))


_TAGS = st.sampled_from(sorted(P.CONTAINERS) + ["ftyp", "vrsn", "ipad", "rcvp", "bnid", "pbid", "tran", "fnum",
                                                "time", "uttm", "tmcd", "zzzz"])


def _tree(leaf_max: int = 40):
    leaf = st.tuples(_TAGS, st.binary(max_size=leaf_max)).map(lambda t: P.encode_chunk(*t))
    return st.recursive(
        leaf,
        lambda kids: st.tuples(st.sampled_from(sorted(P.CONTAINERS)), st.lists(kids, max_size=5)).map(
            lambda t: P.encode_chunk(t[0], b"".join(t[1]))),
        max_leaves=30,
    )


@FUZZ
@given(st.lists(_tree(), max_size=5))
def test_fuzz_random_chunk_trees(parts):
    decode_or_protocol_error(b"".join(parts))


@FUZZ
@given(st.integers(1, 40), st.integers(0, 0xFFFFFFFF), st.one_of(st.none(), st.floats(0, 2e9)), st.integers(0, 2**31))
def test_fuzz_encoded_frames_round_trip(n, fnum, uttm, seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    tr = np.concatenate([q, rng.normal(size=(n, 3))], 1).astype(np.float32)
    ids = tuple(int(i) for i in rng.permutation(1000)[:n])
    f = P.FrameMessage(fnum, ids, tr, int(rng.integers(0, 2**32)), uttm)
    assert P.decode(P.encode(f)) == f


def test_decode_speed():
    raw = VALID[2]
    P.decode(raw)
    n = 2000
    t = time.perf_counter()
    for _ in range(n):
        P.decode(raw)
    per = (time.perf_counter() - t) / n
    assert per < 1e-3, f"decoding one 27-bone frame took {per * 1e6:.0f} us"


# == conversion ===========================================================================
@pytest.fixture(scope="module")
def chair(chair_bvh) -> Motion:
    m = read_bvh(chair_bvh)
    return m.with_skeleton(with_profile(m.skeleton, "mocopi"))


def test_captured_definition_matches_the_mocopi_bvh(chair):
    layout = skeleton_from_definition(P.decode(sample("sample_skdf.bin")))
    sk = layout.skeleton
    assert sk.names == chair.skeleton.names and sk.parents == chair.skeleton.parents
    assert sk.units == "cm" and sk.profile == "mocopi" and sk.roles["pelvis"] == "root"
    assert dict(sk.end_effectors) == dict(chair.skeleton.end_effectors)
    # the capture and chair.bvh come from the same performer: m -> cm gives the BVH OFFSETs
    assert np.abs(sk.offsets - chair.skeleton.offsets).max() < 1e-3


def test_bvh_frames_through_datagrams_keep_fk_within_0_01_cm(chair):
    d = P.decode(P.encode(definition_from_skeleton(chair.skeleton)))
    layout = skeleton_from_definition(d)
    ids, tr = motion_transforms(chair)
    ref = chair.positions()
    worst = 0.0
    for t in range(0, chair.n_frames, 5):
        raw = P.encode(P.FrameMessage(t + 1, ids, tr[t], 0, T0 + t))
        m = frame_to_motion(P.decode(raw), layout)
        assert m.n_frames == 1 and m.skeleton.names == chair.skeleton.names
        worst = max(worst, float(np.abs(m.positions()[0] - ref[t]).max()))
    assert worst < 0.01, worst


def test_frame_rotations_are_w_first_and_y_up():
    layout = skeleton_from_definition(_definition((0, 1) + tuple(range(2, 27)), (-1,) + BONE_PARENTS[1:]))
    q = rot.from_axis_angle(np.array([0, 1.0, 0]), np.array(0.5))  # w first
    tr = np.tile(np.array([0, 0, 0, 1, 0, 0.1, 0], np.float32), (27, 1))
    tr[0, :4] = q[[1, 2, 3, 0]]
    tr[0, 4:] = (0.1, 0.9, 0.2)
    m = frame_to_motion(P.FrameMessage(1, range(27), tr), layout)
    assert m.rotations[0, 0] == pytest.approx(q, abs=1e-6)
    assert m.root_translation[0] == pytest.approx([10, 90, 20], abs=1e-4)  # cm
    assert m.positions()[0, 1] == pytest.approx([10, 100, 20], abs=1e-4)  # torso_1 10 cm above the root (Y up)


# == the live source on real UDP sockets ==================================================
def test_source_receives_a_replayed_clip(chair):
    src = MocopiSource(port=0, timeout=3.0)
    try:
        r = MocopiReplay(chair, rate=200.0)
        assert r.n_frames == int((chair.n_frames - 1) / chair.fps * 200 + 1e-6) + 1  # resampled 60 -> 200 Hz
        with MocopiSender(*src.address) as snd:
            stats = stream(r, snd.send, duration=0.5)
        assert stats.frames == 100 and stats.definitions == 1
        assert src.skeleton.n_joints == 27 and src.skeleton.profile == "mocopi"
        assert np.abs(src.skeleton.offsets - chair.skeleton.offsets).max() < 1e-3
        st_ = settle(src, 101)
        frames = drain(src)
        assert [f.seq for f in frames] == list(range(1, 101))
        assert st_["accepted"] == 100 and st_["lost"] == st_["late"] == st_["duplicates"] == st_["malformed"] == 0
        ref = r.motion.positions()
        for f in frames[::10]:
            assert f.motion.n_frames == 1
            assert np.abs(f.motion.positions()[0] - ref[f.seq - 1]).max() < 0.01
        assert src.latest().seq == 100
        assert frames[-1].arrival >= frames[0].arrival
    finally:
        src.close()


def test_latest_does_not_block_and_frames_wait_for_a_definition(source, feed, replay):
    assert source.latest() is None and source.layout is None
    for k in (1, 2, 3):
        feed.send(frame_bytes(replay, k))
    s = settle(source, 3)
    assert s["before_definition"] == 3 and s["accepted"] == 0 and source.latest() is None
    feed.send(replay.definition_datagram())
    for k in (4, 5):
        feed.send(frame_bytes(replay, k))
    s = settle(source, 6)
    assert s["accepted"] == 2 and s["lost"] == 0 and s["definitions"] == 1
    t = time.perf_counter()
    latest = source.latest()
    assert time.perf_counter() - t < 0.01 and latest.seq == 5
    assert [f.seq for f in drain(source)] == [4, 5]
    assert set(source.stats()) == set(STAT_KEYS)


def test_skeleton_timeout_is_one_clear_line():
    src = MocopiSource(port=0, timeout=0.2)
    try:
        port = src.address[1]
        t = time.monotonic()
        with pytest.raises(RetargetkitError) as e:
            src.skeleton
        assert 0.15 < time.monotonic() - t < 2.0
        assert str(e.value) == f"no mocopi skeleton definition received on 127.0.0.1:{port} within 0.2 s"
    finally:
        src.close()


def test_random_loss_is_counted(source, feed, replay):
    rng = np.random.default_rng(7)
    n = 250
    keep = rng.random(n) >= 0.2
    keep[0] = keep[-1] = True
    feed.send(replay.definition_datagram())
    for i in range(n):
        if keep[i]:
            feed.send(frame_bytes(replay, i + 1))
    s = settle(source, 1 + int(keep.sum()))
    assert s["lost"] == int((~keep).sum()) > 30
    assert s["accepted"] == int(keep.sum())
    assert s["late"] == s["duplicates"] == 0
    assert [f.seq for f in drain(source)] == [i + 1 for i in range(n) if keep[i]]


def test_reordered_frames_are_dropped_as_late(source, feed, replay):
    rng = np.random.default_rng(3)
    n = 200
    order = list(range(1, n + 1))
    for i in range(1, n - 2, 3):
        if rng.random() < 0.5:
            order[i], order[i + 1] = order[i + 1], order[i]
    order.insert(150, order.pop(140))  # one frame 10 places late
    feed.send(replay.definition_datagram())
    for k in order:
        feed.send(frame_bytes(replay, k))
    s = settle(source, 1 + n)
    expected, newest = [], 0
    for k in order:
        if k > newest:
            expected.append(k)
            newest = k
    seqs = [f.seq for f in drain(source)]
    assert seqs == expected and all(a < b for a, b in zip(seqs, seqs[1:]))
    assert s["late"] == n - len(expected) > 10
    assert s["lost"] == 0  # every late frame filled its gap
    assert s["accepted"] == len(expected) and s["duplicates"] == 0


def test_duplicates_are_dropped(source, feed, replay):
    rng = np.random.default_rng(5)
    n = 150
    extra = 0
    feed.send(replay.definition_datagram())
    for k in range(1, n + 1):
        feed.send(frame_bytes(replay, k))
        if rng.random() < 0.2:
            feed.send(frame_bytes(replay, k))
            extra += 1
        if k > 3 and rng.random() < 0.05:  # an old copy arriving later
            feed.send(frame_bytes(replay, k - 3))
            extra += 1
    s = settle(source, 1 + n + extra)
    assert s["duplicates"] == extra > 10
    assert s["accepted"] == n and s["late"] == 0 and s["lost"] == 0
    assert [f.seq for f in drain(source)] == list(range(1, n + 1))


def test_truncated_and_garbage_datagrams_are_malformed(source, feed, replay):
    rng = np.random.default_rng(11)
    good = frame_bytes(replay, 1)
    bad = [b"", good[:7], good[:8], good[:300], good[:-1], good + b"\x00\x01", rng.bytes(200), rng.bytes(1591),
           replay.definition_datagram()[:900], b"\x00" * 64, good.replace(b"btdt", b"bt\x00t", 1)]
    feed.send(replay.definition_datagram())
    k = 0
    for i, b in enumerate(bad):
        for _ in range(3):
            k += 1
            feed.send(frame_bytes(replay, k))
        feed.send(b)
    for _ in range(3):
        k += 1
        feed.send(frame_bytes(replay, k))
    s = settle(source, 1 + k + len(bad))
    assert s["malformed"] == len(bad)
    assert s["accepted"] == k and s["lost"] == 0 and s["errors"] == 0
    assert source.running and source.last_error
    assert [f.seq for f in drain(source)] == list(range(1, k + 1))


def test_definition_with_another_bone_count(source, feed, replay):
    d = replay.definition
    feed.send(replay.definition_datagram())
    feed.send(frame_bytes(replay, 1))
    settle(source, 2)
    first = source.skeleton
    # 26 bones (no r_toes): does not fit the profile's roles -> rejected, old skeleton kept
    d26 = P.SkeletonDefinition(d.bone_ids[:26], d.parents[:26], d.transforms[:26], d.header, d.sender)
    feed.send(P.encode(d26))
    feed.send(frame_bytes(replay, 2))
    f26 = replay.frame_message(2, 3, T0)
    feed.send(P.encode(P.FrameMessage(3, f26.bone_ids[:26], f26.transforms[:26], 0, T0 + 3 / 50)))
    s = settle(source, 5)
    assert s["rejected_definitions"] == 1 and s["definitions"] == 2 and s["mismatched"] == 1
    assert source.skeleton is first and s["accepted"] == 2
    # 28 bones (an extra bone under the head): still fits -> adopted
    tr28 = np.vstack([d.transforms, np.array([[0, 0, 0, 1, 0, 0.08, 0.02]], np.float32)])
    d28 = P.SkeletonDefinition(d.bone_ids + (27,), d.parents + (10,), tr28, d.header, d.sender)
    feed.send(P.encode(d28))
    f = replay.frame_message(3, 4, T0 + 4 / 50)
    feed.send(P.encode(P.FrameMessage(4, f.bone_ids + (27,), np.vstack([f.transforms, tr28[27:]]), 0, f.uttm)))
    feed.send(frame_bytes(replay, 5))  # the old 27-bone layout no longer matches
    s = settle(source, 8)
    assert s["definitions"] == 3 and s["rejected_definitions"] == 1 and s["mismatched"] == 2
    sk = source.skeleton
    j = sk.index("bone_27")
    assert sk.n_joints == 28 and sk.parents[j] == sk.index("head") and sk.profile == "mocopi"
    assert sk.offsets[j] == pytest.approx([0, 8, 2], abs=1e-4)
    frames = drain(source)
    assert [fr.seq for fr in frames] == [1, 2, 4] and frames[-1].motion.skeleton.n_joints == 28
    # back to 27 bones, and the same definition again changes nothing
    feed.send(replay.definition_datagram())
    feed.send(replay.definition_datagram())
    feed.send(frame_bytes(replay, 6))
    s = settle(source, 11)
    assert source.skeleton.n_joints == 27 and s["skeleton_changes"] == 3 and s["accepted"] == 4
    assert s["errors"] == 0 and source.running


def test_sender_pause_of_2_s_and_resume():
    src = MocopiSource(port=0, timeout=2.0)
    try:
        r = MocopiReplay(synthetic_motion(n=100), rate=50.0)
        with MocopiSender(*src.address) as snd:
            stream(r, snd.send, duration=0.4)
            time.sleep(2.0)
            assert src.running
            stream(r, snd.send, duration=0.4, start_fnum=21)
        s = settle(src, 42)
        frames = drain(src)
        assert [f.seq for f in frames] == list(range(1, 41))
        assert frames[20].arrival - frames[19].arrival > 1.9
        assert s["accepted"] == 40 and s["lost"] == 0 and s["definitions"] == 2 and s["skeleton_changes"] == 1
        assert src.latest().seq == 40
    finally:
        src.close()


def test_sender_restart_resets_the_counter(source, feed, replay):
    feed.send(replay.definition_datagram())
    for k in range(1, 11):
        feed.send(frame_bytes(replay, k))
    for k in range(1, 6):  # the app restarted streaming: fnum from 1 again, uttm later
        feed.send(frame_bytes(replay, k, uttm=T0 + 100 + k / 50))
    feed.send(frame_bytes(replay, 3, uttm=T0 + 100 + 3 / 50))  # a duplicate of the new stream
    s = settle(source, 17)
    assert s["restarts"] == 1 and s["accepted"] == 15 and s["duplicates"] == 1 and s["late"] == 0
    assert [f.seq for f in drain(source)] == list(range(1, 11)) + list(range(1, 6))


def test_sender_not_on_the_allow_list_is_dropped(replay):
    src = MocopiSource(port=0, allow=["127.0.0.2"], timeout=0.5)
    feed = Feed(src.address)  # sends from 127.0.0.1
    try:
        feed.send(replay.definition_datagram())
        for k in range(1, 11):
            feed.send(frame_bytes(replay, k))
        s = settle(src, 11)
        assert s["dropped_not_allowed"] == 11 and s["accepted"] == 0 and s["definitions"] == 0
        assert src.latest() is None
        with pytest.raises(RetargetkitError, match="no mocopi skeleton definition"):
            src.skeleton
    finally:
        feed.close()
        src.close()


def test_second_sender_on_127_0_0_2(source, feed, replay):
    try:
        other = Feed(source.address, bind="127.0.0.2")
    except OSError:
        other = None
    feed.send(replay.definition_datagram())
    for k in range(1, 6):
        feed.send(frame_bytes(replay, k))
        if other is not None:  # a foreign sender injecting newer frames
            other.send(frame_bytes(replay, 1000 + k))
        else:
            source.handle_datagram(frame_bytes(replay, 1000 + k), ("127.0.0.2", 40000))
    if other is not None:
        other.close()
    s = settle(source, 11)
    assert s["dropped_not_allowed"] == 5 and s["accepted"] == 5 and s["lost"] == 0
    assert [f.seq for f in drain(source)] == [1, 2, 3, 4, 5]


def test_allow_list_addresses_and_networks():
    src = MocopiSource(port=0, allow=["127.0.0.1", "192.168.1.0/24"])
    try:
        assert src.is_allowed("127.0.0.1") and src.is_allowed("192.168.1.77")
        assert not src.is_allowed("192.168.2.1") and not src.is_allowed("127.0.0.2")
        assert not src.is_allowed("::1") and not src.is_allowed("garbage")
        src.handle_datagram(b"whatever", ("10.0.0.9", 1))
        assert src.stats()["dropped_not_allowed"] == 1 and src.stats()["malformed"] == 0
    finally:
        src.close()
    with pytest.raises(ValueError, match="allow: required"):
        MocopiSource(bind="0.0.0.0", port=0)


def test_close_ends_the_thread_and_frees_the_port(replay):
    src = MocopiSource(port=0)
    port = src.address[1]
    got = []
    consumer = threading.Thread(target=lambda: got.extend(src.frames()))
    consumer.start()
    feed = Feed(src.address)
    feed.send(replay.definition_datagram())
    feed.send(frame_bytes(replay, 1))
    feed.close()
    assert wait_until(lambda: len(got) == 1)
    t = time.monotonic()
    src.close()
    consumer.join(timeout=2.0)
    assert not consumer.is_alive() and not src.running
    assert time.monotonic() - t < 1.5
    src.close()  # idempotent
    with MocopiSource(port=port) as again:  # the socket is really closed
        assert again.address[1] == port
    assert not again.running
    assert threading.active_count() < 50


def test_frame_order_logic():
    o = FrameOrder(restart_gap=50)
    verdicts = [o.classify(k) for k in (5, 6, 8, 7, 8, 9, 12, 4, 13)]
    assert verdicts == ["new", "new", "new", "late", "duplicate", "new", "new", "late", "new"]
    assert (o.lost, o.late, o.duplicates) == (2, 2, 1)  # 10, 11 lost; 7 filled its gap
    assert o.classify(1000) == "new" and o.lost == 2 + 986
    assert o.classify(1) == "new" and o.restarts == 1  # far behind: a restarted stream


# == configuration and plugin registration ==================================================
def _build(config):
    from retargetkit import registry

    return registry.build("source", "mocopi", config, BuildContext(key="source", mode="live"))


def test_source_is_registered_and_built_from_config():
    src = _build({"type": "mocopi", "port": 0, "timeout": 0.3})
    try:
        assert src.live and src.address[0] == "127.0.0.1" and src.timeout == 0.3
        assert src.is_allowed("127.0.0.1") and not src.is_allowed("127.0.0.2")
    finally:
        src.close()
    src = _build({"type": "mocopi", "bind": "0.0.0.0", "port": 0, "allow": ["127.0.0.1"]})
    src.close()


@pytest.mark.parametrize("config, key, message", [
    ({"bind": "0.0.0.0"}, "source.allow", "required when bind is not a loopback"),
    ({"allow": []}, "source.allow", "at least one"),
    ({"allow": ["127.0.0.1", "nope"]}, "source.allow[1]", "IPv4 address or network"),
    ({"port": 70000}, "source.port", "expected an integer in [0, 65535]"),
    ({"port": "12351"}, "source.port", "expected an integer"),
    ({"bind": "localhost"}, "source.bind", "IPv4"),
    ({"timeout": -1}, "source.timeout", "expected a number"),
    ({"colour": 1}, "source.colour", "unknown key"),
    ({"profile": "nobody"}, "source.profile", "unknown human profile"),
])
def test_config_errors_name_the_key(config, key, message):
    with pytest.raises(ConfigError) as e:
        _build({"type": "mocopi", **config})
    assert e.value.key == key and message in str(e.value)


def test_port_in_use_is_a_config_error():
    with MocopiSource(port=0) as first:
        with pytest.raises(ConfigError) as e:
            _build({"type": "mocopi", "port": first.address[1]})
    assert e.value.key == "source.port" and "cannot listen" in str(e.value)


# == the sender and the mocopi-replay command ================================================
def test_parse_address():
    assert parse_address("127.0.0.1:12351") == ("127.0.0.1", 12351)
    for bad in ("localhost:12351", "127.0.0.1", "127.0.0.1:0", "224.0.0.1:5000", "255.255.255.255:9", "x:y"):
        with pytest.raises(RetargetkitError, match="--to"):
            parse_address(bad)


def test_replay_command_streams_a_bvh(tmp_path):
    path = tmp_path / "clip.bvh"
    write_bvh(synthetic_motion(n=10, fps=50.0), path)
    src = MocopiSource(port=0, timeout=2.0)
    try:
        host, port = src.address
        proc = run_cli("mocopi-replay", str(path), "--to", f"{host}:{port}", "--rate", "100", "--loop",
                       "--duration", "0.5", timeout=30)
        assert proc.returncode == 0, proc.stderr
        assert "unauthenticated" in proc.stderr and "sent 50 frames" in proc.stderr
        s = settle(src, 51)
        seqs = [f.seq for f in drain(src)]
        assert seqs == list(range(1, 51)) and s["definitions"] == 1 and s["lost"] == 0
    finally:
        src.close()


def test_replay_layouts_current_and_old():
    """The current app's frames: float32 ``time`` seconds and a 6-byte ``tmcd`` (1605 bytes for 27 bones);
    the old layout: ``time`` 0 and no ``tmcd`` (1591 bytes, as the captured sample)."""
    m = synthetic_motion(n=4)
    cur, old = MocopiReplay(m, rate=50.0), MocopiReplay(m, rate=50.0, layout="old")
    frames = [P.decode(cur.frame_datagram(i, i + 1, T0)) for i in range(3)]
    assert [len(cur.frame_datagram(i, i + 1, T0)) for i in range(3)] == [1605] * 3
    assert [round(f.time_as_float32(), 6) for f in frames] == [0.02, 0.04, 0.06]
    assert all(dict(f.extra).keys() == {"tmcd"} and len(dict(f.extra)["tmcd"]) == 6 for f in frames)
    assert dict(frames[1].extra)["tmcd"] == bytes([0, 0, 0, 2, 50, 0])  # 00:00:00 frame 2 at 50 Hz
    raw_old = old.frame_datagram(0, 1, T0)
    assert len(raw_old) == 1591 and P.decode(raw_old).time == 0 and P.decode(raw_old).extra == ()
    with pytest.raises(RetargetkitError, match="--layout"):
        MocopiReplay(m, layout="new")


def test_replay_command_refuses_a_non_mocopi_bvh(tmp_path, capsys):
    from retargetkit.cli.main import main

    sk = Skeleton(("Hips", "Spine"), (-1, 0), np.array([[0, 90, 0], [0, 10, 0]]), "cm")
    path = tmp_path / "other.bvh"
    write_bvh(Motion(sk, rot.identity((3, 2)), np.zeros((3, 3)), 30.0), path)
    assert main(["mocopi-replay", str(path), "--to", "127.0.0.1:12351"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "not a mocopi skeleton" in err and str(path) in err
    assert main(["mocopi-replay", str(path), "--to", "localhost:12351"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "IPv4" in err
