"""A bounded call queue on its own thread: how the teleop loop hands commands to a sink (or the recording)
without waiting on it.

:class:`QueuedWorker` runs ``setup()`` on its thread, then every call put on its queue, in order, then
``teardown(error)``: everything a sink does after the loop starts happens on that one thread. When
the queue is full the oldest call is dropped (a robot wants the newest command); drops, calls done and
calls that raised are counted, the first failure of each exception type is logged with its traceback,
and :meth:`QueuedWorker.finish` reports what went wrong as one line per failure.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from typing import Any, Callable

log = logging.getLogger("retargetkit.live.queued")


class QueuedWorker:
    """Runs calls on one thread, in order, from a queue of ``maxsize``; when full, the oldest is dropped."""

    def __init__(self, name: str, maxsize: int, setup: Callable[[], None] | None = None,
                 teardown: Callable[[BaseException | None], None] | None = None):
        if maxsize < 1:
            raise ValueError(f"queue size must be at least 1, got {maxsize}")
        self.name = name
        self.maxsize = int(maxsize)
        self._setup, self._teardown = setup, teardown
        self._queue: deque[tuple[Callable[..., Any], tuple[Any, ...]]] = deque()
        self._cond = threading.Condition()
        self._closing = False
        self._error: BaseException | None = None
        self._ready = threading.Event()
        self._setup_error: BaseException | None = None
        self.queued = self.done = self.dropped = self.failed = 0
        self.first_failures: dict[str, str] = {}  # exception type -> "Type: message"
        self.teardown_error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=f"queued-{name}", daemon=True)

    def start(self) -> None:
        """Start the thread and wait for ``setup()``; what it raised is raised here (the thread then ends)."""
        self._thread.start()
        self._ready.wait()
        if self._setup_error is not None:
            self._thread.join()
            raise self._setup_error

    def put(self, fn: Callable[..., Any], *args: Any) -> None:
        """Queue ``fn(*args)`` without waiting; drops the oldest queued call when the queue is full."""
        with self._cond:
            if self._closing:
                raise RuntimeError(f"{self.name}: put after finish()")
            if len(self._queue) >= self.maxsize:
                self._queue.popleft()
                self.dropped += 1
                if self.dropped == 1:
                    log.warning("%s is slower than the loop: its queue of %d is full, the oldest calls are dropped "
                                "(counted)", self.name, self.maxsize)
            self._queue.append((fn, args))
            self.queued += 1
            self._cond.notify()

    def finish(self, error: BaseException | None = None, timeout: float = 10.0) -> list[str]:
        """Run what is queued, then ``teardown(error)``; waits up to ``timeout`` s.

        Returns one line per failure: calls that raised, a teardown that raised, or a worker that did
        not finish in time (then it is left running and its teardown has not been called).
        """
        with self._cond:
            self._closing = True
            self._error = error
            self._cond.notify()
        if self._thread.is_alive():
            self._thread.join(timeout)
        problems = []
        if self.failed:
            problems.append(f"{self.name} failed {self.failed} of {self.done + self.failed} calls (first: "
                            + "; ".join(self.first_failures.values()) + ")")
        if self._thread.is_alive():
            with self._cond:
                left = len(self._queue)
            problems.append(f"{self.name} did not finish within {timeout:g} s ({left} calls still queued); "
                            "it was not closed")
        elif self.teardown_error is not None:
            e = self.teardown_error
            problems.append(f"{self.name} failed to close: {type(e).__name__}: {e}")
        return problems

    def stats(self) -> dict[str, int]:
        """``queued`` (calls put), ``done``, ``dropped`` (queue full), ``failed`` (raised) and ``queue`` (its size)."""
        return {"queued": self.queued, "done": self.done, "dropped": self.dropped, "failed": self.failed,
                "queue": self.maxsize}

    def _run(self) -> None:
        try:
            if self._setup is not None:
                self._setup()
        except BaseException as e:  # raised again by start() on the caller's thread
            self._setup_error = e
            self._ready.set()
            return
        self._ready.set()
        try:
            while True:
                with self._cond:
                    while not self._queue and not self._closing:
                        self._cond.wait()
                    if not self._queue:
                        break
                    fn, args = self._queue.popleft()
                try:
                    fn(*args)
                    self.done += 1
                except Exception as e:  # counted, the first of each type logged; reported by finish()
                    self.failed += 1
                    kind = type(e).__name__
                    if kind not in self.first_failures:
                        self.first_failures[kind] = f"{kind}: {e}"
                        log.error("%s failed: %s: %s", self.name, kind, e, exc_info=e)
        finally:
            if self._teardown is not None:
                try:
                    self._teardown(self._error)
                except Exception as e:  # reported by finish(), never dropped
                    self.teardown_error = e
                    log.error("%s failed to close: %s: %s", self.name, type(e).__name__, e, exc_info=e)
