"""Teleop loop timing under faults: mocopi UDP with loss, reordering, garbage and a 2 s silence -> gan and mink.

    python benchmarks/teleop_timing.py [--duration 120] [--rate 25] [--no-record] [--json]

A mocopi clip (``../shared/data/human/mocopi/chair.bvh`` when present, else the
shipped demo clip on the mocopi profile) is replayed in a loop as mocopi
datagrams on 127.0.0.1 at 50 Hz through a fault injector (10 % of frames
lost, 10 % sent after the next one, 10 % followed by a truncated or random
datagram, nothing at all for 2 s from ``--silence-at`` s). The teleop loop
runs gan and mink together at ``--rate`` with the safety filter, a ``files``
sink (a temporary folder), a ``udp`` sink to a port nobody reads and a
recording, as ``retargetkit teleop`` does. Prints the loop's period p50, p99
and max, the retargeters' deadline misses, the sinks' drops and the source's
counters. The target is a p99 period within 2 ms of the tick (<= 42 ms at 25 Hz).

The loop's threads share the CPUs with whatever else runs; on a machine busy
with other jobs, ``chrt -f 5 python benchmarks/teleop_timing.py`` (root, or
a user with an rtprio limit) measures the loop itself.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"


def unread_udp_port() -> int:
    """A loopback UDP port that nobody reads (bound, then closed)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0, help="seconds of teleop (default 120)")
    ap.add_argument("--rate", type=float, default=25.0, help="command rate, Hz (default 25)")
    ap.add_argument("--silence-at", type=float, default=None,
                    help="start of the 2 s silence, s (default: 10, or a third of a shorter run)")
    ap.add_argument("--no-record", action="store_true", help="no recording")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from retargetkit import registry
    from retargetkit.context import BuildContext
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import with_profile
    from retargetkit.live.recording import RecordingWriter
    from retargetkit.live.safety import SafetyConfig, SafetyFilter
    from retargetkit.live.teleop import TeleopLoop
    from retargetkit.robots.bundle import get_robot
    from retargetkit.live.faults import FaultySend
    from retargetkit_mocopi.sender import MocopiReplay, MocopiSender, stream
    from retargetkit_mocopi.source import MocopiSource

    clip = SHARED / "data" / "human" / "mocopi" / "chair.bvh"
    if not clip.is_file():
        clip = ROOT / "retargetkit" / "data" / "demo.bvh"
    motion = read_bvh(clip)
    motion = motion.with_skeleton(with_profile(motion.skeleton, "mocopi"))
    robot = get_robot("torobo")
    silence_at = args.silence_at if args.silence_at is not None else min(10.0, args.duration / 3)

    source = MocopiSource(bind="127.0.0.1", port=0, allow=["127.0.0.1"], fps=50.0, timeout=10.0)
    replay = MocopiReplay(motion, rate=50.0)
    sender = MocopiSender(*source.address)
    faulty = FaultySend(sender.send, loss=0.1, reorder=0.1, garbage=0.1, silences=[(silence_at, 2.0)],
                        keep=replay.definition_datagram(), seed=7)
    stop = threading.Event()
    feeder = threading.Thread(target=stream, args=(replay, faulty), kwargs={"loop": True, "stop": stop},
                              name="mocopi-replay", daemon=True)
    feeder.start()
    work = Path(tempfile.mkdtemp(prefix="teleop-timing-"))
    udp_port = unread_udp_port()
    try:
        human = source.wait_for_skeleton(10.0)
        ctx = BuildContext(robot=robot, human=human, fps=50.0, mode="live")
        retargeters = {name: registry.build("retargeter", name, {"type": name}, ctx) for name in ("gan", "mink")}
        sinks = [registry.build("sink", "files", {"type": "files", "dir": str(work / "out")}, ctx),
                 registry.build("sink", "udp", {"type": "udp", "to": f"127.0.0.1:{udp_port}"}, ctx)]
        safety = {n: SafetyFilter(robot, SafetyConfig()) for n in retargeters}
        recorder = None if args.no_record else RecordingWriter(work / "rec.jsonl", None, robot.name, robot.joint_names)
        loop = TeleopLoop(source, robot, retargeters, sinks, safety, rate=args.rate, recorder=recorder)
        t0 = time.monotonic()
        summary = loop.run(duration=args.duration)
        wall = time.monotonic() - t0
    finally:
        stop.set()
        feeder.join(timeout=2)
        sender.close()
        source.close()
        shutil.rmtree(work, ignore_errors=True)
    periods = np.asarray(loop.stats.periods_ms)
    tick_ms = 1000.0 / args.rate
    result = {
        "duration_s": args.duration, "wall_s": round(wall, 1), "rate_hz": args.rate, "clip": clip.name,
        "retargeters": list(retargeters), "commands": summary["commands"],
        "command_rate_hz": summary["command_rate_hz"],
        "period_ms_p50": float(np.percentile(periods, 50)), "period_ms_p99": float(np.percentile(periods, 99)),
        "period_ms_max": float(periods.max()), "tick_ms": tick_ms,
        "target_p99_ms": tick_ms + 2.0, "target_met": bool(np.percentile(periods, 99) <= tick_ms + 2.0),
        "deadline_misses": summary.get("deadline_misses"),
        "deadline_misses_by_retargeter": summary.get("retargeter_deadline_misses"),
        "overruns": summary.get("overruns"),
        "compute_ms_p99": summary.get("compute_ms_p99"), "latency_ms_p99": summary.get("latency_ms_p99"),
        "safety_ms_p99": summary.get("safety_ms_p99"),
        "sinks": summary.get("sinks"), "recorder": summary.get("recorder"),
        "source": summary.get("source"), "faults_sent": faulty.counts,
        "retargeter_failures": {n: f["failures"] for n, f in summary["retargeter_failures"].items()},
        "sink_errors": summary.get("sink_errors"), "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"teleop timing: {result['commands']} ticks at {result['command_rate_hz']:.2f} Hz over {wall:.1f} s, "
          f"gan + mink, {os.cpu_count()} CPUs")
    print(f"  period p50 {result['period_ms_p50']:.2f} ms  p99 {result['period_ms_p99']:.2f} ms  "
          f"max {result['period_ms_max']:.2f} ms  (target p99 <= {tick_ms + 2:.0f} ms: "
          f"{'met' if result['target_met'] else 'MISSED'})")
    by = result["deadline_misses_by_retargeter"] or {}
    print(f"  deadline misses {result['deadline_misses']}"
          + (" (" + ", ".join(f"{n} {v}" for n, v in by.items()) + ")" if by else "")
          + f", overruns {result['overruns']}, compute p99 {result['compute_ms_p99'] or float('nan'):.1f} ms, "
            f"safety p99 {result['safety_ms_p99'] or float('nan'):.1f} ms, "
            f"latency p99 {result['latency_ms_p99'] or float('nan'):.1f} ms")
    for name, st in (result["sinks"] or {}).items():
        print(f"  {name}: " + ", ".join(f"{k} {v}" for k, v in st.items()))
    if result["recorder"]:
        print("  recording: " + ", ".join(f"{k} {v}" for k, v in result["recorder"].items()))
    src = result["source"] or {}
    print("  source: " + ", ".join(f"{k} {src.get(k, 0)}" for k in ("accepted", "lost", "late", "duplicates",
                                                                      "malformed")))
    print("  faults sent: " + ", ".join(f"{k} {v}" for k, v in faulty.counts.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
