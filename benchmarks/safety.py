"""Cost of the safety filter per command, with and without its self-collision check, and what braking costs.

    python benchmarks/safety.py [--json]

Runs the filter on three command streams of the Torobo bundle at 25 Hz: the
mink retargeter's output on the shipped demo clip (free motion), a scripted
motion that drives both hands into the torso (the check blocks most
commands), and 300 random targets (seed 0, up to 1 rad beyond the ranges).
Each stream goes through the filter with the check off, with the collision
stop before issue 24 (``cut``: the blocked command shortened towards the last
one, or held, in one tick) and with the predictive braking stop (``brake``,
the filter's own), in the same run. Prints per-command time (p50 / p99 / max,
ms), ``collision_blocked``, the colliding commands left (MuJoCo's collision
detection, as the metrics count them), the commands that exceed the
acceleration limits (and the worst, as a multiple of the limit), the
smallest clearance between the kept-apart bodies over the stream (mm), the
time of the first blocked command and the RMS joint error against the
stream's targets (rad: the tracking the check costs).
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
DT = 0.04
# both hands in the torso (tests/test_teleop_trust.py)
HANDS_IN_TORSO = [0.0, 0.0, 0.0, 1.353, -0.022, -1.5, 1.967, 1.553, 0.465, 1.009, 3.542, -0.132, -1.844, 2.253,
                  -0.161, 0.917, 0.594, 0.0, 0.0, 0.0]


def cut_filter(robot, config):
    """A safety filter with the collision stop before issue 24: the blocked step halved up to 5 times, else held,
    in one tick (``CollisionGuard.backtrack``), whatever the acceleration that takes."""
    from retargetkit.live.safety import SafetyFilter

    class CutFilter(SafetyFilter):
        def _collision_step(self, q_new, v_new, dt):
            q_safe = self.collision.backtrack(self.q, q_new, margin=self.config.collision_margin)
            return q_safe, (q_safe - self.q) / dt, q_safe is not q_new

    return CutFilter(robot, config)


def run(robot, targets: np.ndarray, mode: str, guard) -> dict:
    from retargetkit.evaluation.metrics import self_collisions
    from retargetkit.live.safety import SafetyConfig, SafetyFilter
    from retargetkit.trajectory import JointTrajectory

    config = SafetyConfig(self_collision=mode != "off")
    f = cut_filter(robot, config) if mode == "cut" else SafetyFilter(robot, config)
    out, ms, first_blocked = [], [], None
    for i, q in enumerate(targets):
        t0 = time.perf_counter()
        out.append(f.step(q, i * DT))
        ms.append((time.perf_counter() - t0) * 1e3)
        if first_blocked is None and f.counts.get("collision_blocked", 0):
            first_blocked = i * DT
    q = np.array(out)
    hits = self_collisions(robot, JointTrajectory(robot.joint_names, np.arange(len(q)) * DT, q))
    acc = np.abs(np.diff(q, n=2, axis=0)) / DT ** 2 / robot.acceleration_limits
    goal = np.clip(targets, f.lo, f.hi)
    return {"commands": len(q), "ms_p50": float(np.percentile(ms, 50)), "ms_p99": float(np.percentile(ms, 99)),
            "ms_max": float(np.max(ms)), "collision_blocked": f.counts.get("collision_blocked", 0),
            "colliding_commands": hits["self_collision_frames"],
            "acceleration_excesses": int(np.sum((acc > 1 + 1e-6).any(axis=1))), "acceleration_max_x": float(acc.max()),
            "min_clearance_mm": float(min(guard.min_distance(x, 0.1) for x in q) * 1e3),
            "first_blocked_s": first_blocked, "rms_error_rad": float(np.sqrt(np.mean((q - goal) ** 2)))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from retargetkit import registry
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.context import BuildContext
    from retargetkit.humans.profiles import with_profile
    from retargetkit.live.safety import SafetyConfig
    from retargetkit.robots.bundle import get_robot
    from retargetkit.robots.collision_pairs import CollisionGuard

    robot = get_robot("torobo")
    guard = CollisionGuard.for_robot(robot, SafetyConfig().collision_margin)
    motion = read_bvh(ROOT / "retargetkit" / "data" / "demo.bvh")
    motion = motion.with_skeleton(with_profile(motion.skeleton, "mocopi"))
    mink = registry.build("retargeter", "mink", {"type": "mink"}, BuildContext(robot=robot, human=motion.skeleton))
    free = mink.retarget(motion).q
    a = np.clip(np.arange(200) / 50.0, 0, 1)[:, None]
    scripted = (1 - a) * robot.home + a * np.array(HANDS_IN_TORSO)
    rng = np.random.default_rng(0)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    random = np.array([rng.uniform(lo - 1, hi + 1) for _ in range(300)])
    result = {}
    for name, targets in (("demo_mink", free), ("hands_into_torso", scripted), ("random_targets", random)):
        for mode in ("off", "cut", "brake"):
            result[f"{name}/{mode}"] = run(robot, targets, mode, guard)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{'stream / check':<24} {'cmds':>5} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'blocked':>7} "
              f"{'colliding':>9} {'acc>lim':>7} {'acc max':>7} {'clear mm':>8} {'1st block':>9} {'rms rad':>7}")
        for k, r in result.items():
            fb = "-" if r["first_blocked_s"] is None else f"{r['first_blocked_s']:.2f} s"
            print(f"{k:<24} {r['commands']:>5} {r['ms_p50']:>7.3f} {r['ms_p99']:>7.3f} {r['ms_max']:>7.2f} "
                  f"{r['collision_blocked']:>7} {r['colliding_commands']:>9} {r['acceleration_excesses']:>7} "
                  f"{r['acceleration_max_x']:>6.2f}x {r['min_clearance_mm']:>8.1f} {fb:>9} {r['rms_error_rad']:>7.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
