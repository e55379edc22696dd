"""The contract suite (retargetkit.testing) on the built-in plugins, and on a third party's.

Each built-in retargeter, sink and live source passes its contract with real solvers, real
MuJoCo and real UDP sockets on loopback; a plugin that breaks a contract fails it with a
line that says which.
"""

from __future__ import annotations

import pytest

from retargetkit.retargeter import Retargeter
from retargetkit.source import LiveSource, MotionSource, SourceFrame
from retargetkit.testing import ContractError, check_live_source, check_retargeter, check_sink, demo_motion


@pytest.mark.parametrize("name", ["mink", "placo", "gan"])
def test_builtin_retargeters_pass(name):
    report = check_retargeter(name, "torobo", seconds=3.0)
    assert report.ok and report.numbers["ms_per_frame"] > 0


def test_files_sink_passes(tmp_path):
    check_sink("files", "torobo", {"type": "files", "dir": str(tmp_path / "out")})


def test_mujoco_sink_passes(tmp_path):
    check_sink("mujoco", "torobo", {"type": "mujoco", "render": str(tmp_path / "render.mp4")})


def test_udp_sink_passes_to_a_real_receiver():
    import socket

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    try:
        check_sink("udp", "torobo", {"type": "udp", "to": f"127.0.0.1:{rx.getsockname()[1]}"})
        got = 0
        while True:
            try:
                rx.recvfrom(65536)
                got += 1
            except socket.timeout:
                break
        assert got >= 10  # the ten live commands arrived
    finally:
        rx.close()


def _mocopi_feed(source, motion):
    from retargetkit_mocopi.sender import MocopiReplay, MocopiSender

    replay = MocopiReplay(motion, rate=50.0)
    with MocopiSender(*source.address) as s:
        s.send(replay.definition_datagram())
        for i in range(motion.n_frames):
            s.send(replay.frame_datagram(i, i + 1, 1000.0 + i / 50.0))


def test_mocopi_source_passes_on_loopback():
    from retargetkit_mocopi.source import MocopiSource

    report = check_live_source(lambda: MocopiSource(port=0, timeout=2.0), _mocopi_feed)
    assert report.ok


class FramesOnly(MotionSource):
    """A third-party live source that implements only the documented frames()."""

    live = True

    def __init__(self):
        import queue

        self.q: "queue.Queue" = queue.Queue()
        self._sk = demo_motion(0.1).skeleton
        self._closed = False

    @property
    def skeleton(self):
        return self._sk

    def frames(self):
        import queue

        seq = 0
        while not self._closed:
            try:
                m = self.q.get(timeout=0.05)
            except queue.Empty:
                continue
            seq += 1
            yield SourceFrame(m, seq, 0.0)

    def close(self):
        self._closed = True


def _queue_feed(source, motion, period: float = 0.0):
    import time

    for t in range(motion.n_frames):
        source.q.put(motion.slice(t, t + 1))
        time.sleep(period)


def test_a_frames_only_source_is_adapted_and_passes():
    report = check_live_source(FramesOnly, _queue_feed)
    assert report.ok
    assert "adapted by as_live" in report.checks[0].detail


def test_teleop_runs_from_a_frames_only_source():
    """It used to crash the loop, which probed for latest()/drain() with hasattr."""
    import threading

    from retargetkit import registry
    from retargetkit.context import BuildContext
    from retargetkit.robots.bundle import get_robot
    from retargetkit.live.safety import SafetyConfig, SafetyFilter
    from retargetkit.live.teleop import TeleopLoop

    robot = get_robot("torobo")
    src = FramesOnly()
    motion = demo_motion(2.0)
    rt = registry.build("retargeter", "placo", {"type": "placo"}, BuildContext(robot=robot, human=src.skeleton))
    loop = TeleopLoop(src, robot, {"placo": rt}, [], {"placo": SafetyFilter(robot, SafetyConfig())}, rate=25.0)
    feeder = threading.Thread(target=_queue_feed, args=(src, motion.resample(25.0), 0.04), daemon=True)
    feeder.start()
    out = loop.run(duration=1.5)
    loop.source.close()
    assert isinstance(loop.source, LiveSource)
    assert out["commands"] > 20 and out["inputs_used"] > 10


class NaNRetargeter(Retargeter):
    """Breaks the contract: joint values outside the range."""

    def reset(self, q0=None):
        pass

    def step(self, motion):
        return self.robot.joint_ranges[:, 1] + 1.0


def test_a_broken_retargeter_fails_with_the_reason():
    with pytest.raises(ContractError, match="outside the joint range"):
        check_retargeter(lambda cfg, ctx: NaNRetargeter(ctx.robot, ctx.human), "torobo", seconds=1.0)
    report = check_retargeter(lambda cfg, ctx: NaNRetargeter(ctx.robot, ctx.human), "torobo", seconds=1.0, strict=False)
    assert not report.ok and any("outside the joint range" in c.detail for c in report.failures)


def test_a_sink_whose_metrics_are_not_a_mapping_fails_with_the_reason(tmp_path):
    from retargetkit.sink import RobotSink

    class ListMetrics(RobotSink):
        def metrics(self, result):
            return [1.0]

    with pytest.raises(ContractError, match=r"metrics\(\) returned list, not a mapping"):
        check_sink(lambda cfg, ctx: ListMetrics(), "torobo", seconds=1.0)
    report = check_sink(lambda cfg, ctx: RobotSink(), "torobo", seconds=1.0)  # the old ABC alone: no metrics
    assert report.ok
