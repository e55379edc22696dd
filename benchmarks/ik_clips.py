"""IK retargeters over many real clips: limits, NaN, end-effector error per role, mink vs placo.

    python benchmarks/ik_clips.py [--clips 50] [--json]

Clips are drawn deterministically from ../shared/data/human/bandai2 (every
k-th file in name order). End-effector error is against each retargeter's own
targets (``Retargeter.targets``: the scaled human, hands relative to the robot's
shoulders; see retargetkit/retargeting/targets.py and docs/ik.md). "agreement" is the mean distance between the two
retargeters' hand positions, to compare with their errors to the human.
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
ROLES = ("head", "left_hand", "right_hand")


def pick_clips(n: int) -> list[Path]:
    files = sorted((SHARED / "data" / "human" / "bandai2").glob("*.bvh"))
    if not files:
        raise SystemExit(f"skipped: ../shared not found ({SHARED}); this benchmark needs the bandai2 clips")
    step = max(1, len(files) // n)
    return files[::step][:n]


def evaluate_clip(path: Path, names: tuple[str, ...]) -> dict:
    from retargetkit import registry
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.context import BuildContext
    from retargetkit.evaluation.metrics import evaluate
    from retargetkit.humans.profiles import with_profile
    from retargetkit.robots.bundle import get_robot
    from retargetkit.retargeting.targets import TargetBuilder

    robot = get_robot("torobo")
    motion = read_bvh(path)
    motion = motion.with_skeleton(with_profile(motion.skeleton))
    targets = TargetBuilder(robot, motion.skeleton).build(motion)
    out: dict = {"clip": path.name, "frames": motion.n_frames}
    hands = {}
    for name in names:
        r = registry.build("retargeter", name, {"type": name}, BuildContext(robot=robot, human=motion.skeleton))
        t0 = time.perf_counter()
        traj = r.retarget(motion)
        elapsed = time.perf_counter() - t0
        own = r.targets(motion)  # its own settings (shoulder-relative arms), else the default builder's
        m = evaluate(robot, traj, own if own is not None else targets)
        m["wall_fps"] = motion.n_frames / elapsed
        out[name] = m
        frames = [robot.end_effectors[k] for k in ("left_hand", "right_hand")]
        hands[name] = robot.kinematics.trajectory(traj.q, frames)
    if len(names) == 2:
        a, b = (hands[n] for n in names)
        out["agreement_cm"] = float(np.linalg.norm(a - b, axis=-1).mean() * 100)
    return out


def summarise(rows: list[dict], names: tuple[str, ...]) -> dict:
    s: dict = {"clips": len(rows), "frames": int(sum(r["frames"] for r in rows))}
    for n in names:
        w = np.array([r["frames"] for r in rows], dtype=float)
        s[n] = {
            "ee_error_cm_mean": {role: float(np.average([r[n]["ee_error_cm"][role]["mean"] for r in rows], weights=w))
                                 for role in ROLES},
            "joint_limit_violations": int(sum(r[n]["joint_limit_violations"] for r in rows)),
            "velocity_limit_violations": int(sum(r[n]["velocity_limit_violations"] for r in rows)),
            "nan_values": int(sum(r[n]["nan_values"] for r in rows)),
            "self_collision_frames": int(sum(r[n]["self_collision_frames"] for r in rows)),
            "frame_ms_p50": float(np.median([r[n].get("frame_ms_p50", np.nan) for r in rows])),
            "frame_ms_p99": float(np.max([r[n].get("frame_ms_p99", np.nan) for r in rows])),
        }
    if len(names) == 2:
        s["hand_agreement_cm_mean"] = float(np.mean([r["agreement_cm"] for r in rows]))
        s["hand_error_cm_mean"] = {n: float(np.mean([(r[n]["ee_error_cm"]["left_hand"]["mean"]
                                                      + r[n]["ee_error_cm"]["right_hand"]["mean"]) / 2 for r in rows]))
                                   for n in names}
    return s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=50)
    ap.add_argument("--retargeters", default="mink,placo")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    names = tuple(args.retargeters.split(","))
    rows = []
    for i, path in enumerate(pick_clips(args.clips)):
        rows.append(evaluate_clip(path, names))
        if not args.json:
            r = rows[-1]
            print(f"{i + 1:3d} {path.name:<50} " + "  ".join(
                f"{n}: " + "/".join(f"{r[n]['ee_error_cm'][k]['mean']:.1f}" for k in ROLES) for n in names), flush=True)
    s = summarise(rows, names)
    if args.json:
        json.dump({"summary": s, "clips": rows}, sys.stdout, indent=2)
        print()
    else:
        print(json.dumps(s, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
