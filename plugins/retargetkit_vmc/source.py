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

import logging
from dataclasses import dataclass, field
from typing import Any, Sequence

from retargetkit.config import Checker, PluginConfig, bounds, join_key
from retargetkit.context import BuildContext
from retargetkit.errors import ConfigError, ProfileError, RetargetkitError, SourceNotReady
from retargetkit.humans.profiles import HumanProfile, get_profile
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.live.udp_source import UdpLiveSource, parse_ipv4, parse_network
from retargetkit.source import SourceFrame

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


class VMCSource(UdpLiveSource):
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


    def __init__(self, bind: str = "127.0.0.1", port: int = DEFAULT_PORT, allow: Sequence[str] | None = None,
                 timeout: float | None = None, profile: HumanProfile | str = PROFILE, fps: float = 60.0,
                 queue: int = 256, restart_s: float = 1.0):
        from retargetkit.registry import require_extra

        require_extra("the vmc source", "vmc", ("pythonosc",))
        self._profile = profile if isinstance(profile, HumanProfile) else get_profile(profile)
        self.timeout = None if timeout is None else float(timeout)
        self.fps = float(fps)
        self._decoders: dict[tuple[str, int], VMCDecoder] = {}
        self._order = TimeOrder(restart_s)
        self._held = HeldPose.empty()
        self._skeleton: Skeleton | None = None
        self._seq = 0
        self._warned_malformed = False

        super().__init__("vmc", bind, port, allow, STAT_KEYS, queue)

    # -- public API ------------------------------------------------------------------
    @property
    def skeleton(self) -> Skeleton:
        """The skeleton; waits up to ``timeout`` s for the first complete frame."""
        return self.wait_for_skeleton(self.timeout)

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

    def stats(self) -> dict[str, int]:
        out = super().stats()
        with self._cond:
            out.update(duplicates=self._order.duplicates, late=self._order.late, restarts=self._order.restarts)
        return out

    def _handle(self, data: bytes, addr: tuple[str, int], now: float) -> None:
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
            ip = parse_ipv4(self.bind, "bind")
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
                parse_network(a)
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
