"""The live ``vmc`` motion source: a UDP receiver thread for VMC (OSC) packets.

Security: VMC is plain UDP with no authentication, so anyone who can reach the port can
inject poses. The source binds to loopback by default and drops packets whose sender
address is not on the ``allow`` list (default: the bind address when it is a loopback
address; for any other bind address ``allow`` must be given).

The skeleton is built from the first frame that has every bone Unity's humanoid requires
(:data:`~.protocol.REQUIRED_BONES`); frames before it are counted as ``incomplete``. From then
on every frame delivers the whole body: bones a frame left out hold their last pose
(counted as ``held``). Frames are ordered by the sender's ``/VMC/Ext/T`` time: one not newer
than the newest is dropped (``duplicates`` for the same time, ``late`` for an older one); a
time more than ``restart_s`` behind the newest is the sender restarting (``restarts``). VMC
frames carry no counter, so frames lost on the way are not counted here. A packet that does
not decode is counted (``malformed``) and the first one is logged as one line.
"""

from __future__ import annotations

import ipaddress
import logging
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Iterator, Sequence

from retargetkit.config import Checker, PluginConfig, bounds, join_key
from retargetkit.context import BuildContext
from retargetkit.errors import ConfigError, ProfileError, RetargetkitError, SourceNotReady
from retargetkit.humans.profiles import HumanProfile, get_profile
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.source import LiveSource, SourceFrame

from .convert import PROFILE, HeldPose, pose_to_motion, skeleton_from_pose
from .protocol import DEFAULT_PORT, VMCDecoder, VMCFrame, VMCProtocolError

log = logging.getLogger(__name__)

STAT_KEYS = (
    "received",             # datagrams read from the socket (any sender)
    "accepted",             # frames delivered (drain() / latest())
    "dropped_not_allowed",  # datagrams from senders not on the allow-list
    "malformed",            # datagrams that do not decode (truncated, garbage, wrong arguments)
    "duplicates",           # frames with the newest frame's time again
    "late",                 # frames older than the newest one (reordered)
    "restarts",             # the sender's time jumped back: a restarted stream
    "incomplete",           # frames before every required bone had been seen (no skeleton yet)
    "held",                 # frames that left out a bone seen before (its last pose held)
    "skipped",              # messages not used (other addresses, fingers, unknown bones)
    "overrun",              # frames dropped because nobody drained them
    "errors",               # unexpected errors on the receiver thread (logged)
)


class TimeOrder:
    """Classifies frame times: ``"new"``, ``"duplicate"``, ``"late"``; a frame without a time is new."""

    def __init__(self, restart_s: float = 1.0):
        self.restart_s = float(restart_s)
        self.newest: float | None = None
        self.duplicates = self.late = self.restarts = 0

    def classify(self, t: float | None) -> str:
        if t is None:
            return "new"
        if self.newest is None or t > self.newest:
            self.newest = t
            return "new"
        if t == self.newest:
            self.duplicates += 1
            return "duplicate"
        if self.newest - t > self.restart_s:
            self.restarts += 1
            self.newest = t
            return "new"
        self.late += 1
        return "late"


def _parse_ipv4(text: Any, what: str) -> ipaddress.IPv4Address:
    try:
        return ipaddress.IPv4Address(text)
    except (ipaddress.AddressValueError, ValueError, TypeError):
        raise ValueError(f"{what}: expected an IPv4 address such as 127.0.0.1, got {text!r}") from None


def _parse_network(text: Any) -> ipaddress.IPv4Network:
    try:
        return ipaddress.IPv4Network(text, strict=False)
    except (ipaddress.AddressValueError, ipaddress.NetmaskValueError, ValueError, TypeError):
        raise ValueError(f"expected an IPv4 address or network (192.168.1.20, 192.168.1.0/24), got {text!r}") from None


