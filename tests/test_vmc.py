"""The vmc source, its decoder, the axis conversion and `retargetkit vmc-replay`, on real loopback UDP.

Packets are built with python-osc's own builders (independent of the plugin's sender), and the
end-to-end test drives `retargetkit teleop` with `retargetkit vmc-replay` in real subprocesses.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("pythonosc")
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder  # noqa: E402
from pythonosc.osc_message_builder import OscMessageBuilder  # noqa: E402

from retargetkit import registry  # noqa: E402
from retargetkit.errors import SourceNotReady  # noqa: E402
from retargetkit.formats.bvh import read_bvh  # noqa: E402
from retargetkit.humans.profiles import detect_profile, profile_motion  # noqa: E402
from retargetkit.kinematics import rotations as rot  # noqa: E402
from retargetkit.testing import check_live_source  # noqa: E402
from retargetkit_vmc.convert import rh_to_unity_rotation, unity_to_rh_position, unity_to_rh_rotation  # noqa: E402
from retargetkit_vmc.protocol import BODY_BONES, VMCDecoder, VMCProtocolError, decode  # noqa: E402
from retargetkit_vmc.sender import VMCReplay  # noqa: E402
from retargetkit_vmc.source import VMCSource  # noqa: E402

from conftest import DEMO_BVH, free_udp_port, run_cli  # noqa: E402

S45 = math.sqrt(0.5)
#: A T-pose avatar in Unity's axes (left-handed, Y up, facing +Z: its left side is -X), local positions (m).
TPOSE = {
    "Hips": (0, 0.9, 0), "Spine": (0, 0.1, 0), "Chest": (0, 0.1, 0), "UpperChest": (0, 0.1, 0),
    "Neck": (0, 0.1, 0), "Head": (0, 0.1, 0),
    "LeftShoulder": (-0.05, 0.05, 0), "LeftUpperArm": (-0.1, 0, 0), "LeftLowerArm": (-0.25, 0, 0),
    "LeftHand": (-0.25, 0, 0),
    "RightShoulder": (0.05, 0.05, 0), "RightUpperArm": (0.1, 0, 0), "RightLowerArm": (0.25, 0, 0),
    "RightHand": (0.25, 0, 0),
    "LeftUpperLeg": (-0.1, -0.05, 0), "LeftLowerLeg": (0, -0.4, 0), "LeftFoot": (0, -0.4, 0),
    "LeftToes": (0, -0.05, 0.1),
    "RightUpperLeg": (0.1, -0.05, 0), "RightLowerLeg": (0, -0.4, 0), "RightFoot": (0, -0.4, 0),
    "RightToes": (0, -0.05, 0.1),
}
IDENTITY = (0.0, 0.0, 0.0, 1.0)


def msg(address: str, *args) -> bytes:
    b = OscMessageBuilder(address)
    for a in args:
        b.add_arg(a)
    return b.build().dgram


def bone(name: str, pos=None, q=IDENTITY) -> bytes:
    p = TPOSE[name] if pos is None else pos
    return msg("/VMC/Ext/Bone/Pos", name, *map(float, p), *map(float, q))


def bundle_of(parts: list[bytes]) -> bytes:
    from pythonosc.osc_message import OscMessage

    b = OscBundleBuilder(IMMEDIATELY)
    for p in parts:
        b.add_content(OscMessage(p))
    return b.build().dgram


def frame(t: float | None, rotations: dict | None = None, leave_out=(), root_q=IDENTITY, root_p=(0, 0, 0)) -> bytes:
    rotations = rotations or {}
    parts = [msg("/VMC/Ext/OK", 1, 3, 0, 1)]
    if t is not None:
        parts.append(msg("/VMC/Ext/T", float(t)))
    parts.append(msg("/VMC/Ext/Root/Pos", "root", *map(float, root_p), *map(float, root_q)))
    parts += [bone(n, q=rotations.get(n, IDENTITY)) for n in TPOSE if n not in leave_out]
    return bundle_of(parts)


def positions_of(source_frame) -> dict[str, np.ndarray]:
    m = source_frame.motion
    p = m.positions()[0]
    return {n: p[j] for j, n in enumerate(m.skeleton.names)}


def wait_received(src: VMCSource, n: int, timeout: float = 5.0) -> dict:
    t_end = time.monotonic() + timeout
    while src.stats()["received"] < n and time.monotonic() < t_end:
        time.sleep(0.005)
    return src.stats()


@pytest.fixture
def source():
    src = VMCSource(bind="127.0.0.1", port=0, allow=["127.0.0.1"], timeout=5.0)
    yield src
    src.close()


@pytest.fixture
def sock():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield s
    s.close()


# -- the axis conversion ------------------------------------------------------------------------
def test_mirror_conversion_is_the_same_rotation_in_the_mirror():
    rng = np.random.default_rng(0)
    q_unity = rot.normalize(rng.normal(size=(200, 4)))[:, [1, 2, 3, 0]]  # x y z w
    v = rng.normal(size=(200, 3))
    q_wxyz_unity = q_unity[:, [3, 0, 1, 2]]
    # rotate in Unity's axes, then mirror == mirror, then rotate with the converted quaternion
    lhs = unity_to_rh_position(rot.rotate(q_wxyz_unity, v))
    rhs = rot.rotate(unity_to_rh_rotation(q_unity), unity_to_rh_position(v))
    assert np.allclose(lhs, rhs, atol=1e-12)
    assert np.allclose(rh_to_unity_rotation(unity_to_rh_rotation(q_unity)), q_unity)


def test_known_pose_left_arm_raised_and_facing(source, sock):
    """Unity: the left arm points to -X; a -90 deg turn about Unity's Z raises it (v' = q v q* in Unity's
    numbers). Right-handed: the left arm points to +X, the raised hand is straight above the shoulder."""
    raise_left = (0.0, 0.0, -S45, S45)
    sock.sendto(frame(0.0), source.address)
    sock.sendto(frame(0.1, {"LeftUpperArm": raise_left}), source.address)
    turn = (0.0, S45, 0.0, S45)  # +90 deg about Unity's Y: the avatar then faces Unity's +X (right-handed -X)
    sock.sendto(frame(0.2, root_q=turn, root_p=(1.0, 0.0, 2.0)), source.address)
    sk = source.wait_for_skeleton(5.0)
    assert sk.profile == "vmc" and sk.units == "m" and sk.up == "Y" and sk.forward == "Z"
    wait_received(source, 3)
    f0, f1, f2 = source.drain()
    p0, p1, p2 = positions_of(f0), positions_of(f1), positions_of(f2)
    assert np.allclose(p0["LeftHand"], [0.65, 1.25, 0.0], atol=1e-6)
    assert np.allclose(p0["RightHand"], [-0.65, 1.25, 0.0], atol=1e-6)
    assert np.allclose(p0["LeftToes"], [0.1, 0.0, 0.1], atol=1e-6)  # toes forward (+Z), left foot on +X
    left, up = p0["LeftUpperArm"] - p0["RightUpperArm"], p0["Head"] - p0["Hips"]
    assert np.allclose(np.cross(left, up) / np.linalg.norm(np.cross(left, up)), [0, 0, 1], atol=1e-6)  # facing +Z
    assert np.allclose(p1["LeftHand"], p1["LeftUpperArm"] + [0.0, 0.5, 0.0], atol=1e-6)
    assert np.allclose(p1["RightHand"], p0["RightHand"], atol=1e-6)
    left, up = p2["LeftUpperArm"] - p2["RightUpperArm"], p2["Head"] - p2["Hips"]
    fwd = np.cross(left, up) / np.linalg.norm(np.cross(left, up))
    assert np.allclose(fwd, [-1, 0, 0], atol=1e-6)
    assert np.allclose(p2["Hips"], [-1.0, 0.9, 2.0], atol=1e-6)


def test_replay_round_trip_positions_are_the_bvh_ones():
    motion = profile_motion(read_bvh(DEMO_BVH))
    replay = VMCReplay(motion, rate=30.0)
    src = replay.motion
    P = src.positions() * src.skeleton.scale_to_m
    dec = VMCDecoder()
    from retargetkit_vmc.convert import HeldPose, pose_to_motion, skeleton_from_pose

    held = HeldPose.empty()
    sk = None
    worst = 0.0
    for i in range(0, replay.n_frames, 10):
        f = dec.feed(replay.frame_datagram(i))
        held.update(dict(f.bones), f.root)
        sk = sk or skeleton_from_pose(held)
        Q = pose_to_motion(held, sk, 30.0).positions()[0]
        for role in ("pelvis", "chest", "head", "left_hand", "right_hand", "left_forearm", "right_foot", "left_toes"):
            worst = max(worst, float(np.abs(Q[sk.role_index(role)] - P[i, src.skeleton.role_index(role)]).max()))
    assert worst < 1e-5, worst  # float32 on the wire
    assert np.ptp(P[:, src.skeleton.role_index("left_hand")], axis=0).max() > 0.2  # the clip moves


# -- the decoder ------------------------------------------------------------------------------
def test_single_messages_accumulate_until_time_closes_the_frame():
    dec = VMCDecoder()
    assert dec.feed(bone("Hips")) is None
    assert dec.feed(bone("Head", q=(0.0, S45, 0.0, S45))) is None
    f = dec.feed(msg("/VMC/Ext/T", 1.5))
    assert f is not None and set(f.bones) == {"Hips", "Head"} and f.time == 1.5
    assert np.allclose(f.bones["Head"].rotation, (0.0, S45, 0.0, S45))
    assert dec.feed(msg("/VMC/Ext/T", 1.6)) is None  # nothing pending: no pose, no frame


def test_bundle_closes_a_frame_and_skips_what_is_not_body():
    parts = [bone("Hips"), msg("/VMC/Ext/Bone/Pos", "LeftThumbProximal", *([0.0] * 6), 1.0),
             msg("/VMC/Ext/Blend/Val", "A", 0.5), msg("/VMC/Ext/OK", 1)]
    f = decode(bundle_of(parts))
    assert set(f.bones) == {"Hips"} and f.skipped == 2 and f.ok == (1,) and f.time is None
    assert decode(bundle_of([msg("/VMC/Ext/Blend/Apply")])) is None


@pytest.mark.parametrize("bad", [
    msg("/VMC/Ext/Bone/Pos", "Hips", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),                     # 6 numbers
    msg("/VMC/Ext/Bone/Pos", 3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),                      # no name
    msg("/VMC/Ext/Bone/Pos", "Hips", "x", 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),                 # a string
    msg("/VMC/Ext/Bone/Pos", "Hips", float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),        # NaN
    msg("/VMC/Ext/Bone/Pos", "Hips", 0.0, float("inf"), 0.0, 0.0, 0.0, 0.0, 1.0),        # inf
    msg("/VMC/Ext/Bone/Pos", "Hips", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),                 # zero rotation
    msg("/VMC/Ext/Root/Pos", "root", 1e9, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),                 # huge
    msg("/VMC/Ext/T", "soon"), msg("/VMC/Ext/OK", 1.0),
    b"", b"garbage!", b"#bundle\0" + b"\0" * 8 + b"\x7f\xff\xff\xf0", b"/VMC/Ext/T\0\0,f\0\0\x01",
])
def test_refused_packets_raise_only_the_protocol_error_and_keep_the_state(bad):
    dec = VMCDecoder()
    assert dec.feed(bone("Hips")) is None
    with pytest.raises(VMCProtocolError):
        dec.feed(bundle_of([bad]) if bad.startswith(b"/VMC/Ext/Bone") else bad)
    f = dec.feed(msg("/VMC/Ext/T", 2.0))
    assert f is not None and set(f.bones) == {"Hips"}  # the refused packet changed nothing


def test_deep_nesting_is_refused():
    inner = bundle_of([bone("Hips")])
    for _ in range(20):
        size = len(inner).to_bytes(4, "big")
        inner = b"#bundle\0" + b"\0" * 7 + b"\x01" + size + inner
    with pytest.raises(VMCProtocolError, match="nested"):
        decode(inner)


# -- the source on loopback -------------------------------------------------------------------
def test_source_waits_for_the_required_bones(source, sock):
    sock.sendto(frame(0.0, leave_out=("LeftHand", "RightFoot")), source.address)
    wait_received(source, 1)
    with pytest.raises(SourceNotReady, match="LeftHand, RightFoot"):
        source.wait_for_skeleton(0.3)
    assert source.stats()["incomplete"] == 1
    sock.sendto(bundle_of([bone("LeftHand"), bone("RightFoot"), msg("/VMC/Ext/T", 0.1)]), source.address)
    sk = source.wait_for_skeleton(5.0)
    assert sk.n_joints == len(BODY_BONES) and sk.has_role("left_hand")
    wait_received(source, 2)
    (f,) = source.drain()  # the first complete frame: earlier bones held
    assert np.allclose(positions_of(f)["LeftHand"], [0.65, 1.25, 0.0], atol=1e-6)


def test_missing_bones_hold_their_last_pose(source, sock):
    raise_left = (0.0, 0.0, -S45, S45)
    sock.sendto(frame(0.0, {"LeftUpperArm": raise_left}), source.address)
    sock.sendto(frame(0.1, leave_out=("LeftUpperArm", "Neck")), source.address)
    st = wait_received(source, 2)
    f0, f1 = source.drain()
    assert st["held"] == 1 and st["accepted"] == 2
    assert np.allclose(positions_of(f1)["LeftHand"], positions_of(f0)["LeftHand"])  # still raised


def test_bones_never_sent_have_no_length(source, sock):
    sock.sendto(bundle_of([bone(n) for n in TPOSE if n not in ("UpperChest", "LeftShoulder")]
                          + [bone("Neck", pos=(0, 0.2, 0)), bone("LeftUpperArm", pos=(-0.15, 0.05, 0))]),
                source.address)
    sk = source.wait_for_skeleton(5.0)
    assert np.allclose(sk.offsets[sk.index("UpperChest")], 0) and np.allclose(sk.offsets[sk.index("LeftShoulder")], 0)
    wait_received(source, 1)
    p = positions_of(source.drain()[0])
    assert np.allclose(p["Head"], [0, 1.4, 0], atol=1e-6) and np.allclose(p["LeftHand"], [0.65, 1.15, 0], atol=1e-6)


def test_reordered_duplicate_and_restarted_frames(source, sock):
    for t in (1.0, 1.2, 1.1, 1.2, 1.3, 0.0, 0.1):
        sock.sendto(frame(t), source.address)
    st = wait_received(source, 7)
    assert (st["accepted"], st["late"], st["duplicates"], st["restarts"]) == (5, 1, 1, 1)
    seqs = [f.seq for f in source.drain()]
    assert seqs == sorted(seqs) and len(seqs) == 5


def test_garbled_packets_are_counted_and_logged_once(source, sock, caplog):
    caplog.set_level(logging.WARNING, logger="retargetkit_vmc.source")
    good = frame(0.0)
    for junk in (good[:301], b"\x00" * 40, good[:-3], msg("/VMC/Ext/T", "x")):
        sock.sendto(junk, source.address)
    sock.sendto(good, source.address)
    st = wait_received(source, 5)
    assert st["malformed"] == 4 and st["accepted"] == 1 and st["errors"] == 0 and source.running
    lines = [r for r in caplog.records if "malformed" in r.getMessage()]
    assert len(lines) == 1 and "\n" not in lines[0].getMessage()


def test_senders_not_allowed_are_dropped(source, sock):
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        other.bind(("127.0.0.2", 0))
        for t in range(3):
            other.sendto(frame(float(t)), source.address)
        sock.sendto(frame(10.0), source.address)
        st = wait_received(source, 4)
    finally:
        other.close()
    assert st["dropped_not_allowed"] == 3 and st["accepted"] == 1


def test_live_source_contract():
    replay_cache = {}

    def feed(src, motion):
        r = replay_cache.setdefault("r", VMCReplay(motion, rate=motion.fps))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            start = replay_cache.get("n", 0)
            for i in range(motion.n_frames):
                s.sendto(r.frame_datagram(i, t=(start + i) / motion.fps), src.address)
                time.sleep(0.002)
            replay_cache["n"] = start + motion.n_frames

    check_live_source(lambda: VMCSource(port=0, timeout=5.0), feed)


def test_registered_source_profile_and_extra():
    reg = registry.lookup("source", "vmc")
    assert reg.extra == ("vmc", ("pythonosc",)) and reg.missing_modules() == []
    assert "human_profile" in registry.KINDS and "vmc" in registry.all_registered("human_profile")
    from retargetkit.kinematics.skeleton import Skeleton
    from retargetkit_vmc.protocol import BODY_PARENTS

    sk = Skeleton(BODY_BONES, BODY_PARENTS, np.ones((len(BODY_BONES), 3)))
    assert detect_profile(sk).name == "vmc"  # a Unity-named BVH gets the vmc roles


def test_without_python_osc_the_plugin_loads_and_the_source_says_what_to_install():
    code = ("import sys; sys.modules['pythonosc'] = None\n"
            "from retargetkit import registry\n"
            "from retargetkit.context import BuildContext\n"
            "assert 'vmc' in registry.all_registered('source')\n"
            "try:\n"
            "    registry.build('source', 'vmc', {'type': 'vmc', 'port': 0}, BuildContext())\n"
            "except Exception as e:\n"
            "    print(type(e).__name__, e)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "RetargetkitError the vmc source needs pythonosc: pip install 'retargetkit[vmc]'"


# -- configuration and the CLI ----------------------------------------------------------------
@pytest.mark.parametrize("source_yaml, key", [
    ("{type: vmc, prot: 39539}", "source.prot"),
    ("{type: vmc, bind: 0.0.0.0}", "source.allow"),
    ("{type: vmc, bind: localhost}", "source.bind"),
    ("{type: vmc, allow: [10.0.0.300]}", "source.allow[0]"),
    ("{type: vmc, port: 70000}", "source.port"),
])
def test_bad_config_is_one_line_with_the_key(tmp_path, source_yaml, key):
    p = tmp_path / "bad.yaml"
    p.write_text(f"source: {source_yaml}\nrobot: torobo\nretargeters: [{{type: mink}}]\nsinks: []\n")
    r = run_cli("teleop", str(p), "--duration", "1", "--quiet", timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_replay_bad_arguments_are_one_line(tmp_path):
    r = run_cli("vmc-replay", str(DEMO_BVH), "--to", "localhost:39539", timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--to" in r.stderr, r.stderr
    r = run_cli("vmc-replay", str(DEMO_BVH), "--to", "127.0.0.1:9", "--loss", "2", timeout=60)
    assert r.returncode == 2 and "--loss" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_replay_cli_streams_to_a_source(source):
    r = run_cli("vmc-replay", str(DEMO_BVH), "--to", f"127.0.0.1:{source.address[1]}", "--rate", "30",
                "--duration", "1", timeout=60)
    assert r.returncode == 0, r.stderr
    st = wait_received(source, 30)
    assert st["accepted"] == 30 and st["malformed"] == 0 and st["late"] == 0
    assert "sent 30 frames" in r.stderr


# -- acceptance: vmc-replay with faults -> retargetkit teleop at 25 Hz --------------------------
def test_vmc_replay_into_teleop_under_faults(tmp_path):
    port = free_udp_port()
    out = tmp_path / "out"
    p = tmp_path / "teleop.yaml"
    p.write_text(f"""
