"""Motion sources: where human motion comes from (files, live devices)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Iterator

from .motion import Motion
from .skeleton import Skeleton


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
