"""The real-time teleoperation loop: live source -> retargeter -> safety -> sinks.

The source runs at its own rate (its own thread); this loop wakes at the
command rate (25 Hz by default, as in the paper), takes the freshest input
frame, retargets it, passes the result through the safety filter and sends
the command to every sink, recording inputs and commands as it goes.

A retargeter whose ``step`` raises gets no new target that period (the
safety filter holds, then ramps home); every failure is counted and the first
of each exception type is logged with its traceback. After
``max_failures`` failures in a row the retargeter is held for the rest of the
run (:class:`RetargeterFailure`), the run's summary and exit code say so, and
the sinks are closed with that error.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from retargetkit.config import Config, bounds
from retargetkit.errors import SourceNotReady
from retargetkit.live.recording import RecordingWriter
from retargetkit.retargeter import Retargeter
from retargetkit.robots.bundle import RobotBundle
from retargetkit.live.safety import SafetyFilter
from retargetkit.sink import RobotSink
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.source import LiveSource, MotionSource, SourceFrame, as_live
from retargetkit.trajectory import JointCommand

log = logging.getLogger("retargetkit.live.teleop")


@dataclass
class TeleopConfig(Config):
    """A pipeline file's ``teleop:`` section (the command line's flags override it)."""

    rate: float = field(default=25.0, metadata=bounds(1.0, 1000.0))  # command rate, Hz
    record: str | None = None  # recording file (default recordings/teleop-<time>.jsonl)
    duration: float | None = None  # s (default: until Ctrl-C, or the end of a file source)
    loop: bool = False  # a file source: play it again at its end
    #: failed steps in a row after which a retargeter is held
    max_failures: int = field(default=10, metadata=bounds(1))


class RetargeterFailure(RuntimeError):
    """A retargeter failed ``max_failures`` times in a row and is held."""

    def __init__(self, name: str, count: int, last: BaseException):
        self.name, self.count, self.last = name, count, last
        super().__init__(f"retargeter {name!r} failed {count} times in a row "
                         f"(last: {type(last).__name__}: {last}); its robot is held")


@dataclass
class FailureCounter:
    """Failures of one retargeter's ``step``: total, in a row, by exception type."""

    total: int = 0
    in_a_row: int = 0
    by_type: dict[str, int] = field(default_factory=dict)
    first: dict[str, str] = field(default_factory=dict)  # exception type -> its first "Type: message"
    held: bool = False
    last: BaseException | None = None

    def summary(self) -> dict[str, Any]:
        return {"failures": self.total, "held": self.held, "by_type": dict(self.by_type), "first": dict(self.first)}


def wait_for_source(source: MotionSource, say: Callable[[str], None], every: float = 3.0) -> Skeleton:
    """The source's skeleton, saying "waiting for <source> ..." every ``every`` s until it comes.

    Waits without a limit unless the source has a ``timeout``; then
    :class:`~retargetkit.errors.SourceNotReady` says how long it waited.
    """
    limit = source.timeout
    start = time.monotonic()
    while True:
        left = None if limit is None else limit - (time.monotonic() - start)
        try:
            return source.wait_for_skeleton(every if left is None else max(0.0, min(every, left)))
        except SourceNotReady:
            waited = time.monotonic() - start
            if limit is not None and waited >= limit:
                raise SourceNotReady(f"no skeleton from {source.describe()} within {limit:g} s "
                                     "(is the device streaming to this address?)") from None
            say(f"waiting for {source.describe()} ... ({waited:.0f} s)")


class ReplayAsLive(LiveSource):
    """Plays an offline source in real time on a thread, so it can drive the loop."""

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

    @property
    def ended(self) -> bool:
        return self._stop.is_set() or self.finished.is_set()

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
    safety_ms: list[float] = field(default_factory=list)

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
            "safety_ms_p99": pct(self.safety_ms, 99),
            "period_ms_p99": pct(self.periods_ms, 99),
            "deadline_misses": self.deadline_misses,
            "inputs_used": self.inputs_used,
        }


class TeleopLoop:
    """Runs retargeters on live input at a fixed command rate."""

    def __init__(self, source: MotionSource, robot: RobotBundle, retargeters: dict[str, Retargeter], sinks: list[RobotSink],
                 safety: dict[str, SafetyFilter], rate: float = 25.0, recorder: RecordingWriter | None = None,
                 max_failures: int = 10):
        """``source``: a :class:`~retargetkit.source.LiveSource` (others are adapted by ``as_live``)."""
        self.source = as_live(source)
        self.robot = robot
        self.retargeters = retargeters
        self.sinks = sinks
        self.safety = safety
        self.rate = rate
        self.recorder = recorder
        self.stats = TeleopStats()
        self.max_failures = int(max_failures)
        self.failures = {n: FailureCounter() for n in retargeters}
        self.error: BaseException | None = None  # what the sinks were closed with
        self.sink_errors: list[str] = []
        self._stop = threading.Event()

    def stop(self) -> None:
        self._stop.set()

    def _step(self, name: str, retargeter: Retargeter, frame: SourceFrame) -> np.ndarray | None:
        """The retargeter's target for ``frame``, or None when it fails (counted) or is held."""
        fc = self.failures[name]
        if fc.held:
            return None
        try:
            target = retargeter.step(frame.motion)
        except Exception as e:  # counted, logged, and held after max_failures in a row
            kind = type(e).__name__
            fc.total += 1
            fc.in_a_row += 1
            fc.by_type[kind] = fc.by_type.get(kind, 0) + 1
            fc.last = e
            if kind not in fc.first:
                fc.first[kind] = f"{kind}: {e}"
                log.error("retargeter %r failed on input frame %d:\n%s", name, frame.seq,
                          "".join(traceback.format_exception(e)).rstrip())
            if fc.in_a_row >= self.max_failures:
                fc.held = True
                log.error("%s", self.held_error(name))
            return None
        fc.in_a_row = 0
        return target

    def held_error(self, name: str) -> RetargeterFailure:
        fc = self.failures[name]
        return RetargeterFailure(name, self.max_failures, fc.last if fc.last is not None else RuntimeError("?"))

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
                arrived = self.source.drain()
                frame = arrived[-1] if arrived else None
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
                        target = self._step(name, r, frame)
                        self.stats.compute_ms.append((time.perf_counter() - c0) * 1e3)
                    c0 = time.perf_counter()
                    q = self.safety[name].step(target, now - t0, age)
                    self.stats.safety_ms.append((time.perf_counter() - c0) * 1e3)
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
        except BaseException as e:
            self.error = e
            raise
        finally:
            if self.error is None:
                self.error = next((self.held_error(n) for n, fc in self.failures.items() if fc.held), None)
            for s in self.sinks:
                try:
                    s.close(self.error)
                except Exception as e:  # surfaced in the summary and the exit code, never dropped
                    msg = f"sink {type(s).__name__} failed to close: {type(e).__name__}: {e}"
                    log.error(msg, exc_info=True)
                    self.sink_errors.append(msg)
            if self.recorder:
                self.recorder.close()
        out = self.stats.summary(self.rate)
        out["safety"] = {n: f.stats() for n, f in self.safety.items()}
        out["retargeter_failures"] = {n: fc.summary() for n, fc in self.failures.items()}
        out["held_retargeters"] = [n for n, fc in self.failures.items() if fc.held]
        out["sink_errors"] = list(self.sink_errors)
        out["source"] = self.source.stats()
        return out
