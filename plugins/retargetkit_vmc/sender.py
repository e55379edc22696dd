"""Replay a BVH as a live VMC stream: ``retargetkit vmc-replay FILE.bvh --to HOST:PORT [--rate 30] [--loop]``.

Each frame is one OSC bundle: ``/VMC/Ext/OK 1 3 0 1`` (loaded, calibrated, normal mode,
tracking), ``/VMC/Ext/T`` (seconds since the stream started), ``/VMC/Ext/Root/Pos "root"`` at the
origin and one ``/VMC/Ext/Bone/Pos`` per Unity bone the clip's roles give (see
:func:`.convert.motion_to_tracks`), paced by a monotonic clock at ``--rate`` (the clip resampled).

VMC has no authentication or encryption: the sender sends only to the one IPv4 address given
(a connected UDP socket; multicast and broadcast addresses are refused) and never listens.
"""

from __future__ import annotations

import argparse
import ipaddress
import socket
import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable

from retargetkit.errors import RetargetkitError
from retargetkit.kinematics.motion import Motion

from .convert import motion_to_tracks
from .protocol import BONE_ADDRESS, DEFAULT_PORT, OK_ADDRESS, ROOT_ADDRESS, TIME_ADDRESS

MAX_RATE = 1000.0


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` with an IPv4 literal host."""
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


def _message(address: str, *args: object) -> bytes:
    from pythonosc.osc_message_builder import OscMessageBuilder

    b = OscMessageBuilder(address)
    for a in args:
        b.add_arg(a, OscMessageBuilder.ARG_TYPE_STRING if isinstance(a, str) else
                  OscMessageBuilder.ARG_TYPE_INT if isinstance(a, int) else OscMessageBuilder.ARG_TYPE_FLOAT)
    return b.build().dgram


def bundle(elements: list[bytes]) -> bytes:
    """An OSC bundle (time tag "immediately") of encoded messages, built by python-osc."""
    from pythonosc.osc_bundle import OscBundle
    from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
    from pythonosc.osc_message import OscMessage

    b = OscBundleBuilder(IMMEDIATELY)
    for e in elements:
        b.add_content(OscBundle(e) if e.startswith(b"#bundle") else OscMessage(e))
    return b.build().dgram


class VMCReplay:
    """The VMC bundles of a motion resampled to ``rate``."""

    def __init__(self, motion: Motion, rate: float = 30.0, what: str = "motion"):
        from retargetkit.registry import require_extra

        require_extra("vmc-replay", "vmc", ("pythonosc",))
        if not 0 < rate <= MAX_RATE:
            raise RetargetkitError(f"--rate: expected 0 < rate <= {MAX_RATE:g} frames/s, got {rate:g}")
        if motion.n_frames == 0:
            raise RetargetkitError(f"{what}: has no frames to send")
        self.rate = float(rate)
        self.motion = motion.resample(rate)
        self.tracks = motion_to_tracks(self.motion, what)
        self._ok = _message(OK_ADDRESS, 1, 3, 0, 1)
        self._root = _message(ROOT_ADDRESS, "root", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
        self._bones: list[list[bytes] | None] = [None] * self.n_frames

    @property
    def n_frames(self) -> int:
        return self.tracks.n_frames

    def bone_messages(self, k: int) -> list[bytes]:
        """The ``/VMC/Ext/Bone/Pos`` messages of clip frame ``k`` (cached)."""
        msgs = self._bones[k]
        if msgs is None:
            tr = self.tracks
            msgs = [_message(BONE_ADDRESS, name, *map(float, tr.positions[k, b]), *map(float, tr.rotations[k, b]))
                    for b, name in enumerate(tr.bones)]
            self._bones[k] = msgs
        return msgs

    def frame_datagram(self, index: int, t: float | None = None) -> bytes:
        """The ``index``-th bundle sent (the clip's frame ``index`` modulo its length) at time ``t``
        (default ``index / rate``)."""
        t = index / self.rate if t is None else t
        return bundle([self._ok, _message(TIME_ADDRESS, float(t)), self._root] + self.bone_messages(index % self.n_frames))


class VMCSender:
    """A UDP socket connected to one receiver (sends nowhere else)."""

    def __init__(self, host: str, port: int):
        self.host, self.port = parse_address(f"{host}:{port}")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.connect((self.host, self.port))
        except OSError as e:
            self._sock.close()
            raise RetargetkitError(f"--to: cannot send to {self.host}:{self.port}: {e.strerror or e}") from None

    def send(self, datagram: bytes) -> bool:
        """Send; False when the receiver's port was closed (nobody listening yet)."""
        try:
            self._sock.send(datagram)
            return True
        except ConnectionRefusedError:
            return False
        except OSError as e:
            raise RetargetkitError(f"vmc-replay: sending to {self.host}:{self.port} failed: {e.strerror or e}") from None

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> "VMCSender":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class ReplayStats:
    frames: int = 0
    refused: int = 0
    resyncs: int = 0  # times the pacing fell behind by > 0.25 s and was re-anchored
    elapsed: float = 0.0


def stream(replay: VMCReplay, send: Callable[[bytes], bool], loop: bool = False, duration: float | None = None,
           stop: threading.Event | None = None, stats: ReplayStats | None = None) -> ReplayStats:
    """Send ``replay`` through ``send`` in real time; returns (and updates) ``stats``."""
    st = stats if stats is not None else ReplayStats()
    rate = replay.rate
    clock = time.monotonic
    t0 = clock()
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
            if not send(replay.frame_datagram(i)):
                st.refused += 1
            st.frames += 1
            i += 1
    finally:
        st.elapsed = clock() - t0
    return st


# -- CLI ------------------------------------------------------------------------------
def cmd_vmc_replay(args: argparse.Namespace) -> int:
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import profile_motion

    host, port = parse_address(args.to)
    if args.duration is not None and not args.duration > 0:
        raise RetargetkitError(f"--duration: expected seconds > 0, got {args.duration:g}")
    motion = read_bvh(args.file)
    try:
        motion = profile_motion(motion, args.profile)
    except (KeyError, ValueError) as e:
        raise RetargetkitError(f"{args.file}: {e}") from None
    replay = VMCReplay(motion, args.rate, what=args.file)
    faulty = _faults(args)
    with VMCSender(host, port) as sender:
        send = sender.send if faulty is None else faulty.wrap(sender.send)
        if not args.quiet:
            plan = "looping" if args.loop else f"{replay.n_frames / replay.rate:.1f} s"
            if args.duration is not None:
                plan += f", stopping after {args.duration:g} s"
            print(f"streaming {args.file} to {host}:{port} as VMC (OSC bundles): {replay.n_frames} frames at "
                  f"{replay.rate:g} Hz, {len(replay.tracks.bones)} bones ({plan}); VMC is unauthenticated, "
                  "send only to hosts you trust", file=sys.stderr)
        stats = ReplayStats()
        interrupted = False
        try:
            stream(replay, send, loop=args.loop, duration=args.duration, stats=stats)
        except KeyboardInterrupt:
            interrupted = True
    if not args.quiet:
        extra = f", {stats.refused} refused (nothing listening)" if stats.refused else ""
        if faulty is not None and faulty.injector is not None:
            extra += "; faults: " + ", ".join(f"{k} {v}" for k, v in faulty.injector.counts.items())
        print(f"sent {stats.frames} frames in {stats.elapsed:.1f} s{extra}" + (" (interrupted)" if interrupted else ""),
              file=sys.stderr)
    return 130 if interrupted else 0


class _Faults:
    """The ``--loss/--reorder/--garbage/--silence`` options, applied once the socket exists."""

    def __init__(self, loss: float, reorder: float, garbage: float, silences: list[tuple[float, float]], seed: int):
        self.options = dict(loss=loss, reorder=reorder, garbage=garbage, silences=silences, seed=seed)
        self.injector = None

    def wrap(self, send: Callable[[bytes], bool]) -> Callable[[bytes], bool]:
        from retargetkit.live.faults import FaultySend

        self.injector = FaultySend(send, **self.options)
        return self.injector


def _faults(args: argparse.Namespace) -> _Faults | None:
    from retargetkit.live.faults import parse_silence

    for name in ("loss", "reorder", "garbage"):
        v = getattr(args, name)
        if not 0.0 <= v <= 1.0:
            raise RetargetkitError(f"--{name}: expected a share in [0, 1], got {v:g}")
    try:
        silences = [parse_silence(s) for s in args.silence]
    except ValueError as e:
        raise RetargetkitError(f"--silence: {e}") from None
    if not (args.loss or args.reorder or args.garbage or silences):
        return None
    return _Faults(args.loss, args.reorder, args.garbage, silences, args.seed)


def add_commands(subparsers: "argparse._SubParsersAction") -> None:
    p = subparsers.add_parser(
        "vmc-replay",
        help="stream a BVH as VMC protocol (OSC) bundles over UDP (unauthenticated; sends only to --to)",
        description="Stream a BVH file (any rig with a profile: roles mapped to Unity humanoid bones) as the "
                    "VMC protocol: one OSC bundle per frame at --rate. VMC is unauthenticated and unencrypted; "
                    "packets go only to the one address given.",
    )
    p.add_argument("file", help="BVH file")
    p.add_argument("--to", required=True, metavar="HOST:PORT", help=f"receiver, e.g. 127.0.0.1:{DEFAULT_PORT}")
    p.add_argument("--rate", type=float, default=30.0, help="frames per second sent (default 30)")
    p.add_argument("--loop", action="store_true", help="repeat the clip until --duration or Ctrl-C")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--profile", default=None, help="human profile of the BVH (default: detected)")
    p.add_argument("--loss", type=float, default=0.0, help="test faults: share of frames not sent")
    p.add_argument("--reorder", type=float, default=0.0, help="test faults: share of frames sent after the next")
    p.add_argument("--garbage", type=float, default=0.0, help="test faults: share of frames followed by junk")
    p.add_argument("--silence", action="append", default=[], metavar="START:LENGTH",
                   help="test faults: send nothing for LENGTH s from START s (repeatable)")
    p.add_argument("--seed", type=int, default=0, help="seed of the test faults")
    p.add_argument("--quiet", action="store_true", help="no messages on stderr")
    p.set_defaults(func=cmd_vmc_replay)