class VMCSource(LiveSource):
    """Receives VMC packets and delivers 1-frame motions on the ``vmc`` skeleton.

    Args:
        bind: IPv4 address to listen on (default loopback).
        port: UDP port (39539 is VMC's default; 0 picks a free one, see :attr:`address`).
        allow: sender addresses or networks accepted; ``None`` = the bind address, which must
            then be a loopback address.
        timeout: seconds :meth:`wait_for_skeleton` (via :attr:`skeleton`) waits (None: no limit).
        profile: human profile whose roles the skeleton gets (``vmc``).
        fps: nominal rate written into each frame's :class:`Motion`.
        queue: frames kept for :meth:`drain` (oldest dropped when full).
        restart_s: a time this far behind the newest is a restarted stream.
    """

    live = True

    def __init__(self, bind: str = "127.0.0.1", port: int = DEFAULT_PORT, allow: Sequence[str] | None = None,
                 timeout: float | None = None, profile: HumanProfile | str = PROFILE, fps: float = 60.0,
                 queue: int = 256, restart_s: float = 1.0):
        from retargetkit.registry import require_extra

        require_extra("the vmc source", "vmc", ("pythonosc",))
        ip = _parse_ipv4(bind, "bind")
        if allow is None:
            if not ip.is_loopback:
                raise ValueError("allow: required when bind is not a loopback address "
                                 "(list the senders' addresses; the VMC stream is unauthenticated)")
            allow = [str(ip)]
        self._allow = tuple(_parse_network(a) for a in allow)
        if not self._allow:
            raise ValueError("allow: list at least one sender address")
        self._profile = profile if isinstance(profile, HumanProfile) else get_profile(profile)
        self.timeout = None if timeout is None else float(timeout)
        self.fps = float(fps)
        self._allowed_cache: dict[str, bool] = {}
        self._decoders: dict[tuple[str, int], VMCDecoder] = {}
        self._order = TimeOrder(restart_s)
        self._held = HeldPose.empty()
        self._skeleton: Skeleton | None = None
        self._counts = dict.fromkeys(STAT_KEYS, 0)
        self._queue: deque[SourceFrame] = deque(maxlen=max(1, int(queue)))
        self._latest: SourceFrame | None = None
        self._seq = 0
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._closed = False
        self._warned_malformed = False
        self.last_error: str | None = None

        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            except OSError:
                pass
            sock.bind((str(ip), int(port)))
        except OSError as e:
            sock.close()
            raise RetargetkitError(f"vmc: cannot listen on UDP {ip}:{port}: {e.strerror or e}") from None
        sock.settimeout(0.05)
        self._sock = sock
        self.address: tuple[str, int] = sock.getsockname()[:2]
        self._thread = threading.Thread(target=self._run, name=f"vmc-{self.address[1]}", daemon=True)
        self._thread.start()

    # -- public API ------------------------------------------------------------------
    @property
    def skeleton(self) -> Skeleton:
        """The skeleton; waits up to ``timeout`` s for the first complete frame."""
        return self.wait_for_skeleton(self.timeout)

    def describe(self) -> str:
        host, port = self.address
        return f"vmc on {host}:{port}"

    def wait_for_skeleton(self, timeout: float | None = None) -> Skeleton:
        with self._cond:
            self._cond.wait_for(lambda: self._skeleton is not None or self._closed, timeout)
            sk = self._skeleton
            missing = self._held.missing()
        if sk is None:
            host, port = self.address
            if self._closed:
                raise RetargetkitError(f"vmc source on {host}:{port} is closed (no complete frame was received)")
            detail = f" (still missing {', '.join(missing)})" if len(missing) < 15 else ""
            raise SourceNotReady(f"no complete VMC frame received on {host}:{port} within {timeout:g} s{detail}")
        return sk

    def drain(self) -> list[SourceFrame]:
        with self._cond:
            out = list(self._queue)
            self._queue.clear()
        return out

    def latest(self) -> SourceFrame | None:
        return self._latest

    def stats(self) -> dict[str, int]:
        with self._cond:
            out = dict(self._counts)
            out.update(duplicates=self._order.duplicates, late=self._order.late, restarts=self._order.restarts)
        return out

    def is_allowed(self, host: str) -> bool:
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

    def frames(self, idle_timeout: float | None = None) -> Iterator[SourceFrame]:
        """Frames in arrival order until :meth:`close` (or ``idle_timeout`` s without one)."""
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
        return f"VMCSource({host}:{port}, allow={[str(n) for n in self._allow]})"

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
            except Exception as e:  # never let one packet kill the receiver
                self._count("errors")
                self.last_error = f"{type(e).__name__}: {e}"
                log.exception("vmc: unexpected error handling a packet")

    def _count(self, key: str, n: int = 1) -> None:
        with self._cond:
            self._counts[key] += n

    def handle_datagram(self, data: bytes, addr: tuple[str, int], now: float | None = None) -> None:
        """Process one datagram from ``addr`` (the receiver thread calls this)."""
        now = time.monotonic() if now is None else now
        try:
            self._handle(data, addr, now)
        finally:
            self._count("received")

    def _handle(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        if not self.is_allowed(addr[0]):
            self._count("dropped_not_allowed")
            return
        decoder = self._decoders.get(addr)
        if decoder is None:
            if len(self._decoders) >= 64:
                self._decoders.clear()
            decoder = self._decoders[addr] = VMCDecoder()
        try:
            frame = decoder.feed(data)
        except VMCProtocolError as e:
            self._count("malformed")
            self.last_error = str(e)
            if not self._warned_malformed:
                self._warned_malformed = True
                log.warning("vmc: malformed packet from %s:%d (%s); further ones are only counted", addr[0],
                            addr[1], e)
            return
        if frame is not None:
            self._on_frame(frame, now)

    def _on_frame(self, f: VMCFrame, now: float) -> None:
        with self._cond:
            verdict = self._order.classify(f.time)
            self._counts["skipped"] += f.skipped
        if verdict != "new":
            return
        held = self._held.update(dict(f.bones), f.root)
        if self._skeleton is None:
            if not self._held.complete():
                self._count("incomplete")
                return
            try:
                sk = skeleton_from_pose(self._held, self._profile)
            except (ProfileError, ValueError) as e:
                self._count("errors")
                self.last_error = str(e)
                return
            with self._cond:
                self._skeleton = sk
                self._cond.notify_all()
        elif held:
            self._count("held")
        motion = pose_to_motion(self._held, self._skeleton, self.fps)
        with self._cond:
            self._seq += 1
            frame = SourceFrame(motion, self._seq, now)
            if len(self._queue) == self._queue.maxlen:
                self._counts["overrun"] += 1
            self._queue.append(frame)
            self._latest = frame
            self._counts["accepted"] += 1
            self._cond.notify_all()


@dataclass
class VMCSourceConfig(PluginConfig):
    """``{type: vmc, bind: 127.0.0.1, port: 39539, allow: [127.0.0.1], timeout: 5}`` (``timeout``: seconds
    to wait for the first complete frame; default no limit). Binding beyond loopback needs an allow-list:
    the VMC stream is unauthenticated."""

    bind: str = "127.0.0.1"
    port: int = field(default=DEFAULT_PORT, metadata=bounds(0, 65535))
    #: sender addresses or networks; None: the bind address (a loopback one)
    allow: list[str] | None = None
    timeout: float | None = field(default=None, metadata=bounds(0.0))
    profile: str = PROFILE
    fps: float = field(default=60.0, metadata=bounds(1.0))
    queue: int = field(default=256, metadata=bounds(1))
    restart_s: float = field(default=1.0, metadata=bounds(0.0))

    def check(self, c: Checker, context: Any = None) -> None:
        try:
            ip = _parse_ipv4(self.bind, "bind")
        except ValueError:
            raise c.error(f"expected an IPv4 address such as 127.0.0.1, got {self.bind!r}", c.key_of("bind")) from None
        if self.allow is None:
            if not ip.is_loopback:
                raise c.error("required when bind is not a loopback address: list the senders' IPv4 addresses "
                              "(the VMC stream is unauthenticated)", c.key_of("allow"))
            self.allow = [self.bind]
        if not self.allow:
            raise c.error("list at least one sender address", c.key_of("allow"))
        for i, a in enumerate(self.allow):
            try:
                _parse_network(a)
            except ValueError as e:
                raise c.error(str(e), join_key(c.key_of("allow"), i)) from None


def build_vmc_source(cfg: VMCSourceConfig, context: BuildContext) -> VMCSource:
    """Factory registered as source ``vmc`` (with :class:`VMCSourceConfig`)."""
    from retargetkit.registry import require_extra

    require_extra("the vmc source", "vmc", ("pythonosc",))
    path = str(context.config_path) if context.config_path else None
    try:
        prof = get_profile(cfg.profile)
    except (KeyError, ProfileError) as e:
        raise ConfigError(str(e), path, join_key(context.key, "profile")) from None
    try:
        return VMCSource(cfg.bind, cfg.port, cfg.allow, timeout=cfg.timeout, profile=prof, fps=cfg.fps,
                         queue=cfg.queue, restart_s=cfg.restart_s)
    except RetargetkitError as e:
        raise ConfigError(str(e), path, join_key(context.key, "port")) from None


__all__ = ["VMCSource", "VMCSourceConfig", "TimeOrder", "build_vmc_source", "STAT_KEYS"]