source: {{type: vmc, bind: 127.0.0.1, port: {port}, allow: [127.0.0.1], timeout: 30}}
robot: torobo
retargeters: [{{type: mink}}]
safety: {{watchdog_s: 0.25, hold_s: 5.0}}
teleop: {{rate: 25}}
sinks: [{{type: files, dir: {out}}}]
""")
    teleop = subprocess.Popen([sys.executable, "-m", "retargetkit.cli", "teleop", str(p), "--duration", "10",
                               "--record", str(tmp_path / "rec.jsonl"), "--json", "--quiet"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.5)  # let it bind
        replay = subprocess.run([sys.executable, "-m", "retargetkit.cli", "vmc-replay", str(DEMO_BVH), "--to",
                                 f"127.0.0.1:{port}", "--rate", "30", "--loop", "--duration", "18",
                                 "--loss", "0.1", "--reorder", "0.1", "--garbage", "0.1", "--silence", "7:2",
                                 "--seed", "3"], capture_output=True, text=True, timeout=90)
        out_text, err = teleop.communicate(timeout=90)
    finally:
        if teleop.poll() is None:
            teleop.kill()
    assert replay.returncode == 0, replay.stderr
    assert teleop.returncode == 0, err
    summary = json.loads(out_text)
    (tmp_path / "summary.json").write_text(json.dumps(summary, indent=1))
    print("replay:", replay.stderr.strip().splitlines()[-1])
    print("teleop:", json.dumps({k: summary[k] for k in ("commands", "command_rate_hz", "deadline_misses",
                                                        "overruns", "inputs_used", "sinks", "source")}))
    print("safety:", json.dumps(summary["safety"]))
    assert abs(summary["command_rate_hz"] - 25.0) <= 1.0
    assert summary["commands"] >= 0.95 * 25 * 10
    # 0 lost commands: every tick's command reached the sink and was written
    (sink,) = summary["sinks"].values()
    assert sink["queued"] == sink["done"] == summary["commands"] and sink["dropped"] == sink["failed"] == 0
    with open(out / "mink" / "joints.csv") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) - 1 == summary["commands"]
    st = summary["source"]
    assert st["malformed"] > 0 and st["late"] > 0 and st["errors"] == 0
    assert st["accepted"] > 30 * 6 * 0.6  # at least ~6 s of frames less losses
    sa = summary["safety"]["mink"]
    assert sa.get("watchdog_hold", 0) >= 1 and sa.get("watchdog_resumed", 0) >= 1
    # the 2 s of silence fell inside the run: no input for ~2 s, commands every tick through it, input again after
    lines = [json.loads(line) for line in (tmp_path / "rec.jsonl").read_text().splitlines()[1:]]
    t_in = np.array([r["t"] for r in lines if r["k"] == "in"])
    t_cmd = np.array([r["t"] for r in lines if r["k"] == "cmd"])
    k = int(np.argmax(np.diff(t_in)))
    gap = (t_in[k], t_in[k + 1])
    print(f"silence seen by teleop: {gap[1] - gap[0]:.2f} s from {gap[0]:.2f} s; "
          f"{int(((t_cmd > gap[0]) & (t_cmd < gap[1])).sum())} commands sent during it")
    assert 1.8 <= gap[1] - gap[0] <= 2.6 and k + 1 < len(t_in) - 30
    assert ((t_cmd > gap[0]) & (t_cmd < gap[1])).sum() >= 0.9 * 25 * (gap[1] - gap[0])
    q = np.array([[float(x) for x in r[1:]] for r in rows[1:]])
    assert np.all(np.isfinite(q)) and np.ptp(q, axis=0).max() > 0.2  # the robot followed the operator
