"""The real-time loop: command rate, latency, limits, recording and crash-safe replay."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from retargetkit.live.recording import read_recording
from retargetkit.robots.bundle import get_robot

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "retargetkit" / "data" / "demo.bvh"


def mink_pipeline(path: Path, source: str, sinks: str = "[]", teleop: str = "") -> Path:
    """A pipeline file: ``source`` (a YAML flow mapping), Torobo, mink, ``sinks``, and a ``teleop`` section if given."""
    path.write_text(f"source: {source}\nrobot: torobo\nretargeters: [{{type: mink}}]\n"
                    + (f"teleop: {teleop}\n" if teleop else "") + f"sinks: {sinks}\n")
    return path


def test_teleop_replay_at_25hz(tmp_path):
    rec = tmp_path / "rec.jsonl"
    out = tmp_path / "out"
    p = mink_pipeline(tmp_path / "teleop.yaml", f"{{type: bvh, path: {DEMO}, stop: 6}}", f"[{{type: files, dir: {out}}}]",
                      teleop="{rate: 25}")
    r = subprocess.run([sys.executable, "-m", "retargetkit.cli", "teleop", str(p), "--duration", "4", "--record", str(rec),
                        "--json", "--quiet"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert abs(summary["command_rate_hz"] - 25) <= 1.0
    assert summary["latency_ms_p99"] <= 40 + max(5.0, summary["compute_ms_p99"])
    robot = get_robot("torobo")
    header, motion, commands = read_recording(rec)
    assert header["robot"] == "torobo" and motion is not None and motion.n_frames > 150
    q = np.array([c["q"] for c in commands])
    assert len(q) >= 95
    assert np.all(q >= robot.joint_ranges[:, 0]) and np.all(q <= robot.joint_ranges[:, 1])
    sent = np.loadtxt(out / "mink" / "joints.csv", delimiter=",", skiprows=1)
    assert sent.shape[0] == len(q) and np.all(np.diff(sent[:, 0]) > 0)


def test_killed_recording_replays_to_last_whole_frame(tmp_path):
    rec = tmp_path / "rec.jsonl"
    p = mink_pipeline(tmp_path / "teleop.yaml", f"{{type: bvh, path: {DEMO}}}")
    proc = subprocess.Popen([sys.executable, "-m", "retargetkit.cli", "teleop", str(p), "--record", str(rec), "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not rec.exists() or rec.stat().st_size < 20000):
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with open(rec, "a") as f:
        f.write('{"k": "in", "t": 9.9, "seq": 12')  # a torn last line, as a crash mid-write leaves
    header, motion, _ = read_recording(rec)
    n_lines = sum(1 for line in rec.read_text().splitlines() if line.startswith('{"k":"in"'))
    assert motion is not None and motion.n_frames == n_lines
    # and `retargetkit run` replays it offline
    out = tmp_path / "out"
    p2 = mink_pipeline(tmp_path / "replay.yaml", f"{{type: recording, path: {rec}}}", f"[{{type: files, dir: {out}}}]")
    r = subprocess.run([sys.executable, "-m", "retargetkit.cli", "run", str(p2)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rows = (out / "mink" / "joints.csv").read_text().splitlines()
    assert len(rows) - 1 == motion.n_frames
