"""The retargeter contract, on a bundle and the demo clip."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.motion import Motion
from retargetkit.robots.bundle import RobotBundle
from retargetkit.testing.contract import ContractReport, subject


def check_retargeter(retargeter: str | Callable[..., Any], robot: RobotBundle | str | Path, *,
                     config: Mapping[str, Any] | None = None, clip: Motion | None = None, seconds: float = 6.0,
                     strict: bool = True) -> ContractReport:
    """The Retargeter contract on ``clip`` (default: the demo clip): built through its registered
    factory (or ``retargeter(config, context)``); ``retarget`` (with and without ``progress``) and
    ``step`` give finite joint values within the ranges, in the robot's joint order; ``reset``
    restarts; a non-finite input frame gives a finite command; the hands follow the human."""
    from retargetkit.retargeter import Retargeter

    bundle, report, motion, make = subject("retargeter", retargeter, robot, config, clip, seconds)
    built: dict[str, Any] = {}

    def build() -> str:
        rt = make()
        assert isinstance(rt, Retargeter), f"the factory returned {type(rt).__name__}, not a Retargeter"
        built["rt"] = rt
        return type(rt).__name__

    if not report.run("builds", build):
        return report.raise_for_failures() if strict else report
    rt = built["rt"]
    lo, hi = bundle.joint_ranges[:, 0] - 1e-6, bundle.joint_ranges[:, 1] + 1e-6

    def valid(q: np.ndarray, what: str) -> None:
        assert np.all(np.isfinite(q)), f"{what}: non-finite joint values"
        out = np.flatnonzero(np.any((q < lo) | (q > hi), axis=tuple(range(q.ndim - 1))) if q.ndim > 1 else (q < lo) | (q > hi))
        assert out.size == 0, f"{what}: outside the joint range: {', '.join(bundle.joint_names[i] for i in out[:4])}"

    def offline() -> str:
        seen: list[int] = []
        t0 = time.perf_counter()
        traj = rt.retarget(motion, progress=seen.append)
        wall = time.perf_counter() - t0
        assert tuple(traj.joint_names) == tuple(bundle.joint_names), "joint names are not the robot's, in its order"
        assert traj.q.shape == (motion.n_frames, bundle.n_joints), f"shape {traj.q.shape}"
        valid(traj.q, "retarget")
        assert sum(seen) == motion.n_frames, f"progress() reported {sum(seen)} frames of {motion.n_frames}"
        built["traj"] = traj
        report.numbers["ms_per_frame"] = 1000 * wall / motion.n_frames
        return f"{motion.n_frames} frames, {1000 * wall / motion.n_frames:.2f} ms/frame"

    def streaming() -> str:
        rt.reset()
        n = min(motion.n_frames, 30)
        first = np.array([rt.step(motion.slice(max(0, t - 1), t + 1)) for t in range(n)])
        assert first.shape == (n, bundle.n_joints), f"step shape {first.shape[1:]}"
        valid(first, "step")
        rt.reset()
        again = np.array([rt.step(motion.slice(max(0, t - 1), t + 1)) for t in range(n)])
        d = float(np.max(np.abs(again - first)))
        assert d < 1e-6, f"after reset() the same frames give different commands (max {d:.2e} rad)"
        return ""

    def nonfinite() -> str:
        rt.reset()
        rt.step(motion.slice(0, 1))
        from dataclasses import replace

        one = motion.slice(1, 2)
        with np.errstate(invalid="ignore"):
            q = rt.step(replace(one, rotations=np.full_like(one.rotations, np.nan)))
        valid(np.asarray(q), "step on a NaN frame")
        return ""

    def follows() -> str:
        from retargetkit.evaluation.limb_error import human_limbs, limb_relative_errors_cm, robot_limbs, robot_positions_m
        from retargetkit.retargeting.targets import TargetBuilder

        assert "traj" in built, "no retarget() output"
        ref = TargetBuilder(bundle, motion.skeleton).human_world(motion)
        err = limb_relative_errors_cm(ref, human_limbs(motion.skeleton), robot_positions_m(bundle, built["traj"]), robot_limbs(bundle))
        reach = _arm_reach_cm(bundle)
        report.numbers.update({f"limb_error_cm.{k}": v for k, v in err.items()})
        worst = max(err["left_hand"], err["right_hand"]) / reach
        assert worst < 0.5, f"hands {err['left_hand']:.1f} / {err['right_hand']:.1f} cm RMS off, half the arm's reach ({reach:.0f} cm)"
        return f"limb-relative error head / hands {err['head']:.1f} / {err['left_hand']:.1f} / {err['right_hand']:.1f} cm (arm reach {reach:.0f} cm)"

    report.run("retarget(motion, progress=...) in range and finite", offline)
    report.run("step() after reset() in range, finite, repeatable", streaming)
    report.run("a NaN input frame gives a finite command", nonfinite)
    report.run("hands follow the human (limb-relative)", follows)
    return report.raise_for_failures() if strict else report


def _arm_reach_cm(bundle: RobotBundle) -> float:
    from retargetkit.kinematics.fk import forward_kinematics

    sk = bundle.intermediate.skeleton
    pos, _ = forward_kinematics(sk.parents, sk.offsets, rot.identity((sk.n_joints,)))
    scale = {"cm": 1.0, "m": 100.0, "mm": 0.1}[sk.units]
    return float(np.linalg.norm(pos[sk.index(sk.end_effectors["left_hand"])] - pos[sk.index(sk.roles["left_shoulder"])])) * scale
