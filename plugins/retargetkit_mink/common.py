"""What the IK retargeters share: targets, the per-frame loop and the output guards.

A back end implements :meth:`IKRetargeter._solve` (one frame: a few warm-started
IK iterations under joint and per-frame velocity limits) and
:meth:`IKRetargeter._set_state`; this class builds the targets, runs the
frames, times them and guarantees finite, in-range, velocity-limited output:
after every solve the result is clamped to the velocity box
``q_prev +- v_max / fps`` and then to the joint ranges (both convex and
containing ``q_prev``, so the clamped value satisfies both), a step that
still ends in a self-collision is shortened (``collision_guard``), and a
failed or non-finite solve holds the last good pose. The first frame after
:meth:`reset` is converged from the start pose without the velocity limit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from retargetkit.errors import ConfigError
from retargetkit.motion import Motion
from retargetkit.retargeter import Retargeter
from retargetkit.robot import RobotBundle
from retargetkit.skeleton import Skeleton
from retargetkit.targets import HANDS, REQUIRED_ROLES, TargetBuilder
from retargetkit.trajectory import JointTrajectory
from retargetkit import rotations as rot

from .config import IKConfig


@dataclass
class FrameTargets:
    """Targets of one frame: positions of robot frames, torso and hand-body rotations."""

    positions: dict[str, np.ndarray]
    torso_rotation: np.ndarray | None
    hand_rotations: dict[str, np.ndarray]


class HandOrientations:
    """Target world rotations of the hand frames' bodies from the human hand bones.

    The human rest pose (identity local rotations) must be a T-pose, like the
    robot at ``intermediate.tpose`` (mocopi's is; Bandai's, with every bone
    along its local +X, is not: a ConfigError says so); a hand body's target
    is the human hand's world rotation (robot axes, heading removed as the
    TargetBuilder does) applied to the robot hand body's T-pose rotation.
    """

    def __init__(self, builder: TargetBuilder, robot: RobotBundle, human: Skeleton):
        self.builder = builder
        self.human = human
        self._check_rest_is_tpose(builder.axes)
        kin = robot.kinematics
        kin.set_q(robot.q_from_mapping(robot.intermediate.tpose))
        self.rest: dict[str, np.ndarray] = {}
        for frame, (_, _, hand_role) in HANDS.items():
            if frame in robot.frames and human.has_role(hand_role):
                b = kin.body_id(robot.frames[frame].body)
                self.rest[frame] = kin.data.xmat[b].reshape(3, 3).copy()
        self.axes = builder.axes

    def _check_rest_is_tpose(self, axes: np.ndarray, tol_deg: float = 25.0) -> None:
        from retargetkit.fk import forward_kinematics

        hj = self.human
        J = hj.n_joints
        rest = np.zeros((1, J, 4))
        rest[..., 0] = 1.0
        pos, _ = forward_kinematics(hj.parents, hj.offsets[None].copy(), rest)
        p = pos[0] @ axes.T
        unit = lambda v: v / max(np.linalg.norm(v), 1e-9)
        checks = {"spine not upright": (p[hj.role_index("chest")] - p[hj.role_index("pelvis")], np.array([0, 0, 1.0])),
                  "left arm not sideways": (p[hj.role_index("left_forearm")] - p[hj.role_index("left_upper_arm")],
                                            np.array([0, 1.0, 0])),
                  "right arm not sideways": (p[hj.role_index("right_forearm")] - p[hj.role_index("right_upper_arm")],
                                             np.array([0, -1.0, 0]))}
        bad = [name for name, (v, want) in checks.items() if float(unit(v) @ want) < np.cos(np.radians(tol_deg))]
        if bad:
            err = ConfigError(
                f"hand orientation needs a human skeleton whose rest pose is a T-pose; the rest pose of profile "
                f"{hj.profile or '(none)'} is not ({', '.join(bad)}); set weights.hand_orientation: 0")
            err.config_key = "weights.hand_orientation"
            raise err

    def build(self, motion: Motion) -> dict[str, np.ndarray]:
        """Frame -> ``(T, 3, 3)`` target rotations."""
        if not self.rest:
            return {}
        pos, quat = motion.world()
        hj = self.human
        p = pos @ self.axes.T
        if hj.has_role("left_upper_leg") and hj.has_role("right_upper_leg"):
            lateral = p[:, hj.role_index("left_upper_leg")] - p[:, hj.role_index("right_upper_leg")]
        else:
            lateral = p[:, hj.role_index("left_upper_arm")] - p[:, hj.role_index("right_upper_arm")]
        yaw = np.unwrap(np.arctan2(-lateral[:, 0], lateral[:, 1]))
        if self.builder.heading == "first_frame":
            yaw = np.full_like(yaw, yaw[0])
        elif self.builder.heading == "keep":
            yaw = np.zeros_like(yaw)
        c, s = np.cos(-yaw), np.sin(-yaw)
        rz = np.zeros((len(yaw), 3, 3))
        rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1.0
        out = {}
        for frame, rest in self.rest.items():
            r = rot.to_matrix(quat[:, hj.role_index(HANDS[frame][2])])
            out[frame] = rz @ self.axes @ r @ self.axes.T @ rest
        return out


class IKRetargeter(Retargeter):
    """Base of the differential-IK retargeters (one QP per iteration, a few iterations per frame)."""

    required_roles = REQUIRED_ROLES
    backend = "ik"

    def __init__(self, robot: RobotBundle, human: Skeleton, config: IKConfig | None = None, fps: float = 30.0):
        super().__init__(robot, human)
        self.config = config or IKConfig()
        cfg = self.config
        self.builder = TargetBuilder(robot, human, scale=cfg.scale or None, heading=cfg.heading,
                                     up=cfg.up, forward=cfg.forward)
        weights = cfg.position_weights()
        #: frames with a position task, in TargetBuilder order
        self.position_frames = tuple(f for f in self.builder.frames if f in weights)
        self.position_weights = {f: weights[f] for f in self.position_frames}
        self.use_torso = cfg.weights.get("torso", 0.0) > 0 and "torso" in robot.frames
        self.hand_frames = tuple(f for f in HANDS if f in robot.frames) if cfg.weights.get("hand_orientation", 0.0) > 0 else ()
        self.hands = HandOrientations(self.builder, robot, human) if self.hand_frames else None
        self.lo = robot.joint_ranges[:, 0] + cfg.limit_margin
        self.hi = robot.joint_ranges[:, 1] - cfg.limit_margin
        bad = self.lo > self.hi
        self.lo[bad] = self.hi[bad] = robot.joint_ranges[bad].mean(axis=1)
        self.vmax = robot.velocity_limits * cfg.velocity_scale
        self.fps = float(fps)
        self.home = np.clip(robot.home, self.lo, self.hi)
        self._q = self.home.copy()
        self._q_prev2: np.ndarray | None = None
        self._first = True
        self._ref_frame: Motion | None = None
        self.failures = 0
        self.nonfinite_frames = 0
        #: set by a back end with self-collision avoidance (see retargetkit_mink.collisions.CollisionGuard)
        self.collision_guard = None

    # -- back end -------------------------------------------------------------
    def _set_state(self, q: np.ndarray) -> None:
        """Put the solver's configuration at ``q`` (bundle joint order)."""
        raise NotImplementedError

    def _solve(self, targets: FrameTargets, q_prev: np.ndarray, q_pred: np.ndarray | None, dt: float | None,
               iterations: int) -> np.ndarray:
        """Joint values for one frame, warm-started at ``q_prev``.

        ``q_pred`` is the constant-velocity prediction ``2 q_prev - q_prev2``
        (None until two frames exist), the target of the acceleration task;
        ``q_prev`` is the target of the velocity task. ``dt`` is the frame
        period for the velocity limit, or None for no velocity limit (first frame).
        """
        raise NotImplementedError

    # -- Retargeter API -----------------------------------------------------
    def reset(self, q0: np.ndarray | None = None) -> None:
        q = self.home if q0 is None else np.asarray(q0, dtype=np.float64).reshape(self.robot.n_joints)
        q = np.where(np.isfinite(q), q, self.home)
        self._q = np.clip(q, self.lo, self.hi)
        self._q_prev2 = None
        self._first = True
        self._ref_frame = None
        self.failures = 0
        if self.collision_guard is not None:
            self.collision_guard.backtracks = 0
        self._set_state(self._q)

    def step(self, motion: Motion) -> np.ndarray:
        n = motion.n_frames
        last = motion.slice(n - 1, n)
        if self.config.heading == "first_frame":
            # the heading of the first frame seen since reset, not of this call's first frame
            if self._ref_frame is None:
                self._ref_frame = motion.slice(0, 1)
            ref = self._ref_frame
            last = replace(last, rotations=np.concatenate([ref.rotations, last.rotations]),
                           root_translation=np.concatenate([ref.root_translation, last.root_translation]),
                           joint_translations=None if last.joint_translations is None or ref.joint_translations is None
                           else np.concatenate([ref.joint_translations, last.joint_translations]))
        frames = self.frame_targets(last)
        return self._advance(frames[-1], 1.0 / motion.fps)

    def retarget(self, motion: Motion, progress: Callable[[int], None] | None = None) -> JointTrajectory:
        """Whole clip: targets built at once, then one warm-started solve per frame."""
        self.reset()
        t0 = time.perf_counter()
        frames = self.frame_targets(motion)
        build_s = time.perf_counter() - t0
        T = motion.n_frames
        q = np.empty((T, self.robot.n_joints))
        compute = np.empty(T)
        cpu = np.empty(T)
        dt = 1.0 / motion.fps
        share = build_s / max(T, 1)
        for t in range(T):
            t1, c1 = time.perf_counter(), time.thread_time()
            q[t] = self._advance(frames[t], dt)
            compute[t] = time.perf_counter() - t1 + share
            cpu[t] = time.thread_time() - c1 + share
            if progress is not None and (t % 16 == 15 or t == T - 1):
                progress(16 if t % 16 == 15 else T % 16)
        info = {"retargeter": self.backend, "targets_s": build_s, "solver_failures": self.failures,
                "nonfinite_input_frames": self.nonfinite_frames,
                "collision_backtracks": 0 if self.collision_guard is None else self.collision_guard.backtracks,
                "scales": dict(self.builder.scales), "compute_cpu_s": cpu}
        return JointTrajectory(self.robot.joint_names, motion.times, q, compute_s=compute, info=info)

    # -- internals ------------------------------------------------------------
    @staticmethod
    def _finite(motion: Motion) -> tuple[Motion, int]:
        """The motion with every frame holding non-finite values replaced by the last finite one.

        One bad frame would otherwise spoil the targets of all later frames (the
        heading is unwrapped over time). Returns the motion and the number of
        frames replaced; a motion without any finite frame is returned as is.
        """
        ok = np.isfinite(motion.rotations).all(axis=(1, 2)) & np.isfinite(motion.root_translation).all(axis=1)
        if motion.joint_translations is not None:
            ok &= np.isfinite(motion.joint_translations).all(axis=(1, 2))
        if ok.all() or not ok.any():
            return motion, 0
        idx = np.where(ok, np.arange(len(ok)), 0)
        np.maximum.accumulate(idx, out=idx)
        idx[: int(np.argmax(ok))] = int(np.argmax(ok))  # leading bad frames take the first good one
        jt = None if motion.joint_translations is None else motion.joint_translations[idx]
        return replace(motion, rotations=motion.rotations[idx], root_translation=motion.root_translation[idx],
                       joint_translations=jt), int((~ok).sum())

    def frame_targets(self, motion: Motion) -> list[FrameTargets]:
        """Per-frame targets of a motion (TargetBuilder positions and torso rotation, hand rotations)."""
        motion, self.nonfinite_frames = self._finite(motion)
        tg = self.builder.build(motion)
        pos = {f: tg.position(f) for f in self.position_frames if f in tg.frames}
        torso = tg.torso_rotation if self.use_torso else None
        hands = self.hands.build(motion) if self.hands is not None else {}
        return [FrameTargets({f: p[t] for f, p in pos.items()}, None if torso is None else torso[t],
                             {f: r[t] for f, r in hands.items()}) for t in range(len(tg))]

    def _advance(self, targets: FrameTargets, dt: float) -> np.ndarray:
        q_prev = self._q
        first = self._first
        q_pred = None if first or self._q_prev2 is None else np.clip(2.0 * q_prev - self._q_prev2, self.lo, self.hi)
        try:
            q = self._solve(targets, q_prev, q_pred, None if first else dt,
                            self.config.first_frame_iterations if first else self.config.iterations)
            ok = q is not None and bool(np.all(np.isfinite(q)))
        except Exception:  # a failed QP or a numerical error: hold the last good pose
            q, ok = None, False
        if not ok:
            self.failures += 1
            q = q_prev.copy()
            self._set_state(q)
        q = self._guard(q, q_prev, None if first else dt)
        if self.collision_guard is not None and not first:
            q = self.collision_guard.backtrack(q_prev, q)
        self._q_prev2 = None if first else q_prev
        self._q = q
        self._first = False
        return q.copy()

    def _guard(self, q: np.ndarray, q_prev: np.ndarray, dt: float | None) -> np.ndarray:
        """Last guard: within the per-frame velocity box, then within the joint range."""
        if dt is not None:
            step = self.vmax * dt
            q = np.clip(q, q_prev - step, q_prev + step)
        return np.clip(q, self.lo, self.hi)
