"""Replay a mocopi-profile BVH as a live mocopi UDP stream.

``retargetkit mocopi-replay FILE.bvh --to HOST:PORT [--rate 50] [--loop] [--duration S]``
sends a skeleton definition first and then every ~2 s, and frames at
``--rate`` (the clip resampled from its own fps), ``fnum`` counting up from 1
and ``uttm`` set to the wall-clock time of sending, paced by a monotonic
clock.

``--layout current`` (the default) sends what the current mocopi app sends:
``time`` as float32 seconds since the stream started (0.02, 0.04, ... at
50 Hz) and a 6-byte ``tmcd`` timecode chunk after ``uttm`` (1605-byte
frames for 27 bones); its layout is not documented, receivers skip it by
length, and this sender writes hours, minutes, seconds and frames as uint8
and the frame rate as uint16. ``--layout old`` sends the earlier layout:
``time`` 0 and no ``tmcd`` (1591-byte frames, as in the captured sample).

The mocopi protocol has no authentication or encryption: whoever receives
the datagrams can read the poses, and a receiver cannot tell this sender
from any other one on the network. The sender therefore sends only to the
one IPv4 address given (a connected UDP socket; multicast and broadcast
addresses are refused) and never listens.
"""

from __future__ import annotations

import argparse
import ipaddress
import socket
import struct
import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable

from retargetkit.errors import RetargetkitError
from retargetkit.kinematics.motion import Motion

from .convert import check_mocopi_skeleton, definition_from_skeleton, motion_transforms
from .protocol import DEFAULT_PORT, FrameMessage, Header, SenderInfo, encode_btrs, encode_definition, encode_frame_parts

DEFINITION_INTERVAL = 2.0
MAX_RATE = 1000.0
LAYOUTS = ("current", "old")


