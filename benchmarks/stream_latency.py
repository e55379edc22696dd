"""Streaming step latency of the gan retargeter: a 64-frame window in, one frame of joint angles out.

    python benchmarks/stream_latency.py [--checkpoint PATH] [--steps 500] [--json]

Runs on one CPU thread. The input is a real bandai clip when ../shared is
present (else the shipped demo clip is not usable: the model is trained on
the bandai skeleton), fed frame by frame as the teleop loop does; every step
includes feature extraction, the network on the 64-frame buffer and the
twist-angle step. Prints p50_ms and p99_ms.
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
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from retargetkit import registry
    from retargetkit.bvh import read_bvh
    from retargetkit.context import BuildContext
    from retargetkit.profiles import with_profile
    from retargetkit.robot import get_robot

    clips = sorted((SHARED / "data" / "human" / "bandai2").glob("dataset-2_wave-both-hands_normal_*.bvh"))
    if not clips:
        print(f"skipped: ../shared not found ({SHARED}); needs a bandai clip as input")
        return 0
    motion = read_bvh(clips[0])
    motion = motion.with_skeleton(with_profile(motion.skeleton))
    robot = get_robot("torobo")
    config = {"type": "gan", "threads": 1}
    if args.checkpoint:
        config["checkpoint"] = args.checkpoint
    gan = registry.build("retargeter", "gan", config, BuildContext(robot=robot, human=motion.skeleton))
    gan.reset()
    times = []
    for i in range(args.steps + 20):
        frame = motion.slice(i % motion.n_frames, i % motion.n_frames + 1)
        t0 = time.perf_counter()
        q = gan.step(frame)
        dt = time.perf_counter() - t0
        if i >= 20:  # warm-up
            times.append(dt * 1e3)
        assert np.all(np.isfinite(q))
    out = {"p50_ms": float(np.percentile(times, 50)), "p99_ms": float(np.percentile(times, 99)),
           "max_ms": float(np.max(times)), "steps": len(times), "window": gan.window, "model_fps": gan.fps,
           "input_fps": motion.fps, "threads": torch.get_num_threads(), "checkpoint": str(gan.checkpoint)}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"gan streaming step: p50 {out['p50_ms']:.2f} ms, p99 {out['p99_ms']:.2f} ms, max {out['max_ms']:.2f} ms "
              f"over {out['steps']} steps (window {out['window']} at {out['model_fps']:g} fps, 1 thread)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
