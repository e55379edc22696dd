"""The GAN's part of ``retargetkit eval``: its cycle error, and a ``python -m`` entry that runs the core evaluation.

``retargetkit eval CONFIG.yaml`` (core, :mod:`retargetkit.evaluation.runner`) compares
retargeters on held-out clips; it calls ``cycle_error_mm(motion, trajectory)`` on any
retargeter that has it. ``GANRetargeter.cycle_error_mm`` calls
:func:`cycle_error_mm` here: the cycle h -> r -> h computed
exactly as ``Trainer.validate`` computes ``cycle_mm``: non-overlapping
64-frame windows (the last padded with its last frame, padding masked out),
the robot motion made executable in between (twist angles, moved into the
range by 2 pi k, clamped, rebuilt as on-axis quaternions), mean distance over
the human's real non-root joints (tips excluded), root at the origin, mm at
the human's scale.

``python -m retargetkit_gan.evaluate CHECKPOINT [--clips N] [--names a.bvh,b.bvh] [--baseline mink] [--json FILE]``
runs the core evaluation of that checkpoint next to an IK retargeter on the
held-out ``eval`` split (20 clips spread evenly by default) and prints its table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from .data import DEFAULT_SPLIT

if TYPE_CHECKING:
    from retargetkit.kinematics.motion import Motion

    from .model import GANSetup

SPLIT = DEFAULT_SPLIT


def window_cycle_errors_mm(setup: "GANSetup", clips: Sequence[np.ndarray], executable: bool = True) -> list[float]:
    """Per clip: mean h -> r (executable) -> h joint error (mm) of raw human features ``(T, C)``.

    The computation of ``Trainer.validate``'s ``cycle_mm`` (which is the
    frame-weighted mean of these over its clips); ``executable=False``: its
    ``cycle_raw_mm`` (the robot motion as decoded, free rotations included).
    """
    import torch

    s = setup
    real = torch.tensor([j for j in s.dom_h.real_joints if j != 0], device=s.device)
    out = []
    with torch.no_grad():
        for f in clips:
            x, mask = s.clip_windows([f])
            total = 0.0
            for b in range(0, x.shape[0], 64):
                xb, mb = x[b:b + 64], mask[b:b + 64]
                p_h = s.positions("h", xb)
                xhr = s.human_to_robot(xb)
                xhr_f = s.feasible_robot(xhr)[0] if executable else xhr
                p_hrh = s.positions("h", s.robot_to_human(xhr_f))
                d = (p_hrh[:, :, real] - p_h[:, :, real]).norm(dim=-1).mean(-1)
                total += float((d * mb).sum())
            out.append(total / max(float(mask.sum()), 1.0) * 1000.0)
    return out


def clip_features(gan: Any, motion: "Motion") -> np.ndarray:
    """Raw human features of ``motion`` at the model's frame rate, as training reads a clip."""
    return gan._features(motion if abs(motion.fps - gan.fps) <= 1e-3 else motion.resample(gan.fps))


def cycle_error_mm(gan: Any, motion: "Motion", trajectory: Any = None) -> float:
    """The cycle error (mm) of one clip through a built ``gan`` retargeter (see the module docstring).

    With ``trajectory`` (the retargeter's output for ``motion``): human -> that robot
    motion, as executed (refined, velocity-limited) -> human through ``G_rh``; without:
    the network's own executable robot motion, window by window (the trainer's ``cycle_mm``)."""
    feats = clip_features(gan, motion)
    if trajectory is None:
        return window_cycle_errors_mm(gan.setup, [feats])[0]
    return trajectory_cycle_error_mm(gan, feats, trajectory)


