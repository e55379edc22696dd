"""Faithfulness of a GAN checkpoint next to IK on held-out clips (the feasibility probe's metric).

``python -m retargetkit_gan.evaluate CHECKPOINT [--clips N] [--names a.bvh,b.bvh] [--baseline mink]``

For each clip, both retargeters run offline; the robot motion is put on the
intermediate skeleton (``robot_motion``) and compared with the human's
heading-free upper body: each end effector (head joint, wrists) relative to
its limb base (head: pelvis / first waist joint; wrists: shoulder), the human
vectors scaled by the limb-length ratio, one rotation shared by all end
effectors and frames (Kabsch), RMS in cm at the robot's scale ("wrist"
metric: what the GAN is trained to match). And ("targets") the RMS distance
of the robot's head and hand (palm) frames to the IK target builder's
targets, root-relative, no alignment: what mink itself minimises. Also the
GAN's raw joint-frames beyond the limits.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def _kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation R minimising |R a - b| over rows of (N, 3) arrays."""
    h = a.T @ b
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def limb_relative_rms(human_pos: np.ndarray, hum_dom, robot_pos: np.ndarray, rob_dom) -> dict[str, float]:
    """RMS cm per end effector; positions in each skeleton's units (T, J, 3)."""
    hs, rs = hum_dom.skeleton.scale_to_m, rob_dom.skeleton.scale_to_m
    dh, dr = [], []
    for eh, er in zip(hum_dom.end_effectors, rob_dom.end_effectors):
        vh = (human_pos[:, eh.joint] - human_pos[:, eh.base]) * hs * (er.length / eh.length)
        vr = (robot_pos[:, er.joint] - robot_pos[:, er.base]) * rs
        dh.append(vh)
        dr.append(vr)
    R = _kabsch(np.concatenate(dh), np.concatenate(dr))
    out = {}
    for e, a, b in zip(rob_dom.end_effectors, dh, dr):
        out[e.role] = float(np.sqrt(np.mean(np.sum((a @ R.T - b) ** 2, -1)))) * 100.0
    return out


def target_rms(robot, builder, motion, q: np.ndarray) -> dict[str, float]:
    """RMS cm between the robot's head/hand frames and the IK target builder's targets (root-relative, no alignment)."""
    tg = builder.build(motion)
    kin = robot.kinematics
    out = {}
    frames = [kin.frame_positions(qt) for qt in q]
    for role in ("head", "left_hand", "right_hand"):
        got = np.array([f[role] for f in frames])
        out[role] = float(np.sqrt(np.mean(np.sum((got - tg.position(role)) ** 2, -1)))) * 100.0
    return out


def evaluate(checkpoint: str | Path, names: list[str], human_dir: Path, profile: str = "bandai",
             baseline: str | None = "mink") -> dict:
    from retargetkit import registry
    from retargetkit.bvh import read_bvh
    from retargetkit.context import BuildContext
    from retargetkit.profiles import with_profile
    from retargetkit.robot import get_robot

    from retargetkit_files import robot_motion

    rows = []
    gan = base = None
    robot = None
    for n in names:
        m = read_bvh(str(human_dir / n))
        m = m.with_skeleton(with_profile(m.skeleton, profile))
        if gan is None:
            from .checkpoint import load

            _, meta = load(checkpoint)
            robot = get_robot(meta["robot"])
            ctx = BuildContext(robot=robot, human=m.skeleton, fps=m.fps)
            gan = registry.build("retargeter", "gan", {"checkpoint": str(checkpoint)}, ctx)
            if baseline:
                base = registry.build("retargeter", baseline, {}, ctx)
            hdom, rdom = gan.setup.dom_h, gan.setup.dom_r
            from retargetkit.targets import TargetBuilder

            builder = TargetBuilder(robot, m.skeleton)
        hpos = gan.upper.convert(m).positions()
        hpos = hpos - hpos[:, :1]
        row = {"clip": n, "frames": m.n_frames}
        for label, rt in (("gan", gan), (baseline, base)):
            if rt is None:
                continue
            traj = rt.retarget(m)
            rpos = robot_motion(robot, traj, m.fps).positions()
            rpos = rpos - rpos[:, :1]
            row[label] = limb_relative_rms(hpos, hdom, rpos, rdom)
            row[f"{label}_targets"] = target_rms(robot, builder, m, traj.q)
            if label == "gan":
                row["gan_beyond_limits"] = traj.info.get("beyond_limits_before_clamp", 0) / (m.n_frames * robot.n_joints)
        rows.append(row)
    summary = {}
    for label in ("gan", baseline, "gan_targets", f"{baseline}_targets"):
        if label and all(label in r for r in rows):
            summary[label] = {k: float(np.mean([r[label][k] for r in rows])) for k in rows[0][label]}
    return {"checkpoint": str(checkpoint), "clips": rows, "mean": summary}


def main(argv=None) -> int:
    from .data import load_split, validation_subset

    p = argparse.ArgumentParser(prog="python -m retargetkit_gan.evaluate", description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("--human-dir", default="../shared/data/human/bandai2")
    p.add_argument("--split", default=str(Path(__file__).parent / "splits" / "bandai2.json"))
    p.add_argument("--clips", type=int, default=20, help="evenly spread eval clips (default 20)")
    p.add_argument("--names", help="comma-separated clip names instead")
    p.add_argument("--baseline", default="mink", help="IK retargeter to compare with ('' for none)")
    p.add_argument("--json", help="write the result here")
    a = p.parse_args(argv)
    split = load_split(a.split)
    names = a.names.split(",") if a.names else validation_subset(split["eval"], a.clips)
    res = evaluate(a.checkpoint, names, Path(a.human_dir), baseline=a.baseline or None)
    for r in res["clips"]:
        cells = [f"{r['clip'][10:-4]:<30}"]
        for label in ("gan", a.baseline, "gan_targets", f"{a.baseline}_targets"):
            if label in r:
                cells.append(f"{label} " + " / ".join(f"{r[label][k]:5.1f}" for k in ("head", "left_hand", "right_hand")))
        print("  ".join(cells))
    print("wrist: limb-relative wrists/head vs the human's (one rotation); targets: head/palm frames vs the IK targets")
    for label, s in res["mean"].items():
        print(f"mean {label:<12} head / left hand / right hand RMS cm: "
              + " / ".join(f"{s[k]:.1f}" for k in ("head", "left_hand", "right_hand")))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
