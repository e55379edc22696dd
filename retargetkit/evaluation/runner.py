"""``retargetkit eval CONFIG.yaml``: retargeters compared on a set of held-out human clips.

The evaluation file is :mod:`retargetkit.evaluation.eval_config`; the table and JSON
:mod:`retargetkit.evaluation.eval_tables`.

Metrics per retargeter and clip (:func:`evaluate_clip`):

* ``ee_error_cm`` per role (head, left_hand, right_hand): limb-relative
  end-effector error against the human (:mod:`retargetkit.evaluation.limb_error`: each
  end effector relative to its limb base, human vectors scaled by the
  limb-length ratio, one Kabsch rotation, RMS cm at the robot's scale);
* ``ee_target_error_cm`` per role: RMS distance (cm) of the robot's head and
  hand (palm) frames to the IK target builder's targets
  (:class:`retargetkit.retargeting.targets.TargetBuilder`: root-relative, no alignment;
  what the IK retargeters minimise);
* ``cycle_error_mm``: for a retargeter that can map its robot motion back to
  the human (an optional method ``cycle_error_mm(motion, trajectory) -> float``,
  see :class:`Reconstructs`): human -> robot (its output trajectory, as
  executed) -> human, mean over the human's non-root joints, root at the
  origin, mm at the human's scale; ``None`` for the others;
* ``joint_limit_violations`` (joint-frames outside the range),
  ``velocity_limit_violations``, ``jerk_rms`` (rad/s^3), ``self_collision_frames``,
  ``ms_per_frame`` (wall time of the offline retarget call, or of the steps).

``mode: stream`` in the evaluation file feeds each retargeter frame by frame through its
``step()`` instead (:func:`stream_trajectory`: what ``retargetkit teleop`` sends), so the
same figures measure the live path.

Summaries (:func:`summarise`), overall, per subset (``subsets``) and per motion
content (``contents``, from the file names: :func:`retargetkit.evaluation.splits.clip_content`):
per-clip errors averaged over clips, except
``cycle_error_mm``, which is averaged over all frames (clips weighted by their
length, as the GAN trainer's validation does) and ``jerk_rms`` (RMS over all
frames); violation counts are summed.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from retargetkit import registry
from retargetkit.context import BuildContext
from retargetkit.errors import RetargetkitError
from retargetkit.evaluation.eval_config import EvalSpec, load_eval, parse_eval
from retargetkit.evaluation.limb_error import EE_ROLES, human_reference_positions, limb_relative_metrics
from retargetkit.trajectory import JointTrajectory
from retargetkit.evaluation.splits import clip_content, spread
from retargetkit.evaluation.eval_tables import format_table, to_json
from retargetkit.kinematics.motion import Motion
from retargetkit.retargeter import Retargeter


@runtime_checkable
class Reconstructs(Protocol):
    """A retargeter that can map its robot motion back onto the human (e.g. the GAN)."""

    def cycle_error_mm(self, motion: Motion, trajectory: Any = None) -> float:
        """Human -> robot -> human error of ``motion`` through ``trajectory`` (the
        retargeter's output for it, as the robot executes it): mean over the human's
        non-root joints, root at the origin, mm at the human's scale."""


def cycle_error(retargeter: Any, motion: Motion, trajectory: Any = None) -> float | None:
    """The retargeter's own cycle error of ``motion`` (mm) through its output ``trajectory``,
    or None when it cannot reconstruct."""
    if not isinstance(retargeter, Reconstructs):
        return None
    v = retargeter.cycle_error_mm(motion, trajectory)
    return float(v) if v is not None and math.isfinite(float(v)) else None


def stream_trajectory(retargeter: Any, motion: Motion) -> JointTrajectory:
    """The retargeter's live path on ``motion`` (:meth:`~retargetkit.retargeter.Retargeter.retarget_live`)."""
    return retargeter.retarget_live(motion)


def evaluate_clip(robot, retargeter: Any, motion: Motion, targets, human_pos: np.ndarray,
                  mode: str = "offline") -> dict[str, Any]:
    """Every metric of one retargeter on one clip (see the module docstring); ``mode``: ``offline``
    (its whole-clip retarget) or ``stream`` (:func:`stream_trajectory`)."""
    from retargetkit.evaluation.metrics import (end_effector_errors_cm, hand_orientation_errors_deg, jerk, limit_violations, self_collisions,
                          velocity_feasible_share)

    t0 = time.perf_counter()
    traj = stream_trajectory(retargeter, motion) if mode == "stream" else retargeter.retarget(motion)
    wall = time.perf_counter() - t0
    limb = limb_relative_metrics(robot, motion, traj, human_pos)
    own = retargeter.targets(motion) if isinstance(retargeter, Retargeter) else None
    tgt = end_effector_errors_cm(robot, traj, own if own is not None else targets, EE_ROLES)
    lim = limit_violations(robot, traj)
    row: dict[str, Any] = {
        "frames": traj.n_frames,
        "ee_error_cm": limb["limb_relative_cm"],
        "ee_target_error_cm": {k: v["rms"] for k, v in tgt.items()},
        # (a floating base's hands turn with its root: against its own world targets)
        "hand_orientation_error_deg": {k: v["mean"] for k, v in hand_orientation_errors_deg(
            robot, traj, own if robot.floating_base and own is not None else targets).items()},
        "velocity_feasible_share": velocity_feasible_share(robot, traj),
        "cycle_error_mm": cycle_error(retargeter, motion, traj),
        "joint_limit_violations": lim["joint_limit_violations"],
        "velocity_limit_violations": lim["velocity_limit_violations"],
        "nan_values": lim["nan_values"],
        "jerk_rms": jerk(traj)["jerk_rms"],
        "self_collision_frames": self_collisions(robot, traj)["self_collision_frames"],
        "ms_per_frame": 1000.0 * wall / max(traj.n_frames, 1),
    }
    if "foot_limb_relative_cm" in limb:
        row["foot_error_cm"] = limb["foot_limb_relative_cm"]
    if own is not None and own.whole_body is not None and traj.has_root:
        from retargetkit.evaluation.whole_body import whole_body_metrics

        w = whole_body_metrics(robot, traj, own.whole_body)
        row["whole_body"] = {k: w[k] for k in ("foot_sliding_share", "floating_share", "penetration_share")}
        row["whole_body"]["root_error_m"] = w["root_error_m"]["mean"]
        row["whole_body"]["contact_frames"] = sum(f["contact_frames"] for f in w["feet"].values())
    raw = traj.info.get("beyond_limits_before_clamp")
    if isinstance(raw, (int, float)):
        row["beyond_limits_before_clamp"] = int(raw)
    return row


def summarise(rows: list[dict[str, Any]], n_joints: int) -> dict[str, Any]:
    """One retargeter's summary over its clip rows."""
    frames = np.array([r["frames"] for r in rows], float)
    out: dict[str, Any] = {"clips": len(rows), "frames": int(frames.sum())}
    for key in ("ee_error_cm", "ee_target_error_cm", "hand_orientation_error_deg", "foot_error_cm"):
        # every role any clip has (a clip without a usable T-pose has no hand orientation; the others do)
        roles = list(dict.fromkeys(k for r in rows for k in r.get(key, {})))
        out[key] = {k: float(np.mean([r[key][k] for r in rows if k in r.get(key, {})])) for k in roles}
    if rows and all("velocity_feasible_share" in r for r in rows):
        out["velocity_feasible_share"] = float(np.sum([r["velocity_feasible_share"] * r["frames"] for r in rows])
                                               / max(frames.sum(), 1))
    cyc = [r["cycle_error_mm"] for r in rows]
    out["cycle_error_mm"] = (float(np.sum(np.array(cyc) * frames) / frames.sum())
                             if rows and all(v is not None for v in cyc) else None)
    for key in ("joint_limit_violations", "velocity_limit_violations", "nan_values", "self_collision_frames"):
        out[key] = int(sum(r[key] for r in rows))
    out["joint_limit_violation_fraction"] = out["joint_limit_violations"] / max(frames.sum() * n_joints, 1.0)
    jerks = np.array([r["jerk_rms"] for r in rows])
    out["jerk_rms"] = float(np.sqrt(np.sum(frames * jerks ** 2) / max(frames.sum(), 1)))
    out["ms_per_frame"] = float(np.sum([r["ms_per_frame"] * r["frames"] for r in rows]) / max(frames.sum(), 1))
    wb = [r["whole_body"] for r in rows if "whole_body" in r]
    if wb:  # sliding and floating per contact frame, the floor and the root per clip
        n = max(sum(w["contact_frames"] for w in wb), 1)
        out["whole_body"] = {k: float(sum(w[k] * w["contact_frames"] for w in wb) / n)
                             for k in ("foot_sliding_share", "floating_share")}
        out["whole_body"].update({k: float(np.mean([w[k] for w in wb])) for k in ("penetration_share", "root_error_m")})
    if rows and all("beyond_limits_before_clamp" in r for r in rows):
        out["beyond_limits_before_clamp_fraction"] = (sum(r["beyond_limits_before_clamp"] for r in rows)
                                                      / max(frames.sum() * n_joints, 1.0))
    return out


def _read_clip(spec: EvalSpec, name: str) -> Motion:
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import profile_motion

    m = read_bvh(str(spec.clip_path(name)))
    return profile_motion(m, spec.profile)


def run_evaluation(spec: EvalSpec, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run every retargeter on every clip; returns the JSON-ready result."""
    from retargetkit.robots.bundle import get_robot
    from retargetkit.retargeting.targets import TargetBuilder

    t_start = time.perf_counter()
    robot = get_robot(spec.robot)
    rows: dict[str, list[dict[str, Any]]] = {s.name: [] for s in spec.retargeters}
    built: dict[str, Any] = {}
    skeleton = builder = None
    for clip in spec.clips:
        motion = _read_clip(spec, clip)
        if skeleton is None or motion.skeleton != skeleton:
            skeleton = motion.skeleton
            ctx = BuildContext(robot=robot, human=skeleton, fps=motion.fps, config_path=spec.path)
            for s in spec.retargeters:
                ctx.key = s.key
                built[s.name] = registry.build("retargeter", s.type, s.config, ctx)
            builder = TargetBuilder(robot, skeleton, heading=spec.heading)
        targets = builder.build(motion)
        human_pos = human_reference_positions(robot, motion, spec.heading)  # once for every retargeter
        for s in spec.retargeters:
            if progress:
                progress(f"{s.name} {clip}")
            row = evaluate_clip(robot, built[s.name], motion, targets, human_pos, spec.mode)
            rows[s.name].append({"clip": clip, **row})
    result: dict[str, Any] = {
        "name": spec.name,
        "config": str(spec.path) if spec.path else None,
        "mode": spec.mode,
        "robot": robot.name,
        "human": {"dir": str(spec.human_dir), "dirs": [str(d) for d in spec.human_dirs or [spec.human_dir]],
                  "profile": spec.profile, "clips": list(spec.clips),
                  **({"subsets": {k: list(v) for k, v in spec.subsets.items()}} if spec.subsets else {})},
        "retargeters": {},
    }
    for s in spec.retargeters:
        cfg = {k: v for k, v in s.config.items() if k != "type"}
        entry = {"type": s.type, "config": cfg, "summary": summarise(rows[s.name], robot.n_joints),
                 "clips": rows[s.name]}
        if spec.subsets:
            entry["subsets"] = {sub: summarise([r for r in rows[s.name] if r["clip"] in set(names)], robot.n_joints)
                                for sub, names in spec.subsets.items()}
        by_content: dict[str, list[dict[str, Any]]] = {}
        for r in rows[s.name]:
            by_content.setdefault(clip_content(r["clip"]), []).append(r)
        entry["contents"] = {c: summarise(v, robot.n_joints) for c, v in sorted(by_content.items())}
        result["retargeters"][s.name] = entry
    result["wall_s"] = time.perf_counter() - t_start
    return result


__all__ = ["EvalSpec", "Reconstructs", "load_eval", "parse_eval", "run_evaluation", "evaluate_clip", "summarise",
           "format_table", "to_json", "spread", "cycle_error", "RetargetkitError"]
