"""The live ``mocopi`` motion source: a UDP receiver thread.

Security: the mocopi stream is plain UDP with no authentication, so anyone
who can reach the port can inject poses. The source therefore binds to
loopback by default and drops datagrams whose sender address is not on the
``allow`` list (default: the bind address when it is a loopback address;
for any other bind address ``allow`` must be given).

Datagrams are decoded on the receiver thread. Frames are ordered by their
counter ``fnum``: a frame older than the newest one is dropped as ``late``
(as ``duplicate`` when that number was already seen), and gaps are counted
as ``lost`` (a late frame that fills a gap is taken off ``lost``). A counter
that jumps back by more than ``restart_gap`` frames, or jumps back while
``uttm`` moves forward by more than half a second, is taken as the sender
restarting its stream (counted as ``restarts``; ``seq`` starts again).
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Sequence

from retargetkit.config import Checker, PluginConfig, bounds, join_key
from retargetkit.context import BuildContext
from retargetkit.errors import ConfigError, ProfileError, RetargetkitError, SourceNotReady
from retargetkit.humans.profiles import HumanProfile, get_profile
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.live.udp_source import UdpLiveSource, parse_ipv4, parse_network
from retargetkit.source import SourceFrame

from .convert import PROFILE, BoneLayout, BoneMismatchError, frame_to_motion, skeleton_from_definition
from .protocol import DEFAULT_PORT, FrameMessage, ProtocolError, SkeletonDefinition, decode

log = logging.getLogger(__name__)

STAT_KEYS = (
    "received",              # datagrams read from the socket (any sender)
    "accepted",              # frames delivered (frames() / latest())
    "dropped_not_allowed",   # datagrams from senders not on the allow-list
    "duplicates",            # frames whose fnum was already seen
    "late",                  # frames older than the newest one
    "lost",                  # fnum gaps never filled
    "malformed",             # datagrams that do not decode (truncated, garbage)
    "definitions",           # skeleton definitions received (valid ones)
    "rejected_definitions",  # definitions that do not fit the profile (old skeleton kept)
    "skeleton_changes",      # definitions adopted that changed the skeleton (the first included)
    "before_definition",     # frames that came before any definition (not delivered)
    "mismatched",            # frames whose bones do not match the current skeleton
    "restarts",              # sender restarted its frame counter
    "overrun",               # frames dropped because frames() was not consuming
    "errors",                # unexpected errors on the receiver thread (logged)
)


class FrameOrder:
    """Classifies frame counters: ``"new"``, ``"duplicate"`` or ``"late"``.

    Keeps the counts of duplicates, late frames, lost frames and restarts.
    Only numbers within ``window`` of the newest are remembered.
    """

    def __init__(self, window: int = 1024, restart_gap: int = 250, restart_uttm: float = 0.5):
        self.window = window
        self.restart_gap = restart_gap
        self.restart_uttm = restart_uttm
        self.newest: int | None = None
        self.newest_uttm: float | None = None
        self._seen: set[int] = set()
        self._seen_order: deque[int] = deque()
        self._missing: set[int] = set()
        self.duplicates = self.late = self.lost = self.restarts = 0

    def _restart(self, fnum: int, uttm: float | None) -> bool:
        assert self.newest is not None
        if self.newest - fnum > self.restart_gap:
            return True
        return uttm is not None and self.newest_uttm is not None and uttm > self.newest_uttm + self.restart_uttm

    def _accept(self, fnum: int, uttm: float | None) -> str:
        self.newest, self.newest_uttm = fnum, uttm
        self._seen.add(fnum)
        self._seen_order.append(fnum)
        floor = fnum - self.window
        while self._seen_order and self._seen_order[0] < floor:
            self._seen.discard(self._seen_order.popleft())
        if self._missing and len(self._missing) > self.window:
            self._missing = {m for m in self._missing if m >= floor}
        return "new"

    def classify(self, fnum: int, uttm: float | None = None) -> str:
        if self.newest is None:
            return self._accept(fnum, uttm)
        if fnum > self.newest:
            gap = fnum - self.newest - 1
            if gap:
                self.lost += gap
                if gap <= self.window:
                    self._missing.update(range(self.newest + 1, fnum))
            return self._accept(fnum, uttm)
        if self._restart(fnum, uttm):
            self.restarts += 1
            self._seen.clear()
            self._seen_order.clear()
            self._missing.clear()
            return self._accept(fnum, uttm)
        if fnum in self._seen:
            self.duplicates += 1
            return "duplicate"
        if fnum in self._missing:
            self._missing.discard(fnum)
            self.lost -= 1
        self.late += 1
        return "late"


class MocopiSource(UdpLiveSource):
    """Receives mocopi UDP datagrams and delivers 1-frame motions.

    Args:
        bind: IPv4 address to listen on (default loopback).
        port: UDP port (12351 is mocopi's default; 0 picks a free one, see :attr:`address`).
        allow: sender addresses or networks accepted; ``None`` = the bind
            address, which must then be a loopback address.
        timeout: seconds :attr:`skeleton` waits for the first definition (None: no limit).
        profile: human profile whose roles the skeleton gets.
        fps: nominal rate written into each frame's :class:`Motion`.
        queue: frames kept for :meth:`frames` (oldest dropped when full).
    """


    def __init__(self, bind: str = "127.0.0.1", port: int = DEFAULT_PORT, allow: Sequence[str] | None = None,
                 timeout: float | None = None, profile: HumanProfile | str = PROFILE, fps: float = 50.0, queue: int = 256):
        self._profile = profile if isinstance(profile, HumanProfile) else get_profile(profile)
        self.timeout = None if timeout is None else float(timeout)
        self.fps = float(fps)
        self._order = FrameOrder()
        self._layout: BoneLayout | None = None
        self._definition: SkeletonDefinition | None = None

        super().__init__("mocopi", bind, port, allow, STAT_KEYS, queue)

    # -- public API ------------------------------------------------------------------
    @property
    def skeleton(self) -> Skeleton:
        """The current skeleton; waits up to ``timeout`` s for the first definition."""
        return self.wait_for_skeleton(self.timeout)

    def wait_for_skeleton(self, timeout: float | None = None) -> Skeleton:
        """The skeleton once a definition arrived; waits up to ``timeout`` s (None: no limit)."""
        with self._cond:
            self._cond.wait_for(lambda: self._layout is not None or self._closed, timeout)
            layout = self._layout
        if layout is None:
            host, port = self.address
            if self._closed:
                raise RetargetkitError(f"mocopi source on {host}:{port} is closed (no skeleton definition was received)")
            raise SourceNotReady(f"no mocopi skeleton definition received on {host}:{port} within {timeout:g} s")
        return layout.skeleton

    @property
    def layout(self) -> BoneLayout | None:
        """Current skeleton and bone-id order (None before the first definition)."""
        return self._layout

    def stats(self) -> dict[str, int]:
        """Counters (see ``STAT_KEYS``)."""
        out = super().stats()
        with self._cond:
            out.update(duplicates=self._order.duplicates, late=self._order.late, lost=self._order.lost,
                       restarts=self._order.restarts)
        return out

    def _handle(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        try:
            msg = decode(data)
        except ProtocolError as e:
            self._count("malformed")
            self.last_error = str(e)
            return
        if isinstance(msg, SkeletonDefinition):
            self._on_definition(msg)
        else:
            self._on_frame(msg, now)

    def _on_definition(self, d: SkeletonDefinition) -> None:
        self._count("definitions")
        if d.same_skeleton(self._definition):
            return
        try:
            layout = skeleton_from_definition(d, self._profile)
        except (ProfileError, ProtocolError, ValueError) as e:
            self._count("rejected_definitions")
            self.last_error = str(e)
            log.warning("mocopi: skeleton definition rejected (%s); keeping the current skeleton", e)
            return
        with self._cond:
            if self._layout is not None and self._layout.bone_ids != layout.bone_ids:
                log.info("mocopi: skeleton changed from %d to %d bones", len(self._layout.bone_ids), len(layout.bone_ids))
            self._definition, self._layout = d, layout
            self._counts["skeleton_changes"] += 1
            self._cond.notify_all()

    def _on_frame(self, f: FrameMessage, now: float) -> None:
        with self._cond:
            verdict = self._order.classify(f.fnum, f.uttm)
        if verdict != "new":
            return
        layout = self._layout
        if layout is None:
            # decodable with the default table, but bone lengths come only from a definition
            self._count("before_definition")
            return
        try:
            motion = frame_to_motion(f, layout, self.fps)
        except BoneMismatchError as e:
            self._count("mismatched")
            self.last_error = str(e)
            return
        frame = SourceFrame(motion, f.fnum, now)
        with self._cond:
            if len(self._queue) == self._queue.maxlen:
                self._counts["overrun"] += 1
            self._queue.append(frame)
            self._latest = frame
            self._counts["accepted"] += 1
            self._cond.notify_all()


@dataclass
class MocopiSourceConfig(PluginConfig):
    """``{type: mocopi, bind: 127.0.0.1, port: 12351, allow: [127.0.0.1], timeout: 60}``
    (``timeout``: seconds to wait for the device; default no limit). Binding beyond loopback
    needs an allow-list: the mocopi stream is unauthenticated."""

    bind: str = "127.0.0.1"
    port: int = field(default=DEFAULT_PORT, metadata=bounds(0, 65535))
    #: sender addresses or networks; None: the bind address (a loopback one)
    allow: list[str] | None = None
    timeout: float | None = field(default=None, metadata=bounds(0.0))
    profile: str = PROFILE
    fps: float = field(default=50.0, metadata=bounds(1.0))
    queue: int = field(default=256, metadata=bounds(1))

    def check(self, c: Checker, context: Any = None) -> None:
        try:
            ip = parse_ipv4(self.bind, "bind")
        except ValueError:
            raise c.error(f"expected an IPv4 address such as 127.0.0.1 (mocopi needs an IPv4 literal), got {self.bind!r}",
                          c.key_of("bind")) from None
        if self.allow is None:
            if not ip.is_loopback:
                raise c.error("required when bind is not a loopback address: list the senders' IPv4 addresses "
                              "(the mocopi stream is unauthenticated)", c.key_of("allow"))
            self.allow = [self.bind]
        if not self.allow:
            raise c.error("list at least one sender address", c.key_of("allow"))
        for i, a in enumerate(self.allow):
            try:
                parse_network(a)
            except ValueError as e:
                raise c.error(str(e), join_key(c.key_of("allow"), i)) from None


def build_mocopi_source(cfg: MocopiSourceConfig, context: BuildContext) -> MocopiSource:
    """Factory registered as source ``mocopi`` (with :class:`MocopiSourceConfig`)."""
    path = str(context.config_path) if context.config_path else None
    try:
        prof = get_profile(cfg.profile)
    except KeyError as e:
        raise ConfigError(str(e), path, join_key(context.key, "profile")) from None
    try:
        return MocopiSource(cfg.bind, cfg.port, cfg.allow, timeout=cfg.timeout, profile=prof, fps=cfg.fps, queue=cfg.queue)
    except RetargetkitError as e:
        raise ConfigError(str(e), path, join_key(context.key, "port")) from None


__all__ = ["MocopiSource", "MocopiSourceConfig", "FrameOrder", "build_mocopi_source", "STAT_KEYS"]