def timecode(seconds: float, rate: float) -> bytes:
    """The 6-byte ``tmcd`` value this sender writes: hh, mm, ss, ff (uint8) and the rate (uint16)."""
    fps = max(1, int(round(rate)))
    frames = int(round(seconds * rate))
    ff, total = frames % fps, frames // fps
    return struct.pack("<BBBBH", (total // 3600) % 256, (total // 60) % 60, total % 60, ff % 256, min(fps, 0xFFFF))


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` with an IPv4 literal host (as the mocopi app requires)."""
    host, sep, port_text = str(text).rpartition(":")
    try:
        ip = ipaddress.IPv4Address(host)
        port = int(port_text)
    except ValueError:
        raise RetargetkitError(
            f"--to: expected HOST:PORT with an IPv4 address, e.g. 127.0.0.1:{DEFAULT_PORT}, got {text!r}") from None
    if not sep or not 1 <= port <= 65535:
        raise RetargetkitError(f"--to: port must be 1..65535, got {port_text!r}")
    if ip.is_multicast or ip == ipaddress.IPv4Address("255.255.255.255") or ip.is_unspecified:
        raise RetargetkitError(f"--to: {ip} is not a single host; give the receiving machine's IPv4 address")
    return str(ip), port


class MocopiReplay:
    """The datagrams of a mocopi-layout motion resampled to ``rate``."""

    def __init__(self, motion: Motion, rate: float = 50.0, sender: SenderInfo | None = None, what: str = "motion",
                 layout: str = "current"):
        if layout not in LAYOUTS:
            raise RetargetkitError(f"--layout: expected one of {', '.join(LAYOUTS)}, got {layout!r}")
        self.layout = layout
        if not 0 < rate <= MAX_RATE:
            raise RetargetkitError(f"--rate: expected 0 < rate <= {MAX_RATE:g} frames/s, got {rate:g}")
        check_mocopi_skeleton(motion.skeleton, what)
        if motion.n_frames == 0:
            raise RetargetkitError(f"{what}: has no frames to send")
        self.rate = float(rate)
        self.motion = motion.resample(rate)
        self.sender = sender or SenderInfo()
        self.header = Header()
        self.bone_ids, self.transforms = motion_transforms(self.motion)
        self.definition = definition_from_skeleton(self.motion.skeleton, self.header, self.sender)
        self._definition_bytes = encode_definition(self.definition)
        self._btrs: list[bytes | None] = [None] * self.motion.n_frames

    @property
    def n_frames(self) -> int:
        return self.motion.n_frames

    def definition_datagram(self) -> bytes:
        return self._definition_bytes

    def _time_and_extra(self, index: int) -> tuple[int, tuple[tuple[str, bytes], ...]]:
        """The ``time`` leaf (raw uint32) and extra leaves of the ``index``-th frame sent, per the layout."""
        if self.layout == "old":
            return 0, ()
        seconds = (index + 1) / self.rate
        return struct.unpack("<I", struct.pack("<f", seconds))[0], (("tmcd", timecode(seconds, self.rate)),)

    def frame_message(self, index: int, fnum: int, uttm: float | None) -> FrameMessage:
        time_leaf, extra = self._time_and_extra(index)
        return FrameMessage(fnum, self.bone_ids, self.transforms[index % self.n_frames], time_leaf, uttm, self.header,
                            self.sender, extra)

    def frame_datagram(self, index: int, fnum: int, uttm: float | None = None) -> bytes:
        """The ``index``-th frame sent (the clip's frame ``index`` modulo its length) with counter ``fnum``."""
        k = index % self.n_frames
        btrs = self._btrs[k]
        if btrs is None:
            btrs = self._btrs[k] = encode_btrs(self.bone_ids, self.transforms[k])
        time_leaf, extra = self._time_and_extra(index)
        return encode_frame_parts(fnum & 0xFFFFFFFF, btrs, time_leaf, uttm, self.header, self.sender, extra)


class MocopiSender:
    """A UDP socket connected to one receiver (sends nowhere else)."""

    def __init__(self, host: str, port: int):
        self.host, self.port = parse_address(f"{host}:{port}")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.connect((self.host, self.port))
        except OSError as e:
            self._sock.close()
            raise RetargetkitError(f"--to: cannot send to {self.host}:{self.port}: {e.strerror or e}") from None
        self.local_address: str = self._sock.getsockname()[0]

    def sender_info(self) -> SenderInfo:
        return SenderInfo.for_address(self.local_address, self.port)

    def send(self, datagram: bytes) -> bool:
        """Send; False when the receiver's port was closed (ICMP refused: no one listening yet)."""
        try:
            self._sock.send(datagram)
            return True
        except ConnectionRefusedError:
            return False
        except OSError as e:
            raise RetargetkitError(f"mocopi-replay: sending to {self.host}:{self.port} failed: {e.strerror or e}") from None

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> "MocopiSender":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class ReplayStats:
    frames: int = 0
    definitions: int = 0
    refused: int = 0
    resyncs: int = 0  # times the pacing fell behind by > 0.25 s and was re-anchored
    elapsed: float = 0.0


def stream(replay: MocopiReplay, send: Callable[[bytes], bool], loop: bool = False, duration: float | None = None,
           definition_interval: float = DEFINITION_INTERVAL, stop: threading.Event | None = None,
           stats: ReplayStats | None = None, start_fnum: int = 1) -> ReplayStats:
    """Send ``replay`` through ``send`` in real time; returns (and updates) ``stats``."""
    st = stats if stats is not None else ReplayStats()
    rate = replay.rate
    clock = time.monotonic
    t0 = clock()
    next_definition = t0
    i = 0
    try:
        while not (stop is not None and stop.is_set()):
            if not loop and i >= replay.n_frames:
                break
            if duration is not None and i / rate >= duration:
                break
            due = t0 + i / rate
            now = clock()
            if due > now:
                if stop is not None:
                    if stop.wait(due - now):
                        break
                else:
                    time.sleep(due - now)
            elif now - due > 0.25:  # suspended or overloaded: do not burst to catch up
                t0 = now - i / rate
                st.resyncs += 1
            now = clock()
            if now >= next_definition:
                if not send(replay.definition_datagram()):
                    st.refused += 1
                st.definitions += 1
                next_definition = max(next_definition + definition_interval, now)
            if not send(replay.frame_datagram(i, start_fnum + i, time.time())):
                st.refused += 1
            st.frames += 1
            i += 1
    finally:
        st.elapsed = clock() - t0
    return st


# -- CLI ------------------------------------------------------------------------------
def cmd_mocopi_replay(args: argparse.Namespace) -> int:
    from retargetkit.formats.bvh import read_bvh

    host, port = parse_address(args.to)
    if args.duration is not None and not args.duration > 0:
        raise RetargetkitError(f"--duration: expected seconds > 0, got {args.duration:g}")
    motion = read_bvh(args.file)
    with MocopiSender(host, port) as sender:
        replay = MocopiReplay(motion, args.rate, sender.sender_info(), what=args.file, layout=args.layout)
        length = replay.n_frames / replay.rate
        if not args.quiet:
            plan = "looping" if args.loop else f"{length:.1f} s"
            if args.duration is not None:
                plan += f", stopping after {args.duration:g} s"
            print(f"streaming {args.file} to {host}:{port} as mocopi UDP: {replay.n_frames} frames at "
                  f"{replay.rate:g} Hz ({plan}); the mocopi protocol is unauthenticated, send only to hosts you trust",
                  file=sys.stderr)
        stats = ReplayStats()
        interrupted = False
        try:
            stream(replay, sender.send, loop=args.loop, duration=args.duration, stats=stats)
        except KeyboardInterrupt:
            interrupted = True
    if not args.quiet:
        extra = f", {stats.refused} refused (nothing listening)" if stats.refused else ""
        print(f"sent {stats.frames} frames and {stats.definitions} definitions in {stats.elapsed:.1f} s{extra}"
              + (" (interrupted)" if interrupted else ""), file=sys.stderr)
    return 130 if interrupted else 0


def add_commands(subparsers: "argparse._SubParsersAction") -> None:
    p = subparsers.add_parser(
        "mocopi-replay",
        help="stream a mocopi BVH as live mocopi UDP datagrams (unauthenticated; sends only to --to)",
        description="Stream a mocopi-profile BVH file as a Sony mocopi UDP stream: a skeleton definition first "
                    "and every ~2 s, then frames at --rate. The mocopi protocol is unauthenticated and unencrypted; "
                    "datagrams go only to the one address given.",
    )
    p.add_argument("file", help="mocopi BVH file (27 joints root..r_toes)")
    p.add_argument("--to", required=True, metavar="HOST:PORT", help=f"receiver, e.g. 127.0.0.1:{DEFAULT_PORT}")
    p.add_argument("--rate", type=float, default=50.0, help="frames per second sent (default 50, mocopi's rate)")
    p.add_argument("--loop", action="store_true", help="repeat the clip until --duration or Ctrl-C")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--layout", choices=LAYOUTS, default="current",
                   help="frame layout: current app (float32 time, tmcd chunk; default) or old (time 0, no tmcd)")
    p.add_argument("--quiet", action="store_true", help="no messages on stderr")
    p.set_defaults(func=cmd_mocopi_replay)
