"""The tick waits on nothing slow: sinks behind bounded queues, retargeters with a deadline, and the
CLI's logging (one line on the terminal, the traceback in the log file). Real loop, real UDP on loopback."""

from __future__ import annotations

import json
import socket
import threading
import time

import numpy as np
import pytest

from retargetkit.formats.bvh import read_bvh
from retargetkit.live.safety import SafetyConfig, SafetyFilter
from retargetkit.live.teleop import ReplayAsLive, TeleopLoop
from retargetkit.retargeter import Retargeter
from retargetkit.sink import RobotSink

from conftest import DEMO_BVH as DEMO
from conftest import demo_source

TICK_MS = 40.0
JOINT = 3  # the joint the counting retargeter moves (an arm joint of Torobo)


class Counting(Retargeter):
    """Target ``n``: home with joint ``JOINT`` at ``n`` mrad; step number ``slow_at`` takes ``slow_s``."""

    def __init__(self, robot, human, slow_at: int | None = None, slow_s: float = 0.0):
        super().__init__(robot, human)
        self.slow_at, self.slow_s = slow_at, slow_s

    def reset(self, q0=None):
        self.n = 0

    def step(self, motion):
        self.n += 1
        if self.n == self.slow_at:
            time.sleep(self.slow_s)
        q = self.robot.home.copy()
        q[JOINT] = self.n * 1e-3
        return q


class Recorder(RobotSink):
    def __init__(self, sleep: float = 0.0):
        self.sleep = sleep
        self.seqs: list[int] = []
        self.q: list[np.ndarray] = []

    def send(self, name, command):
        if self.sleep:
            time.sleep(self.sleep)  # slower than a tick
        self.seqs.append(command.seq)
        self.q.append(command.q.copy())


