"""Network faults for a live-source replay sender (``mocopi-replay``, ``vmc-replay``): a ``send`` wrapper.

``FaultySend(sender.send, loss=0.1, reorder=0.1, garbage=0.1, silences=[(10.0, 2.0)])``
loses frames, sends some after the next one (reordering), adds truncated or
random datagrams, and sends nothing at all during each ``(start_s, length_s)``
silence (counted from the first datagram). Datagrams equal to ``keep`` (mocopi's skeleton
definition) are never lost or reordered, only silenced. Every fault is counted in :attr:`counts`.
"""

from __future__ import annotations

import random
import time
from typing import Callable, Sequence


def parse_silence(text: str) -> tuple[float, float]:
    """``START:LENGTH`` seconds -> ``(start, length)``; ValueError otherwise."""
    a, sep, b = str(text).partition(":")
    start, length = float(a), float(b) if sep else float("nan")
    if not (start >= 0 and length > 0):
        raise ValueError(f"expected START:LENGTH seconds (e.g. 3:2), got {text!r}")
    return start, length


class FaultySend:
    """Wraps a datagram ``send`` with seeded loss, reordering, garbage and silences."""

    def __init__(self, send: Callable[[bytes], bool], *, loss: float = 0.0, reorder: float = 0.0,
                 garbage: float = 0.0, silences: Sequence[tuple[float, float]] = (), keep: bytes | None = None,
                 seed: int = 0):
        for name, p in (("loss", loss), ("reorder", reorder), ("garbage", garbage)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name}: expected a probability in [0, 1], got {p:g}")
        self._send = send
        self.loss, self.reorder, self.garbage = loss, reorder, garbage
        self.silences = [(float(a), float(a) + float(d)) for a, d in silences]
        self.keep = keep
        self._rng = random.Random(seed)
        self._held: bytes | None = None
        self._t0: float | None = None
        self.counts = {"sent": 0, "lost": 0, "reordered": 0, "garbage": 0, "silenced": 0}

    def _silent(self) -> bool:
        now = time.monotonic()
        if self._t0 is None:
            self._t0 = now
        t = now - self._t0
        return any(a <= t < b for a, b in self.silences)

    def _out(self, datagram: bytes) -> bool:
        self.counts["sent"] += 1
        return self._send(datagram)

    def __call__(self, datagram: bytes) -> bool:
        """Send ``datagram`` (or not, or later, or with garbage); False when the receiver refused one."""
        rng = self._rng
        if self._silent():
            self.counts["silenced"] += 1
            return True
        if datagram == self.keep:
            return self._out(datagram)
        if rng.random() < self.loss:
            self.counts["lost"] += 1
            return True
        if self._held is None and rng.random() < self.reorder:
            self._held = datagram  # goes out after the next one
            self.counts["reordered"] += 1
            return True
        ok = self._out(datagram)
        if self._held is not None:
            ok = self._out(self._held) and ok
            self._held = None
        if rng.random() < self.garbage:
            junk = (datagram[: rng.randrange(1, len(datagram))] if rng.random() < 0.5
                    else bytes(rng.randrange(256) for _ in range(64)))
            self.counts["garbage"] += 1
            ok = self._out(junk) and ok
        return ok
