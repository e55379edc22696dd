"""Cycle reconstruction error h -> r -> h of GAN models on held-out Bandai clips, executable and raw.

    python benchmarks/gan_cycle.py [CHECKPOINT ...] [--split FILE] [--subset test] [--json]

For each checkpoint (default: the Torobo bundle's shipped model), over every
clip of the split's ``--subset`` (default ``test``: held-out, never used for
model selection): the frame-weighted mean joint error in mm, as the trainer's
validation computes it, with the robot motion made executable in between
(``cycle_mm``: what the robot would do) and as decoded (``cycle_raw_mm``: free
rotations included, the paper's number). ``retargetkit eval`` reports the
first; this script adds the second, e.g. for the paper's baseline.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="*", help="GAN checkpoints (default: the bundle's shipped model)")
    ap.add_argument("--split", help="split file (default plugins/retargetkit_gan/splits/bandai2.json; e.g. "
                                    "splits/bandai_content.json with --subset unseen)")
    ap.add_argument("--subset", default="test", help="list of the split (default test)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()

    import numpy as np
    import torch

    torch.set_num_threads(1)
    from retargetkit import registry
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.context import BuildContext
    from retargetkit.humans.profiles import with_profile
    from retargetkit.robots.bundle import get_robot
    from retargetkit_gan.evaluate import SPLIT, clip_features, window_cycle_errors_mm
    from retargetkit_gan.retargeter import default_checkpoint

    dirs = [SHARED / "data" / "human" / d for d in ("bandai2", "bandai1")]
    if not dirs[0].is_dir():
        print(f"skipped: ../shared not found ({dirs[0]})")
        return 0
    robot = get_robot("torobo")
    cks = a.checkpoints or [str(default_checkpoint(robot))]
    names = json.loads(Path(a.split or SPLIT).read_text())[a.subset]
    find = lambda n: next((d / n for d in dirs if (d / n).is_file()), dirs[0] / n)
    out = {}
    for ck in cks:
        ex, raw, n = [], [], []
        g = None
        for name in names:
            m = read_bvh(str(find(name)))
            m = m.with_skeleton(with_profile(m.skeleton, "bandai"))
            if g is None or m.skeleton != g.human:  # rebuilt only for another skeleton (as retargetkit eval does)
                g = registry.build("retargeter", "gan", {"checkpoint": ck, "refine": False},
                                   BuildContext(robot=robot, human=m.skeleton, fps=m.fps))
            f = clip_features(g, m)
            ex += window_cycle_errors_mm(g.setup, [f])
            raw += window_cycle_errors_mm(g.setup, [f], executable=False)
            n.append(len(f))
        out[ck] = {"clips": len(n), "frames": int(sum(n)), "cycle_mm": float(np.dot(ex, n) / sum(n)),
                   "cycle_raw_mm": float(np.dot(raw, n) / sum(n))}
        if not a.json:
            r = out[ck]
            print(f"{ck}: {r['clips']} clips, cycle {r['cycle_mm']:.1f} mm executable, {r['cycle_raw_mm']:.1f} mm raw")
    if a.json:
        print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
