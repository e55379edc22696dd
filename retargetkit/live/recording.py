"""Teleoperation recordings: an append-only JSON-lines log of inputs and commands.

Line 1 is a header with the human skeleton and the robot; then one line per
input frame (``"k": "in"``) and per command (``"k": "cmd"``). Every line is
flushed when written, so a recording cut off by a crash is readable up to
its last whole line (a torn last line is ignored).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import IO, Any

import numpy as np

from retargetkit.errors import RetargetkitError
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import Skeleton

FORMAT = "retargetkit-recording/1"


class RecordingWriter:
    """Appends inputs and commands to a recording file."""

    def __init__(self, path: str | os.PathLike, skeleton: Skeleton | None, robot: str, joint_names: tuple[str, ...],
                 fps: float | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: IO[str] = open(self.path, "a", buffering=1)
        self._header_written = False
        self.robot = robot
        self.joint_names = joint_names
        self.fps = fps
        if skeleton is not None:
            self.write_header(skeleton)

    def write_header(self, skeleton: Skeleton) -> None:
        if self._header_written:
            return
        header = {"format": FORMAT, "robot": self.robot, "joint_names": list(self.joint_names), "fps": self.fps,
                  "skeleton": {"names": list(skeleton.names), "parents": list(skeleton.parents),
                               "offsets": np.round(skeleton.offsets, 6).tolist(), "units": skeleton.units,
                               "profile": skeleton.profile}}
        self._write(header)
        self._header_written = True

    def _write(self, obj: dict[str, Any]) -> None:
        self._f.write(json.dumps(obj, separators=(",", ":")) + "\n")
        self._f.flush()

    def input(self, t: float, seq: int, motion: Motion) -> None:
        """Log one input frame (the last frame of ``motion``)."""
        if not self._header_written:
            self.write_header(motion.skeleton)
        self._write({"k": "in", "t": round(t, 6), "seq": int(seq),
                     "rot": np.round(motion.rotations[-1], 6).tolist(),
                     "root": np.round(motion.root_translation[-1], 5).tolist()})

    def command(self, t: float, seq: int, q: np.ndarray, retargeter: str) -> None:
        self._write({"k": "cmd", "t": round(t, 6), "seq": int(seq), "by": retargeter, "q": np.round(q, 6).tolist()})

    def close(self) -> None:
        self._f.close()


def read_recording(path: str | os.PathLike) -> tuple[dict[str, Any], Motion | None, list[dict[str, Any]]]:
    """``(header, input motion, commands)`` of a recording, up to its last whole line."""
    p = Path(path)
    try:
        lines = p.read_text().splitlines()
    except FileNotFoundError:
        raise RetargetkitError(f"{p}: recording not found") from None
    if not lines:
        raise RetargetkitError(f"{p}: empty recording")
    records = []
    for i, line in enumerate(lines):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            if i == len(lines) - 1:
                break  # torn last line of a crashed run
            raise RetargetkitError(f"{p}:{i + 1}: corrupt recording line") from None
    header = records[0]
    if header.get("format") != FORMAT:
        raise RetargetkitError(f"{p}:1: not a retargetkit recording (expected format {FORMAT})")
    sk = header["skeleton"]
    skeleton = Skeleton(tuple(sk["names"]), tuple(sk["parents"]), np.array(sk["offsets"]), sk.get("units", "cm"),
                        profile=sk.get("profile"))
    inputs = [r for r in records[1:] if r.get("k") == "in"]
    commands = [r for r in records[1:] if r.get("k") == "cmd"]
    motion = None
    if inputs:
        times = np.array([r["t"] for r in inputs])
        fps = header.get("fps") or (float((len(times) - 1) / (times[-1] - times[0])) if len(times) > 1 and times[-1] > times[0] else 50.0)
        motion = Motion(skeleton, np.array([r["rot"] for r in inputs]), np.array([r["root"] for r in inputs]), fps)
    return header, motion, commands
