"""Faults on loopback, through the whole live loop: mocopi UDP -> teleop -> safety.

Each fault runs the real loop (real sockets, real mink) for a few seconds:
the loop never dies, commands stay within the joint limits, and the fault is
counted where it belongs (source counters or safety interventions).
"""

from __future__ import annotations

import random
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from retargetkit import registry
from retargetkit.formats.bvh import read_bvh
from retargetkit.context import BuildContext
from retargetkit.humans.profiles import with_profile
from retargetkit.robots.bundle import get_robot
from retargetkit.live.safety import SafetyConfig, SafetyFilter
from retargetkit.sink import RobotSink
from retargetkit.live.teleop import TeleopLoop

P = pytest.importorskip("retargetkit_mocopi.protocol")
from retargetkit_mocopi.sender import MocopiReplay  # noqa: E402
from retargetkit_mocopi.source import MocopiSource  # noqa: E402

DEMO = Path(__file__).resolve().parents[1] / "retargetkit" / "data" / "demo.bvh"
RATE = 50.0


class Recorder(RobotSink):
    def __init__(self):
        self.q = []

    def send(self, name, command):
        self.q.append(command.q.copy())


def feeder(replay: MocopiReplay, port: int, fault: str, stop: threading.Event, duration: float) -> None:
    rng = random.Random(7)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other = None
    if fault == "not_allowed":
        other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        other.bind(("127.0.0.2", 0))
    dest = ("127.0.0.1", port)
    sock.sendto(replay.definition_datagram(), dest)
    t0 = time.monotonic()
    i = 0
    held: bytes | None = None
    while not stop.is_set() and time.monotonic() - t0 < duration:
        t = time.monotonic() - t0
        data = replay.frame_datagram(i % replay.n_frames, i + 1, time.time())
        if fault == "pause" and 1.5 <= t < 3.5:
            pass  # the sender stops for 2 s
        elif fault == "loss" and rng.random() < 0.2:
            pass
        elif fault == "reorder" and held is None and rng.random() < 0.3:
            held = data  # send it after the next one
        else:
            sock.sendto(data, dest)
            if held is not None:
                sock.sendto(held, dest)
                held = None
            if fault == "duplicate" and rng.random() < 0.3:
                sock.sendto(data, dest)
            if fault == "garbage" and rng.random() < 0.3:
                junk = data[: rng.randrange(1, len(data))] if rng.random() < 0.5 else bytes(rng.randrange(256) for _ in range(64))
                sock.sendto(junk, dest)
            if fault == "other_bones" and i == 60:
                d = replay.definition
                d26 = P.SkeletonDefinition(d.bone_ids[:26], d.parents[:26], d.transforms[:26], d.header, d.sender)
                sock.sendto(P.encode(d26), dest)
            if other is not None and i % 5 == 0:
                other.sendto(replay.frame_datagram(0, 10_000 + i, time.time()), dest)
        i += 1
        time.sleep(max(0.0, t0 + i / RATE - time.monotonic()))
    sock.close()
    if other is not None:
        other.close()


@pytest.fixture(scope="module")
def setup():
    robot = get_robot("torobo")
    motion = read_bvh(DEMO)
    motion = motion.with_skeleton(with_profile(motion.skeleton, "mocopi"))
    return robot, MocopiReplay(motion, rate=RATE)


@pytest.mark.parametrize("fault", ["loss", "reorder", "duplicate", "garbage", "other_bones", "pause", "not_allowed"])
def test_fault(setup, fault):
    robot, replay = setup
    source = MocopiSource(bind="127.0.0.1", port=0, allow=["127.0.0.1"], timeout=5.0)
    stop = threading.Event()
    duration = 5.5 if fault == "pause" else 3.0
    th = threading.Thread(target=feeder, args=(replay, source.address[1], fault, stop, duration), daemon=True)
    th.start()
    try:
        human = source.wait_for_skeleton(5.0)
        retargeter = registry.build("retargeter", "mink", {"type": "mink"}, BuildContext(robot=robot, human=human))
        sink = Recorder()
        safety = SafetyFilter(robot, SafetyConfig(watchdog_s=0.25, hold_s=5.0))
        loop = TeleopLoop(source, robot, {"mink": retargeter}, [sink], {"mink": safety}, rate=25.0)
        summary = loop.run(duration=duration + 0.5)
    finally:
        stop.set()
        th.join(timeout=2)
        source.close()
    st = summary["source"]
    q = np.array(sink.q)
    assert len(q) >= 25 * duration * 0.9
    assert np.all(q >= robot.joint_ranges[:, 0]) and np.all(q <= robot.joint_ranges[:, 1])
    assert np.all(np.isfinite(q))
    sa = summary["safety"]["mink"]
    expected = {"loss": ("lost", st), "reorder": ("late", st), "duplicate": ("duplicates", st),
                "garbage": ("malformed", st), "other_bones": ("rejected_definitions", st),
                "not_allowed": ("dropped_not_allowed", st), "pause": ("watchdog_hold", sa)}
    key, table = expected[fault]
    assert table.get(key, 0) > 0, (key, table)
    if fault == "pause":
        assert sa.get("watchdog_resumed", 0) >= 1  # held, then followed the operator again
    assert st["accepted"] > RATE * (duration - (2 if fault == "pause" else 0)) * 0.5
