"""A retargeter's ``step`` on its own thread, so that the teleop tick never waits past its deadline.

Each tick the loop hands the freshest input frame to :meth:`StepWorker.submit` (skipped while the
previous step still runs) and takes the target with :meth:`StepWorker.collect` by the tick's
deadline. A step still running at the deadline is a miss: that tick gets no new target (the safety
filter holds the last command) and the miss is counted. A target that comes after its deadline is
taken by the next tick, unless a fresher one is ready by then.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from retargetkit.source import SourceFrame


@dataclass
class Target:
    """One finished step: its target (None when the step failed or the retargeter is held)."""

    q: np.ndarray | None
    frame: SourceFrame
    compute_ms: float
    #: a floating base's root pose after the step (position, quaternion w x y z), else None
    root: tuple[np.ndarray, np.ndarray] | None = None


class StepWorker:
    """Runs ``step(frame)`` for one retargeter on its own thread, one frame at a time."""

    def __init__(self, name: str, step: Callable[[SourceFrame], np.ndarray | None],
                 compute_ms: list[float] | None = None,
                 root: Callable[[], tuple[np.ndarray, np.ndarray] | None] | None = None):
        """``compute_ms``: every step's duration is appended to it (a target taken over by a fresher one
        too); ``root``: read on the step's thread after a step that gave a target (the retargeter's
        :meth:`~retargetkit.retargeter.Retargeter.root_pose`), so that it belongs to that target."""
        self.name = name
        self._step = step
        self._root = root
        self.compute_ms = compute_ms if compute_ms is not None else []
        self._cond = threading.Condition()
        self._job: SourceFrame | None = None  # submitted, not yet taken by the thread
        self._busy = False  # a step is submitted or running
        self._result: Target | None = None  # finished, not yet collected
        self._stop = False
        self.misses = 0
        self._thread = threading.Thread(target=self._run, name=f"step-{name}", daemon=True)
        self._thread.start()

    def submit(self, frame: SourceFrame) -> bool:
        """Start a step on ``frame``; False (and nothing done) while the previous step still runs."""
        with self._cond:
            if self._busy:
                return False
            self._job, self._busy = frame, True
            self._cond.notify_all()
            return True

    def collect(self, deadline: float) -> tuple[Target | None, bool]:
        """``(target, missed)``: the newest finished step not yet collected, after waiting until ``deadline``
        (``time.monotonic()``) for the one running; ``missed`` when a step was still running then (counted)."""
        with self._cond:
            if self._busy:
                self._cond.wait_for(lambda: not self._busy, max(0.0, deadline - time.monotonic()))
            missed = self._busy
            if missed:
                self.misses += 1
            result, self._result = self._result, None
        return result, missed

    def close(self, timeout: float = 2.0) -> bool:
        """Stop the thread after its current step; False when that step is still running after ``timeout`` s."""
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._job is not None or self._stop)
                if self._stop:
                    return
                frame, self._job = self._job, None
            q = root = None
            c0 = time.perf_counter()
            try:
                q = self._step(frame)  # counts and logs its own failures (TeleopLoop._step)
                root = self._root() if q is not None and self._root is not None else None
            finally:
                ms = (time.perf_counter() - c0) * 1e3
                self.compute_ms.append(ms)
                with self._cond:
                    self._result = Target(q, frame, ms, root)
                    self._busy = False
                    self._cond.notify_all()
