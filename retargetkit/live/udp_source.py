"""The machinery every UDP live source shares: an allow-listed socket and a receiver thread.

A device plugin (mocopi, vmc) subclasses :class:`UdpLiveSource` and implements ``_handle(data,
addr, now)`` for datagrams from allowed senders, putting each frame it decodes into the queue
with :meth:`UdpLiveSource._deliver`. The base binds where it is told (loopback by default), drops
datagrams whose sender is not on ``allow`` (counted as ``dropped_not_allowed``), counts every
datagram as ``received`` once handled, and keeps one unexpected error from stopping the thread
(counted as ``errors``, logged with its traceback).
"""

from __future__ import annotations

import ipaddress
import logging
import socket
import threading
import time
from collections import deque
from typing import Any, Iterator, Sequence

from retargetkit.errors import RetargetkitError
from retargetkit.source import LiveSource, SourceFrame

log = logging.getLogger(__name__)


def parse_ipv4(text: Any, what: str) -> ipaddress.IPv4Address:
    """An IPv4 address, or ValueError naming ``what``."""
    try:
        return ipaddress.IPv4Address(text)
    except (ipaddress.AddressValueError, ValueError, TypeError):
        raise ValueError(f"{what}: expected an IPv4 address such as 127.0.0.1, got {text!r}") from None


def parse_network(text: Any) -> ipaddress.IPv4Network:
    """An IPv4 address or network (``192.168.1.0/24``), or ValueError."""
    try:
        return ipaddress.IPv4Network(text, strict=False)
    except (ipaddress.AddressValueError, ipaddress.NetmaskValueError, ValueError, TypeError):
        raise ValueError(f"expected an IPv4 address or network (192.168.1.20, 192.168.1.0/24), got {text!r}") from None


class UdpLiveSource(LiveSource):
    """A LiveSource fed by UDP datagrams on its own receiver thread.

    Args:
        device: the device's name in messages and the thread's name (``mocopi``).
        bind, port: where to listen (port 0 picks a free one, see :attr:`address`).
        allow: sender addresses or networks accepted; ``None`` = the bind address, which must
            then be a loopback address.
        stat_keys: the counters :meth:`stats` reports (``received``, ``dropped_not_allowed`` and
            ``errors`` among them).
        queue: frames kept for :meth:`drain` and :meth:`frames` (oldest dropped when full).

    Subclasses set their own state first and call this ``__init__`` last: it starts the thread.
    """

    live = True

    def __init__(self, device: str, bind: str, port: int, allow: Sequence[str] | None, stat_keys: Sequence[str],
                 queue: int = 256):
        ip = parse_ipv4(bind, "bind")
        if allow is None:
            if not ip.is_loopback:
                raise ValueError("allow: required when bind is not a loopback address "
                                 f"(list the senders' addresses; the {device} stream is unauthenticated)")
            allow = [str(ip)]
        self._allow = tuple(parse_network(a) for a in allow)
        if not self._allow:
            raise ValueError("allow: list at least one sender address")
        self._device = device
        self._allowed_cache: dict[str, bool] = {}
        self._counts = dict.fromkeys(stat_keys, 0)
        self._queue: deque[SourceFrame] = deque(maxlen=max(1, int(queue)))
        self._latest: SourceFrame | None = None
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._closed = False
        self.last_error: str | None = None

        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)  # bursts over Wi-Fi
            except OSError:
                pass
            sock.bind((str(ip), int(port)))
        except OSError as e:
            sock.close()
            raise RetargetkitError(f"{device}: cannot listen on UDP {ip}:{port}: {e.strerror or e}") from None
        sock.settimeout(0.05)
        self._sock = sock
        self.address: tuple[str, int] = sock.getsockname()[:2]
        self._thread = threading.Thread(target=self._run, name=f"{device}-{self.address[1]}", daemon=True)
        self._thread.start()

    # -- public API ------------------------------------------------------------------
    def describe(self) -> str:
        host, port = self.address
        return f"{self._device} on {host}:{port}"

    def frames(self, idle_timeout: float | None = None) -> Iterator[SourceFrame]:
        """Frames in arrival order until :meth:`close` (or ``idle_timeout`` seconds without a frame)."""
        while True:
            with self._cond:
                deadline = None if idle_timeout is None else time.monotonic() + idle_timeout
                while not self._queue and not self._closed:
                    wait = 0.5 if deadline is None else deadline - time.monotonic()
                    if wait <= 0:
                        return
                    self._cond.wait(min(wait, 0.5))
                if not self._queue:
                    return
                frame = self._queue.popleft()
            yield frame

    def drain(self) -> list[SourceFrame]:
        """Every queued frame since the last call, oldest first, without waiting
        (a real-time loop records them all and acts on the last)."""
        with self._cond:
            out = list(self._queue)
            self._queue.clear()
        return out

    def latest(self) -> SourceFrame | None:
        """The freshest frame (or None), without waiting and without consuming
        it: a loop at its own rate checks ``seq`` to see whether it is new."""
        return self._latest

    def stats(self) -> dict[str, int]:
        """The counters (``stat_keys``)."""
        with self._cond:
            return dict(self._counts)

    def is_allowed(self, host: str) -> bool:
        """Whether datagrams from ``host`` are accepted."""
        ok = self._allowed_cache.get(host)
        if ok is None:
            try:
                addr = ipaddress.IPv4Address(host)
            except ValueError:
                ok = False
            else:
                ok = any(addr in net for net in self._allow)
            if len(self._allowed_cache) < 4096:
                self._allowed_cache[host] = ok
        return ok

    @property
    def ended(self) -> bool:
        return self._closed

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def close(self) -> None:
        """Stop the receiver thread and close the socket (idempotent)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)
        self._sock.close()
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def __repr__(self) -> str:
        host, port = self.address
        return f"{type(self).__name__}({host}:{port}, allow={[str(n) for n in self._allow]})"

    def handle_datagram(self, data: bytes, addr: tuple[str, int], now: float | None = None) -> None:
        """Process one datagram from ``addr`` (the receiver thread calls this)."""
        now = time.monotonic() if now is None else now
        try:
            if not self.is_allowed(addr[0]):
                self._count("dropped_not_allowed")
            else:
                self._handle(data, addr, now)
        finally:
            # counted once the datagram is fully handled, so a reader that sees
            # ``received`` grow also sees every other counter it touched
            self._count("received")

    # -- for subclasses ----------------------------------------------------------------
    def _handle(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        """Decode one datagram from an allowed sender (runs on the receiver thread)."""
        raise NotImplementedError

    def _count(self, key: str, n: int = 1) -> None:
        with self._cond:
            self._counts[key] += n

    # -- receiver thread -------------------------------------------------------------
    def _run(self) -> None:
        sock = self._sock
        while not self._stop.is_set():
            try:
                data, addr = sock.recvfrom(65535)
            except socket.timeout:
                continue
            except OSError as e:
                if self._stop.is_set():
                    break
                self._count("errors")
                self.last_error = f"recvfrom: {e}"
                time.sleep(0.01)
                continue
            try:
                self.handle_datagram(data, addr)
            except Exception as e:  # never let one datagram kill the receiver
                self._count("errors")
                self.last_error = f"{type(e).__name__}: {e}"
                log.exception("%s: unexpected error handling a datagram", self._device)


__all__ = ["UdpLiveSource", "parse_ipv4", "parse_network"]
