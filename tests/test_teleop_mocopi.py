"""Loopback end to end: `retargetkit mocopi-replay` of a real mocopi recording into `retargetkit teleop`."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from retargetkit.evaluation.metrics import self_collisions
from retargetkit.live.recording import read_recording
from retargetkit.robots.bundle import get_robot
from retargetkit.trajectory import JointTrajectory

from conftest import free_udp_port


@pytest.mark.parametrize("retargeter", ["mink", "placo", "gan"])
def test_mocopi_replay_into_teleop(tmp_path, shared_dir, retargeter):
    if retargeter == "gan":
        from retargetkit_gan.retargeter import default_checkpoint

        if default_checkpoint(get_robot("torobo")) is None:
            pytest.skip("the torobo bundle ships no GAN model (models/gan.safetensors)")
    chair = shared_dir / "data" / "human" / "mocopi" / "chair.bvh"
    port = free_udp_port()
    rec = tmp_path / "rec.jsonl"
    p = tmp_path / "teleop.yaml"
    p.write_text(f"""
source: {{type: mocopi, bind: 127.0.0.1, port: {port}, allow: [127.0.0.1]}}
robot: torobo
retargeters: [{{type: {retargeter}}}]
teleop: {{rate: 25}}
sinks: []
""")
    teleop = subprocess.Popen([sys.executable, "-m", "retargetkit.cli", "teleop", str(p), "--duration", "9",
                               "--record", str(rec), "--json", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True)
    time.sleep(1.5)  # let it bind
    replay = subprocess.run([sys.executable, "-m", "retargetkit.cli", "mocopi-replay", str(chair), "--to",
                             f"127.0.0.1:{port}", "--rate", "50", "--duration", "6"], capture_output=True, text=True,
                            timeout=60)
    assert replay.returncode == 0, replay.stderr
    out, err = teleop.communicate(timeout=60)
    assert teleop.returncode == 0, err
    summary = json.loads(out)
    assert abs(summary["command_rate_hz"] - 25.0) <= 1.0
    period_ms = 40.0
    assert summary["latency_ms_p99"] <= period_ms + max(5.0, summary["compute_ms_p99"]), summary
    assert summary["source"]["accepted"] >= 250  # about 6 s at 50 Hz
    robot = get_robot("torobo")
    _, motion, commands = read_recording(rec)
    q = np.array([c["q"] for c in commands])
    assert np.all(q >= robot.joint_ranges[:, 0]) and np.all(q <= robot.joint_ranges[:, 1])
    assert motion.n_frames == summary["source"]["accepted"]
    # the robot moved while the operator did
    assert np.ptp(q, axis=0).max() > 0.2
    # and never into itself: the safety filter's self-collision check, measured by MuJoCo's own collision detection
    traj = JointTrajectory(robot.joint_names, np.arange(len(q)) / 25.0, q)
    assert self_collisions(robot, traj)["self_collision_frames"] == 0, summary["safety"]
