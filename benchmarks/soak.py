"""Soak test of the live loop: mocopi UDP on loopback -> teleop loop -> safety, at an accelerated rate.

    python benchmarks/soak.py --minutes 30 --speed 4 [--retargeter mink] [--json]

The shipped demo clip is replayed as mocopi datagrams at ``50 * speed`` Hz in
a loop; the loop commands at ``25 * speed`` Hz. Every ``--sample`` seconds it
records the process's resident memory and the deadline misses so far, and
prints whether memory stays flat (slope over the second half) and whether
missed deadlines grow.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--speed", type=float, default=4.0, help="rate multiplier (input 50x, commands 25x)")
    ap.add_argument("--retargeter", default="mink")
    ap.add_argument("--sample", type=float, default=30.0, help="seconds between samples")
    ap.add_argument("--no-collision", action="store_true", help="safety filter without its self-collision check")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from retargetkit import registry
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.context import BuildContext
    from retargetkit.humans.profiles import with_profile
    from retargetkit.robots.bundle import get_robot
    from retargetkit.live.safety import SafetyConfig, SafetyFilter
    from retargetkit.live.teleop import TeleopLoop
    from retargetkit_mocopi.sender import MocopiReplay, MocopiSender, stream
    from retargetkit_mocopi.source import MocopiSource

    robot = get_robot("torobo")
    motion = read_bvh(ROOT / "retargetkit" / "data" / "demo.bvh")
    motion = motion.with_skeleton(with_profile(motion.skeleton, "mocopi"))
    in_rate, cmd_rate = 50.0 * args.speed, 25.0 * args.speed
    source = MocopiSource(bind="127.0.0.1", port=0, fps=50.0, timeout=5.0)
    replay = MocopiReplay(motion, rate=in_rate)
    stop = threading.Event()
    sender = MocopiSender(*source.address)
    feeder = threading.Thread(target=stream, args=(replay, sender.send), kwargs={"loop": True, "stop": stop}, daemon=True)
    feeder.start()
    human = source.wait_for_skeleton(5.0)
    retargeter = registry.build("retargeter", args.retargeter, {"type": args.retargeter},
                                BuildContext(robot=robot, human=human, mode="live"))
    loop = TeleopLoop(source, robot, {args.retargeter: retargeter}, [], {args.retargeter: SafetyFilter(robot, SafetyConfig(self_collision=not args.no_collision))},
                      rate=cmd_rate)
    samples: list[dict] = []
    t0 = time.monotonic()
    next_sample = [t0]

    def on_tick(lp: TeleopLoop) -> None:
        now = time.monotonic()
        if now >= next_sample[0]:
            next_sample[0] += args.sample
            st = lp.stats
            samples.append({"t_s": round(now - t0, 1), "rss_mb": round(rss_mb(), 1), "commands": st.commands,
                            "deadline_misses": st.deadline_misses, "source_lost": source.stats().get("lost", 0)})
            # keep the loop's own sample lists bounded, as a long-running service would
            for xs in (st.latencies_ms, st.periods_ms, st.compute_ms, st.safety_ms):
                del xs[:-10000]
            if not args.json:
                s = samples[-1]
                print(f"{s['t_s']:8.1f} s  rss {s['rss_mb']:7.1f} MB  commands {s['commands']:8d}  "
                      f"misses {s['deadline_misses']:6d}  lost {s['source_lost']}", flush=True)

    try:
        summary = loop.run(duration=args.minutes * 60.0, on_tick=on_tick)
    finally:
        stop.set()
        feeder.join(timeout=2)
        sender.close()
        source.close()
    half = samples[len(samples) // 2:]
    slope = 0.0
    if len(half) >= 2:
        import numpy as np

        t = np.array([s["t_s"] for s in half]) / 60.0
        m = np.array([s["rss_mb"] for s in half])
        slope = float(np.polyfit(t, m, 1)[0])
    first, second = samples[: len(samples) // 2], samples[len(samples) // 2:]
    miss_rate = lambda ss: ((ss[-1]["deadline_misses"] - ss[0]["deadline_misses"]) / max(1e-9, ss[-1]["t_s"] - ss[0]["t_s"]) * 60
                            if len(ss) >= 2 else 0.0)
    result = {
        "minutes": args.minutes, "speed": args.speed, "input_hz": in_rate, "command_hz": cmd_rate,
        "retargeter": args.retargeter, "commands": summary["commands"],
        "achieved_command_hz": summary["command_rate_hz"],
        "rss_mb_start": samples[0]["rss_mb"] if samples else None, "rss_mb_end": samples[-1]["rss_mb"] if samples else None,
        "rss_slope_mb_per_min_second_half": slope,
        "deadline_misses": summary["deadline_misses"],
        "compute_ms_p99": summary["compute_ms_p99"], "safety_ms_p99": summary["safety_ms_p99"],
        "self_collision_check": not args.no_collision,
        "misses_per_min_first_half": miss_rate(first), "misses_per_min_second_half": miss_rate(second),
        "source": summary.get("source"), "safety": summary.get("safety"), "samples": samples,
    }
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        print()
    else:
        print(json.dumps({k: v for k, v in result.items() if k != "samples"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
