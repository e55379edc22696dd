"""mink on rigs with no installed profile (roles, units and axes detected) against Bandai clips, in one run.

    python benchmarks/rigs.py [--bandai-clips 10] [--json]

Every BVH file under ``../shared/data/human/external/`` that the rig matcher
profiles completely (a humanoid: pelvis, chest, head, both arms) is
retargeted onto Torobo by mink, exactly as ``retargetkit run`` does (the
``bvh`` source detects the profile), and so are ``--bandai-clips`` clips of
the bandai2 ``test`` list. Printed per file: the detected profile, units,
up axis and height, and the limb-relative hand and head errors (cm,
``retargetkit/evaluation/limb_error.py``); then each rig's hand error as a ratio of the
Bandai mean. Files the matcher cannot profile are listed with what it
could not find.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "human"


def evaluate(robot, motion, retargeter_factory) -> dict:
    from retargetkit.evaluation.runner import evaluate_clip
    from retargetkit.retargeting.targets import TargetBuilder

    builder = TargetBuilder(robot, motion.skeleton)
    row = evaluate_clip(robot, retargeter_factory(motion), motion, builder.build(motion), builder.human_world(motion))
    return {"frames": row["frames"], "ee_error_cm": row["ee_error_cm"],
            "self_collision_frames": row["self_collision_frames"],
            "joint_limit_violations": row["joint_limit_violations"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bandai-clips", type=int, default=10)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if not (SHARED / "external").is_dir():
        print(f"skipped: {SHARED / 'external'} is absent (the shared data)", file=sys.stderr)
        return 0
    from retargetkit import registry
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.context import BuildContext
    from retargetkit.errors import RetargetkitError
    from retargetkit.humans.profiles import profile_motion
    from retargetkit.humans.rigs import detect_axes_and_units, match_rig, sample_positions
    from retargetkit.robots.bundle import get_robot
    from retargetkit.evaluation.splits import spread

    robot = get_robot("torobo")

    def mink(motion):
        return registry.build("retargeter", "mink", {"type": "mink"},
                              BuildContext(robot=robot, human=motion.skeleton, fps=motion.fps))

    rows, skipped = [], []
    for f in sorted((SHARED / "external").rglob("*.bvh")):
        rel = str(f.relative_to(SHARED / "external"))
        try:
            raw = read_bvh(f)
        except RetargetkitError as e:
            skipped.append({"file": rel, "why": f"does not read: {e}"})
            continue
        m = match_rig(raw.skeleton)
        if m.missing:
            skipped.append({"file": rel, "why": f"not a humanoid the matcher profiles (no {', '.join(m.missing)})"})
            continue
        motion = profile_motion(raw)
        sk = motion.skeleton
        axes = detect_axes_and_units(raw.skeleton, m.roles, sample_positions(raw))
        r = evaluate(robot, motion, mink)
        rows.append({"file": rel, "profile": sk.profile, "confidence": m.confidence, "units": sk.units, "up": sk.up,
                     "forward": sk.forward, "height_m": axes.height_m, **r})
    split = json.loads((ROOT / "plugins" / "retargetkit_gan" / "splits" / "bandai_content.json").read_text())
    test = [c for c in split["test"] if (SHARED / "bandai2" / c).is_file()]
    bandai = []
    for clip in spread(sorted(test), args.bandai_clips):
        motion = profile_motion(read_bvh(SHARED / "bandai2" / clip), "bandai")
        bandai.append({"file": clip, **evaluate(robot, motion, mink)})
    ref = {k: float(np.mean([b["ee_error_cm"][k] for b in bandai])) for k in ("head", "left_hand", "right_hand")}
    for r in rows:
        r["hand_ratio_to_bandai"] = max(r["ee_error_cm"]["left_hand"] / ref["left_hand"],
                                        r["ee_error_cm"]["right_hand"] / ref["right_hand"])
    result = {"rigs": rows, "skipped": skipped, "bandai": {"clips": len(bandai), "ee_error_cm": ref}}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"{'file':<44} {'profile':<18} {'conf':>4} {'units':>5} {'up':>3} {'height':>6} {'frames':>6} "
          f"{'head':>5} {'L hand':>6} {'R hand':>6} {'x Bandai':>8} {'contacts':>8}")
    for r in rows:
        e = r["ee_error_cm"]
        print(f"{r['file']:<44} {r['profile']:<18} {r['confidence']:>4.2f} {r['units']:>5} {r['up']:>3} "
              f"{r['height_m']:>6.2f} {r['frames']:>6} {e['head']:>5.1f} {e['left_hand']:>6.1f} {e['right_hand']:>6.1f} "
              f"{r['hand_ratio_to_bandai']:>8.2f} {r['self_collision_frames']:>8}")
    print(f"{'bandai2 test (' + str(len(bandai)) + ' clips)':<44} {'bandai':<18} {'':>4} {'cm':>5} {'Y':>3} {'':>6} "
          f"{sum(b['frames'] for b in bandai):>6} {ref['head']:>5.1f} {ref['left_hand']:>6.1f} {ref['right_hand']:>6.1f}")
    print(f"worst hand ratio to Bandai: {max(r['hand_ratio_to_bandai'] for r in rows):.2f} over {len(rows)} rigs")
    print("not profiled:")
    for s in skipped:
        print(f"  {s['file']}: {s['why']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
