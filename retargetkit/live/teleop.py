"""The real-time teleoperation loop: live source -> retargeter -> safety -> sinks.

The source runs at its own rate (its own thread); this loop wakes at the
command rate (25 Hz by default, as in the paper), takes the freshest input
frame, retargets it, passes the result through the safety filter and hands
the command to every sink, recording inputs and commands as it goes.

The tick waits on nothing slow. Each retargeter steps on its own thread
(:mod:`retargetkit.live.stepper`): a step still running at the tick's
deadline (``step_deadline``, half the period by default, after the tick starts) gives that
tick no new target, so the safety filter holds the last command, and the
miss is counted. The safe commands go to each sink, and inputs and commands
to the recording, through bounded queues, one thread each
(:mod:`retargetkit.live.queued`): a sink slower than the loop loses its
oldest queued commands, counted, instead of delaying the tick.

A retargeter whose ``step`` raises gets no new target that period (the
safety filter holds, then ramps home); every failure is counted and the first
of each exception type is logged with its traceback. After
``max_failures`` failures in a row the retargeter is held for the rest of the
run (:class:`RetargeterFailure`), the run's summary and exit code say so, and
the sinks are closed with that error.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from retargetkit.config import Config, bounds
from retargetkit.errors import SourceNotReady
from retargetkit.live.queued import QueuedWorker
from retargetkit.live.recording import RecordingWriter
from retargetkit.live.stepper import StepWorker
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
    deadline_misses: int = 0  # ticks on which a retargeter's step ran past its deadline (all retargeters)
    overruns: int = 0  # ticks whose own work took longer than the period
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
            "period_ms_p50": pct(self.periods_ms, 50),
            "period_ms_p99": pct(self.periods_ms, 99),
            "period_ms_max": float(periods.max()) if len(periods) else None,
            "deadline_misses": self.deadline_misses,
            "overruns": self.overruns,
            "inputs_used": self.inputs_used,
        }


def _sink_names(sinks: list[RobotSink]) -> list[str]:
    """``sink FilesSink`` per sink (``sink FilesSink #1``, ``#2``... when two sinks share a class)."""
    kinds = [type(s).__name__ for s in sinks]
    return [f"sink {k}" + (f" #{kinds[:i].count(k) + 1}" if kinds.count(k) > 1 else "") for i, k in enumerate(kinds)]


class TeleopLoop:
    """Runs retargeters on live input at a fixed command rate."""

    def __init__(self, source: MotionSource, robot: RobotBundle, retargeters: dict[str, Retargeter], sinks: list[RobotSink],
                 safety: dict[str, SafetyFilter], rate: float = 25.0, recorder: RecordingWriter | None = None,
                 max_failures: int = 10, step_deadline: float = 0.5, sink_queue: int = 25,
                 switch_interval: float | None = 0.0005, awake_s: float = 0.002):
        """``source``: a :class:`~retargetkit.source.LiveSource` (others are adapted by ``as_live``).

        ``step_deadline``: the share of the period a retargeter's step may take; ``sink_queue``: the
        commands each sink's queue holds; ``switch_interval``: the interpreter's thread switch interval
        (s) while the loop runs, so that the tick's thread gets the interpreter back within that long
        when it wakes (None leaves it as it is); ``awake_s``: the last seconds before each tick are
        waited awake (a thread woken from sleep on a busy machine can be milliseconds late).
        """
        if not 0.0 < step_deadline < 1.0:
            raise ValueError(f"step_deadline: expected a share of the period in (0, 1), got {step_deadline:g}")
        self.source = as_live(source)
        self.robot = robot
        self.retargeters = retargeters
        self.sinks = sinks
        self.safety = safety
        self.rate = rate
        self.recorder = recorder
        self.stats = TeleopStats()
        self.max_failures = int(max_failures)
        self.step_deadline = float(step_deadline)
        self.sink_queue = int(sink_queue)
        self.switch_interval = switch_interval
        self.awake_s = float(awake_s)
        self.failures = {n: FailureCounter() for n in retargeters}
        self.error: BaseException | None = None  # what the sinks were closed with
        self.sink_errors: list[str] = []
        self.stuck: list[str] = []  # retargeters whose step was still running when the run ended
        self._stop = threading.Event()

    def stop(self) -> None:
        self._stop.set()

    def _wait_until(self, due: float) -> None:
        """Wait until ``due`` (``time.monotonic()``) or :meth:`stop`: asleep, then awake for the last ``awake_s``."""
        left = due - time.monotonic()
        if left > self.awake_s and self._stop.wait(left - self.awake_s):
            return
        while time.monotonic() < due and not self._stop.is_set():
            time.sleep(0)  # lets the other threads run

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
                log.error("retargeter %r failed on input frame %d: %s: %s", name, frame.seq, kind, e, exc_info=e)
            if fc.in_a_row >= self.max_failures:
                fc.held = True
                log.error("%s", self.held_error(name))
            return None
        fc.in_a_row = 0
        return target

    def held_error(self, name: str) -> RetargeterFailure:
        fc = self.failures[name]
        return RetargeterFailure(name, self.max_failures, fc.last if fc.last is not None else RuntimeError("?"))

    def _start_sinks(self) -> list[QueuedWorker]:
        """One queue and thread per sink, each opened on its own thread; a sink that fails to open closes
        the ones already opened with its error and is raised."""
        names = list(self.retargeters)
        workers: list[QueuedWorker] = []
        for label, s in zip(_sink_names(self.sinks), self.sinks):
            w = QueuedWorker(label, self.sink_queue, setup=lambda s=s: s.open(self.robot, names), teardown=s.close)
            try:
                w.start()
            except BaseException as e:
                for started in workers:
                    self.sink_errors += started.finish(e)
                raise
            workers.append(w)
        return workers

    def run(self, duration: float | None = None, on_tick: Callable[["TeleopLoop"], None] | None = None,
            until: Callable[[], bool] | None = None) -> dict[str, Any]:
        """Loop until ``duration`` seconds pass, ``until()`` is true, or :meth:`stop`."""
        period = 1.0 / self.rate
        for r in self.retargeters.values():
            r.reset()
        try:
            sinks = self._start_sinks()
        except BaseException:
            if self.recorder is not None:
                self.recorder.close()
            raise
        recording = None
        if self.recorder is not None:
            recorder = self.recorder
            recording = QueuedWorker("recorder", 1000, teardown=lambda e: recorder.close())
            recording.start()
        steppers = {n: StepWorker(n, lambda f, n=n, r=r: self._step(n, r, f), self.stats.compute_ms, r.root_pose)
                    for n, r in self.retargeters.items()}
        # each retargeter's last root pose (before its first target: where it stands after reset)
        roots: dict[str, tuple[np.ndarray, np.ndarray] | None] = {n: r.root_pose() for n, r in self.retargeters.items()}
        previous_interval = sys.getswitchinterval()
        if self.switch_interval is not None:
            sys.setswitchinterval(min(previous_interval, self.switch_interval))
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
                if recording is not None:
                    for f in arrived:
                        recording.put(self.recorder.input, f.arrival - t0, f.seq, f.motion)
                if fresh:
                    last_seq = frame.seq
                    last_arrival = frame.arrival
                    self.stats.inputs_used += 1
                    for w in steppers.values():
                        w.submit(frame)  # a retargeter still on an earlier frame skips this one
                deadline = now + self.step_deadline * period
                age = (now - last_arrival) if last_arrival is not None else float("inf")
                for name, w in steppers.items():
                    done, missed = w.collect(deadline)
                    if missed:
                        self.stats.deadline_misses += 1
                    target = done.q if done is not None else None
                    c0 = time.perf_counter()
                    q = self.safety[name].step(target, now - t0, age)
                    self.stats.safety_ms.append((time.perf_counter() - c0) * 1e3)
                    if done is not None and done.root is not None:
                        roots[name] = done.root
                    root = roots[name]
                    cmd = JointCommand(seq, time.monotonic() - t0, self.robot.joint_names, q,
                                       *(root if root is not None else (None, None)))
                    for s, sw in zip(self.sinks, sinks):
                        sw.put(s.send, name, cmd)
                    if recording is not None:
                        recording.put(self.recorder.command, cmd.time, seq, q, name)
                    if target is not None:
                        self.stats.latencies_ms.append((time.monotonic() - done.frame.arrival) * 1e3)
                seq += 1
                self.stats.commands += 1
                if on_tick:
                    on_tick(self)
                next_tick += period
                sleep = next_tick - time.monotonic()
                if sleep < 0:
                    self.stats.overruns += 1
                    next_tick = time.monotonic()  # do not try to catch up with a burst
                else:
                    self._wait_until(next_tick)
        except BaseException as e:
            self.error = e
            raise
        finally:
            sys.setswitchinterval(previous_interval)
            self._finish(steppers, sinks, recording)
        out = self.stats.summary(self.rate)
        out["retargeter_deadline_misses"] = {n: w.misses for n, w in steppers.items()}
        out["step_deadline_ms"] = self.step_deadline * period * 1e3
        out["safety"] = {n: f.stats() for n, f in self.safety.items()}
        out["retargeter_failures"] = {n: fc.summary() for n, fc in self.failures.items()}
        out["held_retargeters"] = [n for n, fc in self.failures.items() if fc.held]
        out["stuck_retargeters"] = list(self.stuck)
        out["sinks"] = {sw.name: sw.stats() for sw in sinks}
        out["sink_errors"] = list(self.sink_errors)  # the recording's failures too
        if recording is not None:
            out["recorder"] = recording.stats()
        out["source"] = self.source.stats()
        return out

    def _finish(self, steppers: dict[str, StepWorker], sinks: list[QueuedWorker], recording: QueuedWorker | None) -> None:
        """Stop the step threads, then let each sink (and the recording) run what is queued and close
        with the run's error; what failed goes to :attr:`sink_errors`."""
        for name, w in steppers.items():
            if not w.close():
                self.stuck.append(name)
                log.error("retargeter %r was still in its step when the run ended", name)
        if self.error is None:
            self.error = next((self.held_error(n) for n, fc in self.failures.items() if fc.held), None)
        for sw in sinks + ([recording] if recording is not None else []):
            self.sink_errors += sw.finish(self.error)
