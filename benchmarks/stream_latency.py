"""Streaming step latency of the gan retargeter: a 64-frame window in, one frame of joint angles out.

    python benchmarks/stream_latency.py [--checkpoint PATH] [--steps 500] [--stream fast|reference] [--compare | --against-network]
                                        [--rate HZ] [--json]

Runs on one CPU thread. The input is a real bandai clip when ../shared is
present (else the shipped demo clip is not usable: the model is trained on
the bandai skeleton), fed frame by frame as the teleop loop does; every step
includes feature extraction, the network on the 64-frame buffer and the
twist-angle step. 20 warm-up steps are not counted. Prints p50_ms and p99_ms
(wall clock, of the retargeter's default ``stream: fast`` unless ``--stream``
says otherwise) and cpu_p50_ms / cpu_p99_ms (the thread's CPU time per step:
on a loaded machine the wall-clock tail is the scheduler's, not the step's).
Steps run back to back unless ``--rate`` paces them.

``--compare``: also builds a ``stream: reference`` retargeter and steps both
on the same frames, alternating which goes first, so that both see the same
machine load; adds ``reference_p50_ms``, ``reference_p99_ms`` and
``max_abs_diff_rad`` (largest difference of the two outputs).

``--against-network``: the same, against the network-only step (``stream_refine:
false``: no refinement of the newest frame); adds ``network_p50_ms``,
``network_p99_ms`` and ``p99_ratio`` (this step's p99 over the network-only one's,
issue 21's live-step figure; ``cpu_p99_ratio`` the same for thread CPU time).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", help="GAN checkpoint (default: the bundle's shipped model)")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--stream", choices=("fast", "reference"), default="fast")
    ap.add_argument("--compare", action="store_true", help="interleave with stream: reference")
    ap.add_argument("--against-network", action="store_true",
                    help="interleave with the network-only step (stream_refine: false)")
    ap.add_argument("--rate", type=float, default=0.0,
                    help="pace the steps at this rate (Hz), as a teleop loop does; 0 (default): back to back")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from retargetkit import registry
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.context import BuildContext
    from retargetkit.humans.profiles import with_profile
    from retargetkit.robots.bundle import get_robot

    clips = sorted((SHARED / "data" / "human" / "bandai2").glob("dataset-2_wave-both-hands_normal_*.bvh"))
    if not clips:
        print(f"skipped: ../shared not found ({SHARED}); needs a bandai clip as input")
        return 0
    motion = read_bvh(clips[0])
    motion = motion.with_skeleton(with_profile(motion.skeleton))
    robot = get_robot("torobo")
    def build(stream: str, stream_refine: bool = True):
        config = {"type": "gan", "threads": 1, "stream": stream, "stream_refine": stream_refine}
        if args.checkpoint:
            config["checkpoint"] = args.checkpoint
        g = registry.build("retargeter", "gan", config, BuildContext(robot=robot, human=motion.skeleton))
        g.reset()
        return g

    from retargetkit.errors import CheckpointError

    try:
        gan = build(args.stream)
    except CheckpointError as e:
        print(f"error: {e} (pass --checkpoint PATH)", file=sys.stderr)
        return 2
    if args.compare and args.against_network:
        print("error: give --compare or --against-network, not both", file=sys.stderr)
        return 2
    other = (build("reference" if args.stream == "fast" else "fast") if args.compare
             else build(args.stream, stream_refine=False) if args.against_network else None)
    other_name = "network" if args.against_network else ("reference" if args.stream == "fast" else "fast")
    runs = [(gan, {"wall": [], "cpu": []})] + ([(other, {"wall": [], "cpu": []})] if other is not None else [])
    diff = 0.0
    warmup = 20
    period = 1.0 / args.rate if args.rate > 0 else 0.0
    next_t = time.perf_counter()
    for i in range(args.steps + warmup):
        frame = motion.slice(i % motion.n_frames, i % motion.n_frames + 1)
        if period:
            next_t += period
            time.sleep(max(0.0, next_t - time.perf_counter()))
        qs = []
        for g, rec in (runs if i % 2 == 0 else runs[::-1]):  # alternate which goes first
            t0, c0 = time.perf_counter(), time.thread_time()
            q = g.step(frame)
            dt, dc = time.perf_counter() - t0, time.thread_time() - c0
            if i >= warmup:
                rec["wall"].append(dt * 1e3)
                rec["cpu"].append(dc * 1e3)
            assert np.all(np.isfinite(q))
            qs.append(q)
        if other is not None:
            diff = max(diff, float(np.max(np.abs(qs[0] - qs[1]))))

    def stats(rec, prefix=""):
        w, c = np.array(rec["wall"]), np.array(rec["cpu"])
        return {f"{prefix}p50_ms": float(np.percentile(w, 50)), f"{prefix}p99_ms": float(np.percentile(w, 99)),
                f"{prefix}max_ms": float(w.max()), f"{prefix}cpu_p50_ms": float(np.percentile(c, 50)),
                f"{prefix}cpu_p99_ms": float(np.percentile(c, 99))}

    out = stats(runs[0][1])
    out.update({"steps": len(runs[0][1]["wall"]), "stream": args.stream, "rate_hz": args.rate,
                "window": gan.window, "model_fps": gan.fps, "input_fps": motion.fps,
                "threads": torch.get_num_threads(), "checkpoint": str(gan.checkpoint)})
    if other is not None:
        out.update(stats(runs[1][1], f"{other_name}_"))
        out["max_abs_diff_rad"] = diff
        if args.against_network:
            out["p99_ratio"] = out["p99_ms"] / out["network_p99_ms"]
            out["cpu_p99_ratio"] = out["cpu_p99_ms"] / out["network_cpu_p99_ms"]
    if args.json:
        print(json.dumps(out))
    else:
        print(f"gan streaming step ({args.stream}): p50 {out['p50_ms']:.2f} ms, p99 {out['p99_ms']:.2f} ms, "
              f"max {out['max_ms']:.2f} ms (thread CPU time p50 {out['cpu_p50_ms']:.2f}, p99 {out['cpu_p99_ms']:.2f} ms) "
              f"over {out['steps']} steps (window {out['window']} at {out['model_fps']:g} fps, 1 thread"
              f"{f', paced at {args.rate:g} Hz' if args.rate > 0 else ', back to back'})")
        if other is not None:
            o = f"{other_name}_"
            print(f"  interleaved {other_name}: p50 {out[o + 'p50_ms']:.2f} ms, p99 {out[o + 'p99_ms']:.2f} ms, "
                  f"max {out[o + 'max_ms']:.2f} ms (CPU p50 {out[o + 'cpu_p50_ms']:.2f}, p99 {out[o + 'cpu_p99_ms']:.2f} ms); "
                  f"largest output difference {diff:.2e} rad"
                  + (f"; p99 ratio {out['p99_ratio']:.2f} (CPU {out['cpu_p99_ratio']:.2f})" if args.against_network else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
