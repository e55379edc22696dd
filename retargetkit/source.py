"""Motion sources: where human motion comes from (files, live devices)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Iterator

from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import Skeleton


@dataclass(frozen=True)
class SourceFrame:
    """One live frame: a 1-frame :class:`Motion`, its sequence number and arrival time."""

    motion: Motion
    seq: int
    arrival: float


class MotionSource(ABC):
    """A source of human motion on a skeleton with roles.

    Offline sources implement :meth:`read`; live ones implement
    :meth:`frames`. Both are context managers.
    """

    #: True for sources that deliver frames in real time.
    live: bool = False
    #: Live sources: seconds to wait for the device's skeleton before giving up (None: no limit).
    timeout: float | None = None

    @property
    @abstractmethod
    def skeleton(self) -> Skeleton:
        """The skeleton (with profile roles) of the motion delivered."""

    def wait_for_skeleton(self, timeout: float | None = None) -> Skeleton:
        """The skeleton; a live source waits up to ``timeout`` s (None: no limit) for the
        device and raises :class:`~retargetkit.errors.SourceNotReady` when it passes."""
        return self.skeleton

    def describe(self) -> str:
        """Where the motion comes from, for status lines ("mocopi on 127.0.0.1:12351")."""
        return type(self).__name__

    def read(self) -> Motion:
        """The whole motion (offline sources)."""
        raise NotImplementedError(f"{type(self).__name__} is a live source; use frames()")

    def frames(self) -> Iterator[SourceFrame]:
        """Frames as they arrive (live sources); offline sources replay :meth:`read`."""
        import time

        m = self.read()
        for t in range(m.n_frames):
            yield SourceFrame(m.slice(t, t + 1), t, time.monotonic())

    def close(self) -> None:
        """Release sockets, files, devices."""

    def __enter__(self) -> "MotionSource":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ClipSource(MotionSource):
    """An offline source that holds its whole motion, read when it is built (a file, a recording)."""

    def __init__(self, motion: Motion):
        self._motion = motion

    @property
    def skeleton(self) -> Skeleton:
        return self._motion.skeleton

    def read(self) -> Motion:
        return self._motion


class LiveSource(MotionSource):
    """A real-time source (a device, a network stream) as the teleoperation loop uses it.

    A receiver (a thread, a socket) fills a queue as frames arrive; the loop, at its
    own rate, takes :meth:`drain` (every frame since the last call, oldest first, for
    recording) and acts on the newest, or peeks at :meth:`latest`. Neither waits.
    :meth:`frames` (blocking iteration) is built on :meth:`drain`. A source that only
    implements ``frames()`` is adapted by :func:`as_live`.
    """

    live = True

    @abstractmethod
    def latest(self) -> SourceFrame | None:
        """The newest frame (or None), without waiting and without consuming it."""

    @abstractmethod
    def drain(self) -> list[SourceFrame]:
        """Every frame that arrived since the last call, oldest first, without waiting."""

    def stats(self) -> dict[str, int]:
        """Counters for the run report (received, accepted, dropped, ...); {} by default."""
        return {}

    @abstractmethod
    def close(self) -> None:
        """Stop receiving and release the socket or device (idempotent)."""

    @property
    def ended(self) -> bool:
        """True once no more frames will arrive (closed, or a replay finished); False by default."""
        return False

    def frames(self) -> Iterator[SourceFrame]:
        """Frames as they arrive, polling :meth:`drain`, until :attr:`ended`."""
        import time

        while True:
            got = self.drain()
            if not got:
                if self.ended:
                    return
                time.sleep(0.002)
            yield from got


class FramesAsLive(LiveSource):
    """A source that only implements :meth:`MotionSource.frames` (blocking iteration), pulled
    on a thread into :meth:`drain` / :meth:`latest`, so it can drive the teleoperation loop."""

    def __init__(self, source: MotionSource, keep: int = 1000):
        import threading
        from collections import deque

        self.source = source
        self.timeout = source.timeout
        self._queue: deque[SourceFrame] = deque(maxlen=keep)
        self._latest: SourceFrame | None = None
        self._lock = threading.Lock()
        self._received = 0
        self._error: BaseException | None = None
        self.finished = threading.Event()
        self._thread = threading.Thread(target=self._pull, daemon=True, name=f"frames:{source.describe()}")
        self._thread.start()

    @property
    def skeleton(self) -> Skeleton:
        return self.source.skeleton

    def wait_for_skeleton(self, timeout: float | None = None) -> Skeleton:
        return self.source.wait_for_skeleton(timeout)

    def describe(self) -> str:
        return self.source.describe()

    def _pull(self) -> None:
        try:
            for f in self.source.frames():
                with self._lock:
                    self._queue.append(f)
                    self._latest = f
                    self._received += 1
        except BaseException as e:  # reported by drain(): a dead source must not look like a quiet one
            self._error = e
        finally:
            self.finished.set()

    def latest(self) -> SourceFrame | None:
        return self._latest

    def drain(self) -> list[SourceFrame]:
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        if not out and self._error is not None:
            err, self._error = self._error, None
            raise err
        return out

    def stats(self) -> dict[str, int]:
        return {"received": self._received}

    @property
    def ended(self) -> bool:
        return self.finished.is_set()

    def close(self) -> None:
        self.source.close()
        self._thread.join(timeout=1.0)


def as_live(source: MotionSource) -> LiveSource:
    """``source`` itself if it is a :class:`LiveSource`, else adapted by :class:`FramesAsLive`."""
    return source if isinstance(source, LiveSource) else FramesAsLive(source)
