"""Teleop an operator can trust: it waits for the device, surfaces retargeter and sink
failures, and never commands a self-collision (real loop, real sockets, real MuJoCo)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from retargetkit.formats.bvh import read_bvh
from retargetkit.evaluation.metrics import self_collisions
from retargetkit.retargeter import Retargeter
from retargetkit.live.safety import SafetyConfig, SafetyFilter
from retargetkit.sink import RobotSink
from retargetkit.live.teleop import ReplayAsLive, RetargeterFailure, TeleopLoop
from retargetkit.trajectory import JointTrajectory

from conftest import DEMO_BVH as DEMO
from conftest import default_sigint, demo_source, free_udp_port

# both hands deep in the torso (found by a seeded search over the arm joints; MuJoCo reports contacts)
HANDS_IN_TORSO = np.array([0.0, 0.0, 0.0, 1.353, -0.022, -1.5, 1.967, 1.553, 0.465, 1.009, 3.542, -0.132, -1.844, 2.253,
                           -0.161, 0.917, 0.594, 0.0, 0.0, 0.0])


class Recorder(RobotSink):
    def __init__(self, fail_on_close: bool = False):
        self.q: list[np.ndarray] = []
        self.closed_with: list[BaseException | None] = []
        self.fail_on_close = fail_on_close

    def send(self, name, command):
        self.q.append(command.q.copy())

    def close(self, error=None):
        self.closed_with.append(error)
        if self.fail_on_close:
            raise OSError("disk full")


class Scripted(Retargeter):
    """Moves from home into ``goal`` over ``seconds`` of input, then stays."""

    def __init__(self, robot, human, goal, seconds=2.0, fps=30.0):
        super().__init__(robot, human)
        self.goal, self.n = goal, seconds * fps

    def reset(self, q0=None):
        self.i = 0

    def step(self, motion):
        self.i += 1
        a = min(1.0, self.i / self.n)
        return (1 - a) * self.robot.home + a * self.goal


class Raising(Retargeter):
    def reset(self, q0=None):
        pass

    def step(self, motion):
        raise ValueError("no solution for this frame")


def run_loop(robot, retargeter, seconds=4.0, sink=None, safety=None, max_failures=10):
    source = ReplayAsLive(demo_source(), loop=True)
    sink = sink or Recorder()
    f = SafetyFilter(robot, safety)
    loop = TeleopLoop(source, robot, {"r": retargeter}, [sink], {"r": f}, rate=25.0, max_failures=max_failures)
    try:
        summary = loop.run(duration=seconds)
    finally:
        source.close()
    return summary, np.array(sink.q), sink


def colliding_frames(robot, q: np.ndarray) -> int:
    traj = JointTrajectory(robot.joint_names, np.arange(len(q)) / 25.0, q)
    return self_collisions(robot, traj)["self_collision_frames"]


def test_hands_driven_into_the_torso_never_collide(robot):
    human = read_bvh(DEMO).skeleton
    summary, q, _ = run_loop(robot, Scripted(robot, human, HANDS_IN_TORSO), seconds=5.0)
    assert len(q) >= 110
    assert colliding_frames(robot, q) == 0
    blocked = summary["safety"]["r"].get("collision_blocked", 0)
    assert blocked >= 20, summary["safety"]
    # the arms still moved towards the operator's target, up to the contact
    assert np.abs(q[-1] - robot.home).max() > 0.5
    # within the loop's period: the check costs far less than the 40 ms budget
    assert summary["safety_ms_p99"] < 10.0, summary
    assert summary["period_ms_p99"] <= 40.0 + 8.0 and summary["deadline_misses"] <= 2, summary
    assert abs(summary["command_rate_hz"] - 25.0) <= 1.0


def test_the_same_motion_collides_without_the_check(robot):
    human = read_bvh(DEMO).skeleton
    summary, q, _ = run_loop(robot, Scripted(robot, human, HANDS_IN_TORSO), seconds=4.0,
                             safety=SafetyConfig(self_collision=False))
    assert colliding_frames(robot, q) > 10
    assert "collision_blocked" not in summary["safety"]["r"]


def test_a_raising_retargeter_is_counted_held_and_reported(robot):
    human = read_bvh(DEMO).skeleton
    summary, q, sink = run_loop(robot, Raising(robot, human), seconds=2.0, max_failures=5)
    fc = summary["retargeter_failures"]["r"]
    assert fc["held"] and fc["failures"] == 5  # held after 5 in a row: not called again
    assert fc["by_type"] == {"ValueError": 5} and "no solution" in fc["first"]["ValueError"]
    assert summary["held_retargeters"] == ["r"]
    # the robot was held at home, and the sink was told why
    assert np.allclose(q, robot.home)
    err = sink.closed_with[-1]
    assert isinstance(err, RetargeterFailure) and "'r' failed 5 times in a row" in str(err)


def test_a_sinks_close_error_is_surfaced(robot):
    human = read_bvh(DEMO).skeleton
    summary, _, sink = run_loop(robot, Scripted(robot, human, robot.home), seconds=1.0,
                                sink=Recorder(fail_on_close=True))
    assert sink.closed_with == [None]
    assert len(summary["sink_errors"]) == 1 and "OSError: disk full" in summary["sink_errors"][0]


def _raising_plugin_cli(tmp_path, monkeypatch, capsys, extra: str = ""):
    """``retargetkit teleop`` in this process, with a retargeter plugin that always raises."""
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
                 f"teleop: {{rate: 25, max_failures: 3}}\n{extra}")
    try:
        code = main(["teleop", str(p), "--duration", "1.5", "--no-record", "--quiet"])
    finally:
        reset_plugins()
    return code, capsys.readouterr()


def test_cli_exits_non_zero_with_a_clear_message(tmp_path, monkeypatch, capsys):
    code, out = _raising_plugin_cli(tmp_path, monkeypatch, capsys)
    assert code == 1
    errors = [line for line in out.err.splitlines() if line.startswith("error:")]
    assert errors == ["error: retargeter 'raising' failed 3 times in a row (last: ValueError: no solution for this "
                      "frame); its robot is held"], out.err
    assert "retargeter[raising]: 3 failed steps (held): ValueError: no solution for this frame" in out.out


def _teleop(config: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "retargetkit.cli", "teleop", str(config), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"}, preexec_fn=default_sigint)


def _mocopi_pipeline(tmp_path: Path, port: int, extra: str = "") -> Path:
    p = tmp_path / "teleop.yaml"
    p.write_text(f"source: {{type: mocopi, bind: 127.0.0.1, port: {port}{extra}}}\nrobot: torobo\n"
                 "retargeters: [{type: mink}]\nteleop: {rate: 25}\nsinks: []\n")
    return p


def test_teleop_waits_for_a_device_that_starts_20_s_later(tmp_path):
    port = free_udp_port()
    teleop = _teleop(_mocopi_pipeline(tmp_path, port), "--duration", "4", "--no-record", "--json", "--quiet")
    time.sleep(20.0)
    assert teleop.poll() is None, teleop.communicate()
    replay = subprocess.run([sys.executable, "-m", "retargetkit.cli", "mocopi-replay", str(DEMO), "--to",
                             f"127.0.0.1:{port}", "--duration", "7", "--quiet"], capture_output=True, text=True,
                            timeout=60)
    assert replay.returncode == 0, replay.stderr
    out, err = teleop.communicate(timeout=60)
    assert teleop.returncode == 0, err
    waiting = [line for line in err.splitlines() if line.startswith(f"waiting for mocopi on 127.0.0.1:{port} ...")]
    assert len(waiting) >= 5, err  # a status line every few seconds
    summary = json.loads(out)
    assert summary["commands"] >= 90 and summary["inputs_used"] >= 90
    assert abs(summary["command_rate_hz"] - 25.0) <= 1.0


def test_ctrl_c_while_waiting_exits_cleanly(tmp_path):
    port = free_udp_port()
    teleop = _teleop(_mocopi_pipeline(tmp_path, port), "--no-record", "--quiet")
    deadline = time.monotonic() + 30
    line = ""
    while time.monotonic() < deadline and "waiting for mocopi" not in line:
        line = teleop.stderr.readline()
    assert "waiting for mocopi" in line
    teleop.send_signal(signal.SIGINT)
    out, err = teleop.communicate(timeout=30)
    assert teleop.returncode == 0, err
    assert "Traceback" not in err and "stopped before the source delivered a skeleton" in err


def test_a_timeout_stays_an_option(tmp_path):
    port = free_udp_port()
    r = subprocess.run([sys.executable, "-m", "retargetkit.cli", "teleop", str(_mocopi_pipeline(tmp_path, port, ", timeout: 1")),
                        "--no-record", "--quiet"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert errors == [f"error: no skeleton from mocopi on 127.0.0.1:{port} within 1 s (is the device streaming to this "
                      "address?)"], r.stderr