class UDPReader:
    """Reads the udp sink's datagrams on a loopback port, on a thread."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.seqs: list[int] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                continue
            self.seqs.append(json.loads(data)["seq"])

    def close(self):
        time.sleep(0.2)  # the last datagrams
        self._stop.set()
        self._thread.join(timeout=2)
        self.sock.close()


def run_loop(robot, retargeter, sinks, seconds: float, **kw):
    source = ReplayAsLive(demo_source(), rate=100.0, loop=True)  # a fresh frame for every tick
    loop = TeleopLoop(source, robot, {"r": retargeter}, sinks, {"r": SafetyFilter(robot, SafetyConfig(enabled=False))},
                      rate=1000.0 / TICK_MS, **kw)
    try:
        return loop.run(duration=seconds)
    finally:
        source.close()


def test_a_slow_sink_does_not_stretch_the_period_and_its_drops_are_counted(robot):
    from retargetkit_udp import UDPCommandSink

    slow = Recorder(sleep=0.1)  # 2.5 ticks per command
    reader = UDPReader()
    try:
        summary = run_loop(robot, Counting(robot, read_bvh(DEMO).skeleton),
                           [slow, UDPCommandSink("127.0.0.1", reader.port)], seconds=3.0, sink_queue=4)
    finally:
        reader.close()
    n = summary["commands"]
    assert n >= 70 and abs(summary["command_rate_hz"] - 25.0) <= 0.5, summary
    assert summary["period_ms_p99"] <= TICK_MS + 5.0, summary  # the slow sink sends 10 a second
    slow_stats, udp_stats = summary["sinks"]["sink Recorder"], summary["sinks"]["sink UDPCommandSink"]
    assert slow_stats["queued"] == n and slow_stats["dropped"] >= n // 2, slow_stats
    assert slow_stats["done"] + slow_stats["dropped"] == n and len(slow.seqs) == slow_stats["done"]
    assert slow.seqs == sorted(slow.seqs) and slow.seqs[-1] == n - 1  # the oldest are dropped, the newest kept
    # the other sink, on its own thread, got every command in time
    assert udp_stats == {"queued": n, "done": n, "dropped": 0, "failed": 0, "queue": 4}
    assert reader.seqs == list(range(n))
    assert summary["sink_errors"] == []


def test_a_retargeter_missing_its_deadline_holds_its_last_command(robot):
    sink = Recorder()
    # step 10 takes 70 ms: past its deadline (20 ms) on its own tick and the next one
    summary = run_loop(robot, Counting(robot, read_bvh(DEMO).skeleton, slow_at=10, slow_s=0.07), [sink],
                       seconds=2.0, step_deadline=0.5)
    misses = summary["retargeter_deadline_misses"]["r"]
    assert 2 <= misses <= 4 and summary["deadline_misses"] == misses, summary  # 2 from the slow step
    v = np.rint(np.array(sink.q)[:, JOINT] / 1e-3).astype(int)  # the step whose target each command is
    held = int(np.sum(v == 9)) - 1
    assert 2 <= held <= 3 and held <= misses, v[:16]  # step 9's command held while step 10 ran late
    after = int(np.flatnonzero(v > 9)[0])
    assert v[after] in (10, 11) and np.all(np.diff(v) >= 0), v[:after + 5]  # then step 10's target, or a fresher one
    assert summary["period_ms_p99"] <= TICK_MS + 5.0, summary  # the slow step did not stretch the ticks
    assert summary["overruns"] == 0


class Failing(RobotSink):
    def send(self, name, command):
        raise OSError("network is unreachable")


def test_a_sink_whose_send_raises_is_counted_and_reported_and_the_run_goes_on(robot):
    other = Recorder()
    summary = run_loop(robot, Counting(robot, read_bvh(DEMO).skeleton), [Failing(), other], seconds=1.0)
    n = summary["commands"]
    assert summary["sinks"]["sink Failing"]["failed"] == n and len(other.seqs) == n
    assert summary["sink_errors"] == [f"sink Failing failed {n} of {n} calls (first: OSError: network is unreachable)"]


# -- the command line's logging -------------------------------------------------------------------

class Raising(Retargeter):
    def reset(self, q0=None):
        pass

    def step(self, motion):
        raise ValueError("no solution for this frame")


@pytest.fixture
def raising_teleop(tmp_path):
    """``main([... "teleop", pipeline ...])`` in this process, with a retargeter plugin that always raises
    and a files sink in ``tmp_path/out``."""
    from retargetkit import registry
    from retargetkit.cli.main import main
    from retargetkit.hookspecs import hookimpl
    from retargetkit.plugins import get_plugin_manager
    from retargetkit.registry import reset_plugins

    class Plugin:
        @staticmethod
        @hookimpl
        def retargetkit_register_retargeters(register):
            register("raising", lambda config, context: Raising(context.robot, context.human))

    reset_plugins()
    get_plugin_manager().register(Plugin(), name="zz_raising")
    registry.reset()
    p = tmp_path / "teleop.yaml"
    p.write_text(f"source: {{type: bvh, path: {DEMO}}}\nrobot: torobo\nretargeters: [{{type: raising}}]\n"
                 f"teleop: {{rate: 25, max_failures: 3}}\nsinks: [{{type: files, dir: {tmp_path / 'out'}}}]\n")
    yield lambda *flags: main([*flags, "teleop", str(p), "--duration", "1.0", "--no-record"])
    reset_plugins()


def test_the_traceback_goes_to_the_log_file_and_one_line_to_the_terminal(tmp_path, raising_teleop, capsys):
    code = raising_teleop()
    err = capsys.readouterr().err
    assert code == 1
    log = (tmp_path / "out" / "retargetkit.log").read_text()
    assert "Traceback (most recent call last)" in log and "ValueError: no solution for this frame" in log
    assert "Traceback" not in err
    failed = [line for line in err.splitlines() if "failed on input frame" in line]
    assert len(failed) == 1 and failed[0].startswith("live.teleop: error: retargeter 'raising' failed"), err
    assert failed[0].endswith(f"(traceback in {tmp_path / 'out' / 'retargetkit.log'})")
    assert [line for line in err.splitlines() if line.startswith("error:")] == [
        "error: retargeter 'raising' failed 3 times in a row (last: ValueError: no solution for this frame); "
        "its robot is held"]


def test_v_shows_info_and_q_only_errors(tmp_path, raising_teleop, capsys):
    assert raising_teleop("-v") == 1
    verbose = capsys.readouterr().err.splitlines()
    assert any(line.startswith("live.safety: safety watchdog_home") for line in verbose), verbose
    assert raising_teleop("-q") == 1
    quiet = capsys.readouterr().err.splitlines()
    assert quiet and all(line.startswith("error:") or ": error: " in line for line in quiet), quiet
    assert not any(line.startswith("commands ") for line in quiet)  # -q: no status line either
    log = (tmp_path / "out" / "retargetkit.log").read_text()
    assert log.count("Traceback (most recent call last)") == 2  # both runs, appended


def test_an_unexpected_error_is_one_line_and_its_traceback_is_logged(tmp_path, capsys):
    from retargetkit import registry
    from retargetkit.cli.main import main
    from retargetkit.hookspecs import hookimpl
    from retargetkit.plugins import get_plugin_manager
    from retargetkit.registry import reset_plugins

    def boom(args):
        return 1 // 0

    class Plugin:
        @staticmethod
        @hookimpl
        def retargetkit_register_commands(subparsers):
            subparsers.add_parser("boom").set_defaults(func=boom)

    reset_plugins()
    get_plugin_manager().register(Plugin(), name="zz_boom")
    registry.reset()
    try:
        code = main(["boom", "--log", str(tmp_path / "x.log")])
    finally:
        reset_plugins()
    err = capsys.readouterr().err.splitlines()
    assert code == 1
    assert err == [f"error: unexpected ZeroDivisionError: integer division or modulo by zero (traceback in "
                   f"{tmp_path / 'x.log'})"], err
    log = (tmp_path / "x.log").read_text()
    assert "Traceback (most recent call last)" in log and "return 1 // 0" in log
