"""Fuzzing the VMC decoder: whatever the bytes, ``VMCDecoder.feed`` returns a frame or None, or raises
``VMCProtocolError`` -- never another exception, never a hang (a hard deadline per example).

Inputs: random bytes, valid packets mutated (bytes flipped, cut, inserted, size fields made huge),
OSC messages of the VMC addresses with arguments of any type and value (NaN, inf, huge, strings, blobs,
booleans, wrong counts), bundles nested to any depth, and sequences of packets into one decoder.
``RETARGETKIT_FUZZ_EXAMPLES=N`` sets the examples per test.
"""

from __future__ import annotations

import math
import os
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("pythonosc")
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder  # noqa: E402
from pythonosc.osc_message import OscMessage  # noqa: E402
from pythonosc.osc_message_builder import OscMessageBuilder  # noqa: E402

from retargetkit.formats.bvh import read_bvh  # noqa: E402
from retargetkit.humans.profiles import profile_motion  # noqa: E402
from retargetkit_vmc.protocol import BODY_BONES, VMCDecoder, VMCFrame, VMCProtocolError  # noqa: E402
from retargetkit_vmc.sender import VMCReplay  # noqa: E402

from conftest import DEMO_BVH  # noqa: E402
from fuzzing import hard_deadline  # noqa: E402

MAX_EXAMPLES = int(os.environ.get("RETARGETKIT_FUZZ_EXAMPLES", "300"))
SETTINGS = settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
ADDRESSES = ["/VMC/Ext/Root/Pos", "/VMC/Ext/Bone/Pos", "/VMC/Ext/OK", "/VMC/Ext/T", "/VMC/Ext/Blend/Val",
             "/VMC/Ext/Hmd/Pos", "/", "/VMC/Ext/Bone/Pos/extra"]


def _valid_packets() -> list[bytes]:
    replay = VMCReplay(profile_motion(read_bvh(DEMO_BVH)).slice(0, 40), rate=30.0)
    return [replay.frame_datagram(i) for i in (0, 7, 19)] + replay.bone_messages(3)[:4]


VALID = _valid_packets()


def check(packets: list[bytes], decoder: VMCDecoder | None = None) -> None:
    dec = decoder or VMCDecoder()
    with hard_deadline(10.0):
        for p in packets:
            try:
                out = dec.feed(p)
            except VMCProtocolError as e:
                assert str(e) and "\n" not in str(e)
                continue
            assert out is None or isinstance(out, VMCFrame)
            if out is not None:
                assert set(out.bones) <= set(BODY_BONES)
                for pose in list(out.bones.values()) + ([out.root] if out.root is not None else []):
                    assert np.all(np.isfinite(pose.position)) and np.all(np.abs(pose.position) <= 1e4)
                    assert abs(np.linalg.norm(pose.rotation) - 1.0) < 1e-9
                assert out.time is None or math.isfinite(out.time)


def test_valid_packets_decode():
    f = VMCDecoder().feed(VALID[0])
    assert f is not None and len(f.bones) == len(BODY_BONES) and f.time == 0.0


@SETTINGS
@given(st.lists(st.binary(max_size=300), min_size=1, max_size=4))
def test_fuzz_random_bytes(packets):
    check(packets)


@SETTINGS
@given(st.lists(st.binary(max_size=64), min_size=1, max_size=3).map(lambda xs: [b"#bundle\0" + x for x in xs]
                                                                  + [b"/VMC/Ext/" + x for x in xs]))
def test_fuzz_random_bytes_behind_valid_headers(packets):
    check(packets)


@SETTINGS
@given(st.data())
def test_fuzz_mutated_valid_packets(data):
    base = bytearray(data.draw(st.sampled_from(VALID), label="packet"))
    for _ in range(data.draw(st.integers(1, 8), label="n")):
        if not base:
            break
        i = data.draw(st.integers(0, len(base) - 1), label="at")
        kind = data.draw(st.sampled_from(["flip", "cut", "insert", "size", "nan", "delete4"]), label="kind")
        if kind == "flip":
            base[i] ^= 1 << data.draw(st.integers(0, 7))
        elif kind == "cut":
            del base[i:]
        elif kind == "insert":
            base[i:i] = data.draw(st.binary(min_size=1, max_size=8))
        elif kind == "size":  # a 4-byte field made huge, negative or zero
            base[i:i + 4] = struct.pack(">i", data.draw(st.sampled_from([2**31 - 1, -1, 0, 4, 65536, -2**31])))
        elif kind == "nan":
            base[i:i + 4] = struct.pack(">f", data.draw(st.sampled_from([math.nan, math.inf, -math.inf, 3e38])))
        else:
            del base[i:i + 4]
    check([bytes(base), VALID[1]])


ARG = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32), st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-2**31, 2**31 - 1), st.sampled_from(BODY_BONES + ("root", "LeftEye", "", "Hips\x00x")),
    st.text(max_size=20), st.booleans(), st.none(), st.binary(max_size=16),
)


def _message(address: str, args: list) -> bytes | None:
    b = OscMessageBuilder(address)
    for a in args:
        if isinstance(a, float):
            b.add_arg(a, OscMessageBuilder.ARG_TYPE_DOUBLE if abs(a) > 3e38 else OscMessageBuilder.ARG_TYPE_FLOAT)
        else:
            b.add_arg(a)
    try:
        return b.build().dgram
    except Exception:  # python-osc cannot encode it (e.g. a NUL in a string): not a packet to test
        return None


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(ADDRESSES), st.lists(ARG, max_size=16)), min_size=1, max_size=6),
       st.booleans())
def test_fuzz_wrong_argument_types_and_values(messages, as_bundle):
    encoded = [m for m in (_message(a, args) for a, args in messages) if m is not None]
    if not encoded:
        return
    if as_bundle:
        b = OscBundleBuilder(IMMEDIATELY)
        for m in encoded:
            b.add_content(OscMessage(m))
        check([b.build().dgram])
    else:
        check(encoded)


@SETTINGS
@given(st.integers(0, 200), st.integers(0, 3))
def test_fuzz_nesting_and_counts(depth, extra):
    packet = VALID[3]
    for _ in range(depth):
        packet = b"#bundle\0" + b"\0" * 7 + b"\x01" + struct.pack(">i", len(packet) + extra * 4) + packet
    check([packet])


def test_huge_packets_are_refused_quickly():
    with hard_deadline(10.0):
        many = b"#bundle\0" + b"\0" * 7 + b"\x01" + (struct.pack(">i", 8) + b"/\0\0\0,\0\0\0") * 5000
        with pytest.raises(VMCProtocolError):
            VMCDecoder().feed(many)
        with pytest.raises(VMCProtocolError):
            VMCDecoder().feed(b"/" + b"\0" * 70000 + b"\0" * 1)
        blob = b"/VMC/Ext/T\0\0,b\0\0" + struct.pack(">i", 2**31 - 1)
        with pytest.raises(VMCProtocolError):
            VMCDecoder().feed(blob)