def trajectory_cycle_error_mm(gan: Any, feats: np.ndarray, trajectory: Any) -> float:
    """Mean h -> r -> h joint error (mm) where r is the joint trajectory the robot executes.

    The trajectory is resampled to the model's frame rate (linear in joint space), cut
    into the same non-overlapping windows as the human clip, mapped to robot features
    (:meth:`.model.GANSetup.robot_features`) and back through ``G_rh``."""
    import torch

    s = gan.setup
    q = gan.robot.trajectory_q(trajectory)
    t_model = np.arange(len(feats)) / gan.fps
    q = np.stack([np.interp(t_model, np.asarray(trajectory.times, float), q[:, i]) for i in range(q.shape[1])], 1)
    x_h, mask = s.clip_windows([feats])
    N, _, W = x_h.shape
    pad = N * W - len(q)
    if pad > 0:
        q = np.concatenate([q, np.repeat(q[-1:], pad, 0)])
    real = torch.tensor([j for j in s.dom_h.real_joints if j != 0], device=s.device)
    with torch.no_grad():
        qt = torch.as_tensor(q, dtype=torch.float32, device=s.device).reshape(N, W, -1)
        p_h = s.positions("h", x_h)
        if s.cfg.whole and trajectory.has_root:  # the floating base's tilt and travel too
            x_r = s.normalise("r", torch.as_tensor(_whole_robot_features(gan, trajectory, q, t_model),
                                                   dtype=torch.float32, device=s.device).reshape(N, W, -1).permute(0, 2, 1))
        else:
            x_r = s.robot_features(qt)[0]
        p_hrh = s.positions("h", s.robot_to_human(x_r))
        d = (p_hrh[:, :, real] - p_h[:, :, real]).norm(dim=-1).mean(-1)
        return float((d * mask).sum() / mask.sum().clamp_min(1.0)) * 1000.0


def _whole_robot_features(gan: Any, trajectory: Any, q: np.ndarray, t_model: np.ndarray) -> np.ndarray:
    """``(len(q), C)`` raw robot features of a whole-body trajectory: its joints ``q`` already at the model's
    times ``t_model`` (padded past them with the last frame), its root pose resampled to them and padded alike."""
    from retargetkit.kinematics import rotations as rot

    from .data import robot_clip_features

    t = np.asarray(trajectory.times, float)
    pad = lambda a: np.concatenate([a, np.repeat(a[-1:], len(q) - len(a), 0)]) if len(q) > len(a) else a
    lerp = lambda a: pad(np.stack([np.interp(t_model, t, a[:, i]) for i in range(a.shape[1])], 1))
    pos = lerp(trajectory.root_pos)
    quat = rot.normalize(lerp(rot.make_continuous(trajectory.root_quat[:, None])[:, 0]))
    return robot_clip_features(q, gan.robot.joint_names, gan.robot, gan.setup.dom_r, pos, quat, gan.fps)


# -- python -m retargetkit_gan.evaluate ----------------------------------------------------
def eval_config(checkpoint: str | Path, names: list[str] | None, clips: int, human_dir: str | Path,
                baseline: str | None = "mink", profile: str = "bandai", split: str | Path = SPLIT) -> dict:
    """The ``retargetkit eval`` mapping for one checkpoint next to an IK baseline."""
    human: dict[str, Any] = {"dir": str(human_dir), "profile": profile}
    if names:
        human["names"] = list(names)
    else:
        human.update(split=str(split), subset="eval", clips=int(clips))
    from .checkpoint import load

    robot = load(checkpoint)[1]["robot"]
    rts: list[dict[str, Any]] = [{"type": "gan", "checkpoint": str(checkpoint)}]
    if baseline:
        rts.append({"type": baseline})
    return {"robot": robot, "human": human, "retargeters": rts}


def main(argv: Sequence[str] | None = None) -> int:
    from retargetkit.errors import RetargetkitError
    from retargetkit.evaluation.runner import format_table, parse_eval, run_evaluation, to_json

    p = argparse.ArgumentParser(prog="python -m retargetkit_gan.evaluate",
                                description="a GAN checkpoint next to an IK retargeter on held-out clips "
                                            "(alias of 'retargetkit eval')")
    p.add_argument("checkpoint")
    p.add_argument("--human-dir", default="../shared/data/human/bandai2")
    p.add_argument("--split", default=str(SPLIT))
    p.add_argument("--clips", type=int, default=20, help="evenly spread eval clips (default 20)")
    p.add_argument("--names", help="comma-separated clip names instead")
    p.add_argument("--baseline", default="mink", help="IK retargeter to compare with ('' for none)")
    p.add_argument("--json", help="write the result here")
    a = p.parse_args(argv)
    try:
        cfg = eval_config(a.checkpoint, a.names.split(",") if a.names else None, a.clips, a.human_dir,
                          a.baseline or None, split=a.split)
        res = run_evaluation(parse_eval(cfg))
    except RetargetkitError as e:
        print(f"error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    print(format_table(res))
    if a.json:
        Path(a.json).write_text(to_json(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
