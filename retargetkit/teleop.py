"""The real-time teleoperation loop: live source -> retargeter -> safety -> sinks.

The source runs at its own rate (its own thread); this loop wakes at the
command rate (25 Hz by default, as in the paper), takes the freshest input
frame, retargets it, passes the result through the safety filter and sends
the command to every sink, recording inputs and commands as it goes.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .recording import RecordingWriter
from .retargeter import Retargeter
from .robot import RobotBundle
from .safety import SafetyFilter
from .sink import RobotSink
from .source import MotionSource, SourceFrame
from .trajectory import JointCommand


class ReplayAsLive:
    """Plays an offline source in real time on a thread, so it can drive the loop."""

    live = True

    def __init__(self, source: MotionSource, rate: float | None = None, loop: bool = False):
        self.motion = source.read()
        self.source = source
        self.rate = rate or self.motion.fps
        self.loop = loop
        self._latest: SourceFrame | None = None
        self._pending: list[SourceFrame] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._count = 0
        self.finished = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def skeleton(self):
        return self.motion.skeleton

    def _run(self) -> None:
        start = time.monotonic()
        n = self.motion.n_frames
        i = 0
        while not self._stop.is_set():
            idx = i % n if self.loop else i
            if idx >= n:
                self.finished.set()
                return
            frame_idx = int(idx * self.motion.fps / self.rate) if self.rate != self.motion.fps else idx
            if frame_idx >= n:
                if not self.loop:
                    self.finished.set()
                    return
                frame_idx %= n
            frame = SourceFrame(self.motion.slice(frame_idx, frame_idx + 1), i, time.monotonic())
            with self._lock:
                self._latest = frame
                self._pending.append(frame)
                del self._pending[:-1000]
            self._count += 1
            i += 1
            self._stop.wait(max(0.0, start + i / self.rate - time.monotonic()))

    def latest(self) -> SourceFrame | None:
        return self._latest

    def drain(self) -> list[SourceFrame]:
        """Every frame that arrived since the last call (for recording the whole stream)."""
        with self._lock:
            out, self._pending = self._pending, []
        return out

    def stats(self) -> dict[str, int]:
        return {"received": self._count, "accepted": self._count}

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.source.close()


@dataclass
class TeleopStats:
    """Live figures of a teleoperation run."""

    commands: int = 0
    inputs_used: int = 0
    deadline_misses: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    periods_ms: list[float] = field(default_factory=list)
    compute_ms: list[float] = field(default_factory=list)

    def summary(self, rate: float) -> dict[str, Any]:
        def pct(xs: list[float], p: float) -> float | None:
            return float(np.percentile(xs, p)) if xs else None

        periods = np.asarray(self.periods_ms)
        return {
            "commands": self.commands,
            "command_rate_hz": float(1000.0 / periods.mean()) if len(periods) else None,
            "target_rate_hz": rate,
            "jitter_ms_p99": float(np.percentile(np.abs(periods - 1000.0 / rate), 99)) if len(periods) else None,
            "latency_ms_p50": pct(self.latencies_ms, 50),
            "latency_ms_p99": pct(self.latencies_ms, 99),
            "compute_ms_p99": pct(self.compute_ms, 99),
            "deadline_misses": self.deadline_misses,
            "inputs_used": self.inputs_used,
        }


class TeleopLoop:
    """Runs retargeters on live input at a fixed command rate."""

    def __init__(self, source: Any, robot: RobotBundle, retargeters: dict[str, Retargeter], sinks: list[RobotSink],
                 safety: dict[str, SafetyFilter], rate: float = 25.0, recorder: RecordingWriter | None = None):
        self.source = source
        self.robot = robot
        self.retargeters = retargeters
        self.sinks = sinks
        self.safety = safety
        self.rate = rate
        self.recorder = recorder
        self.stats = TeleopStats()
        self._stop = threading.Event()

    def stop(self) -> None:
        self._stop.set()

    def run(self, duration: float | None = None, on_tick: Callable[["TeleopLoop"], None] | None = None,
            until: Callable[[], bool] | None = None) -> dict[str, Any]:
        """Loop until ``duration`` seconds pass, ``until()`` is true, or :meth:`stop`."""
        period = 1.0 / self.rate
        for r in self.retargeters.values():
            r.reset()
        for s in self.sinks:
            s.open(self.robot, list(self.retargeters))
        t0 = time.monotonic()
        next_tick = t0
        last_seq = None
        last_q: dict[str, np.ndarray | None] = {n: None for n in self.retargeters}
        last_arrival = None
        last_tick = None
        seq = 0
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if duration is not None and now - t0 >= duration:
                    break
                if until is not None and until():
                    break
                if last_tick is not None:
                    self.stats.periods_ms.append((now - last_tick) * 1e3)
                last_tick = now
                if hasattr(self.source, "drain"):
                    arrived = self.source.drain()
                    frame = arrived[-1] if arrived else None
                else:
                    frame = self.source.latest()
                    arrived = [frame] if frame is not None and frame.seq != last_seq else []
                fresh = frame is not None and frame.seq != last_seq
                if self.recorder:
                    for f in arrived:
                        self.recorder.input(f.arrival - t0, f.seq, f.motion)
                if fresh:
                    last_seq = frame.seq
                    last_arrival = frame.arrival
                    self.stats.inputs_used += 1
                age = (now - last_arrival) if last_arrival is not None else float("inf")
                for name, r in self.retargeters.items():
                    target = None
                    if fresh:
                        c0 = time.perf_counter()
                        try:
                            target = r.step(frame.motion)
                        except Exception:  # a retargeter failure must not crash the loop
                            target = None
                        self.stats.compute_ms.append((time.perf_counter() - c0) * 1e3)
                        last_q[name] = target
                    q = self.safety[name].step(target, now - t0, age if fresh else age)
                    cmd = JointCommand(seq, time.monotonic() - t0, self.robot.joint_names, q)
                    for s in self.sinks:
                        s.send(name, cmd)
                    if self.recorder:
                        self.recorder.command(cmd.time, seq, q, name)
                if fresh:
                    self.stats.latencies_ms.append((time.monotonic() - frame.arrival) * 1e3)
                seq += 1
                self.stats.commands += 1
                if on_tick:
                    on_tick(self)
                next_tick += period
                sleep = next_tick - time.monotonic()
                if sleep < 0:
                    self.stats.deadline_misses += 1
                    next_tick = time.monotonic()  # do not try to catch up with a burst
                else:
                    self._stop.wait(sleep)
        finally:
            error = None
            for s in self.sinks:
                try:
                    s.close(error)
                except Exception:
                    pass
            if self.recorder:
                self.recorder.close()
        out = self.stats.summary(self.rate)
        out["safety"] = {n: f.stats() for n, f in self.safety.items()}
        if hasattr(self.source, "stats"):
            out["source"] = self.source.stats()
        return out
