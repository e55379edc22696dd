"""Cost of the safety filter per command, with and without its self-collision check.

    python benchmarks/safety.py [--json]

Runs the filter on two command streams of the Torobo bundle at 25 Hz: the
mink retargeter's output on the shipped demo clip (free motion), and a
scripted motion that drives both hands into the torso (the check blocks most
commands). Prints per-command time (p50 / p99 / max, ms), ``collision_blocked``
and the colliding commands left (MuJoCo's collision detection, as the metrics
count them), each with the check on and off, in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
# both hands in the torso (tests/test_teleop_trust.py)
HANDS_IN_TORSO = [0.0, 0.0, 0.0, 1.353, -0.022, -1.5, 1.967, 1.553, 0.465, 1.009, 3.542, -0.132, -1.844, 2.253,
                  -0.161, 0.917, 0.594, 0.0, 0.0, 0.0]


def run(robot, targets: np.ndarray, collision: bool) -> dict:
    from retargetkit.evaluation.metrics import self_collisions
    from retargetkit.live.safety import SafetyConfig, SafetyFilter
    from retargetkit.trajectory import JointTrajectory

    f = SafetyFilter(robot, SafetyConfig(self_collision=collision))
    out, ms = [], []
    for i, q in enumerate(targets):
        t0 = time.perf_counter()
        out.append(f.step(q, i * 0.04))
        ms.append((time.perf_counter() - t0) * 1e3)
    q = np.array(out)
    hits = self_collisions(robot, JointTrajectory(robot.joint_names, np.arange(len(q)) * 0.04, q))
    return {"commands": len(q), "ms_p50": float(np.percentile(ms, 50)), "ms_p99": float(np.percentile(ms, 99)),
            "ms_max": float(np.max(ms)), "collision_blocked": f.counts.get("collision_blocked", 0),
            "colliding_commands": hits["self_collision_frames"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from retargetkit import registry
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.context import BuildContext
    from retargetkit.humans.profiles import with_profile
    from retargetkit.robots.bundle import get_robot

    robot = get_robot("torobo")
    motion = read_bvh(ROOT / "retargetkit" / "data" / "demo.bvh")
    motion = motion.with_skeleton(with_profile(motion.skeleton, "mocopi"))
    mink = registry.build("retargeter", "mink", {"type": "mink"}, BuildContext(robot=robot, human=motion.skeleton))
    free = mink.retarget(motion).q
    a = np.clip(np.arange(200) / 50.0, 0, 1)[:, None]
    scripted = (1 - a) * robot.home + a * np.array(HANDS_IN_TORSO)
    result = {}
    for name, targets in (("demo_mink", free), ("hands_into_torso", scripted)):
        for collision in (False, True):
            result[f"{name}/{'check' if collision else 'no_check'}"] = run(robot, targets, collision)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{'stream / check':<28} {'commands':>8} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'blocked':>8} {'colliding':>9}")
        for k, r in result.items():
            print(f"{k:<28} {r['commands']:>8} {r['ms_p50']:>7.3f} {r['ms_p99']:>7.3f} {r['ms_max']:>7.2f} "
                  f"{r['collision_blocked']:>8} {r['colliding_commands']:>9}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
