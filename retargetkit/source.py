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

    @property
    @abstractmethod
    def skeleton(self) -> Skeleton:
        """The skeleton (with profile roles) of the motion delivered."""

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
