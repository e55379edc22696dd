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

import logging
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from retargetkit.errors import ConfigError
from retargetkit.kinematics.motion import Motion
from retargetkit.retargeter import Retargeter
from retargetkit.robots.bundle import RobotBundle
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.retargeting.targets import ARM_BASES, HANDS, REQUIRED_ROLES, TargetBuilder, Targets
from retargetkit.trajectory import JointTrajectory

from retargetkit.retargeting.ik.config import IKConfig


@dataclass
class FrameTargets:
    """Targets of one frame: world positions of robot frames, arm frames relative to their
    shoulder frames (``relative``: frame -> world-axes vector from the base), torso and
    hand-body rotations."""

    positions: dict[str, np.ndarray]
    torso_rotation: np.ndarray | None
    hand_rotations: dict[str, np.ndarray]
    relative: dict[str, np.ndarray] = field(default_factory=dict)
    #: a floating base's pelvis target: position and yaw (None for a fixed base)
    root: tuple[np.ndarray, float] | None = None
    #: side -> the sole's target position, yaw and whether it is planted (the human foot in contact)
    feet: dict[str, tuple[np.ndarray, float, bool]] = field(default_factory=dict)
    knees: dict[str, np.ndarray] = field(default_factory=dict)


#: the ways a floating-base frame gives way when its planted soles cannot all be held (counted per clip)
GROUND_FALLBACKS = ("uncapped", "held_as_is", "softened", "unsettled")


class IKRetargeter(Retargeter):
    """Base of the differential-IK retargeters (one QP per iteration, a few iterations per frame)."""

    required_roles = REQUIRED_ROLES
    backend = "ik"

    def __init__(self, robot: RobotBundle, human: Skeleton, config: IKConfig | None = None, fps: float = 30.0):
        super().__init__(robot, human)
        self.config = (config or IKConfig()).for_base(robot.floating_base)
        cfg = self.config
        #: a floating base: the root travels and turns, so the upper body's targets are taken with the
        #: heading removed per frame and turned back (:mod:`retargetkit.retargeting.whole_body`)
        self.whole_body = robot.floating_base
        self.builder = TargetBuilder(robot, human, scale=cfg.scale or None,
                                     heading="per_frame" if self.whole_body else cfg.heading,
                                     up=cfg.up, forward=cfg.forward, heading_tau=cfg.heading_tau,
                                     head_target=cfg.head_target)
        self.whole = None
        if self.whole_body:
            from retargetkit.retargeting.whole_body import WholeBodyTargetBuilder

            from retargetkit.retargeting.whole_body import WholeBodyStream

            self.whole = WholeBodyTargetBuilder(robot, human, self.builder, cfg.whole_body.thresholds(),
                                                cfg.whole_body.scale)
            self._stream = WholeBodyStream(self.whole)  # the live step's (causal) targets
        self._heading = self.builder.heading_tracker()  # the stream's (step); retarget uses a fresh one
        weights = cfg.position_weights()
        #: frames with a position task, in TargetBuilder order
        position_frames = tuple(f for f in self.builder.frames if f in weights)
        #: of those, the arm frames tracked relative to their shoulder frame (``arm_tasks: shoulder``)
        self.relative_frames = tuple(f for f in position_frames if cfg.arm_tasks == "shoulder"
                                     and ARM_BASES.get(f) in self.builder.frames)
        self.position_frames = tuple(f for f in position_frames if f not in self.relative_frames)
        self.position_weights = {f: weights[f] for f in position_frames}
        self.use_torso = cfg.weights.get("torso", 0.0) > 0 and "torso" in robot.frames
        self.hand_frames: tuple[str, ...] = ()
        self.hand_orientation = "off"
        if cfg.weights.get("hand_orientation", 0.0) > 0:
            self.hand_orientation = self.builder.hands.status
            if self.hand_orientation == "ok":
                self.hand_frames = tuple(f for f in HANDS if f in self.builder.hands.rest)
            elif cfg.hand_orientation_required:
                err = ConfigError(f"hand orientation: {self.hand_orientation}; or set weights.hand_orientation: 0")
                err.config_key = "weights.hand_orientation"
                raise err
            else:  # the default asked for it: go on without, and say so
                logging.getLogger(__name__).warning("%s: hand orientation task off: %s", self.backend,
                                                    self.hand_orientation)
        self.lo = robot.joint_ranges[:, 0] + cfg.limit_margin
        self.hi = robot.joint_ranges[:, 1] - cfg.limit_margin
        bad = self.lo > self.hi
        self.lo[bad] = self.hi[bad] = robot.joint_ranges[bad].mean(axis=1)
        self.vmax = robot.velocity_limits * cfg.velocity_scale
        self.fps = float(fps)
        self.home = np.clip(robot.home, self.lo, self.hi)
        self._q = self.home.copy()
        #: a floating base's pose (position, quaternion w x y z) after the last frame, else None
        self._root: np.ndarray | None = None
        self._q_prev2: np.ndarray | None = None
        self._first = True
        self._unlimited = False  # retarget's first pass (offline_velocity: nearest): no velocity limit
        #: a floating base's leg joints: they keep their velocity limit in the first pass
        self.leg_mask = np.isin(robot.joint_names, [j for leg in robot.legs.values() for j in leg])
        self._metric: TaskMetric | None = None
        self.failures = 0
        self.nonfinite_frames = 0
        #: a floating base's frames that could not hold every constraint as asked: solved without the swing
        #: caps (``uncapped``), planted soles kept where they were (``held_as_is``), held as stiff tasks
        #: (``softened``), left unsettled at a limit (``unsettled``)
        self.ground_fallbacks = dict.fromkeys(GROUND_FALLBACKS, 0)
        self._whole_info: dict = {}
        #: set by a back end with self-collision avoidance (see retargetkit.robots.collision_pairs.CollisionGuard)
        self.collision_guard = None

    # -- back end -------------------------------------------------------------
    def _set_state(self, q: np.ndarray) -> None:
        """Put the solver's configuration at ``q`` (bundle joint order) and, for a floating base,
        the root at ``self._root``."""
        raise NotImplementedError

    def _home_root(self) -> np.ndarray | None:
        """The standing root pose a whole-body clip starts from (None for a fixed base)."""
        return None

    def _solved_root(self) -> np.ndarray | None:
        """The root pose of the last solve (a floating base's back end overrides this)."""
        return None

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
        self._root = self._home_root()
        self._q_prev2 = None
        self._first = True
        self._heading.reset()
        if self.whole is not None:
            self._stream.reset()
        self.failures = 0
        self.ground_fallbacks = dict.fromkeys(GROUND_FALLBACKS, 0)
        if self.collision_guard is not None:
            self.collision_guard.backtracks = 0
        self._set_state(self._q)

    def step(self, motion: Motion) -> np.ndarray:
        """The newest frame of ``motion``; the heading filter carries over from earlier steps,
        so a stream of steps gives what :meth:`retarget` gives on the whole clip."""
        n = motion.n_frames
        if self.whole is not None:  # a floating base: causal contacts and ground over the stream
            motion, self.nonfinite_frames = self._finite(motion)
            frames = self._frame_targets(self._stream(motion).upper)
        else:
            frames = self.frame_targets(motion.slice(n - 1, n), self._heading)
        return self._advance(frames[-1], 1.0 / motion.fps)

    def root_pose(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The floating base's pose after the last step (None for a fixed base)."""
        if self._root is None:
            return None
        return self._root[:3].copy(), self._root[3:7].copy()

    def retarget(self, motion: Motion, progress: Callable[[int], None] | None = None) -> JointTrajectory:
        """Whole clip: targets built at once, then one warm-started solve per frame.

        With ``offline_velocity: nearest`` (default) the frames are solved without the
        velocity limit and the result is replaced by the nearest velocity-feasible
        trajectory (:func:`retargetkit.retargeting.velocity.nearest_velocity_feasible`: a too-fast
        motion loses amplitude instead of lagging), then clamped to the joint ranges and
        made collision-free frame by frame; ``causal`` runs the live loop (:meth:`step`).
        """
        self.reset()
        t0 = time.perf_counter()
        frames = self.frame_targets(motion, self.builder.heading_tracker())
        build_s = time.perf_counter() - t0
        T = motion.n_frames
        q = np.empty((T, self.robot.n_joints))
        root = np.empty((T, 7)) if self.whole_body else None
        compute = np.empty(T)
        cpu = np.empty(T)
        dt = 1.0 / motion.fps
        # a floating base's first pass keeps its legs' velocity limits (a later pass over the legs would
        # move planted soles); only the other joints are made velocity-feasible afterwards
        nearest = self.config.offline_velocity == "nearest"
        self._unlimited = nearest
        share = build_s / max(T, 1)
        try:
            for t in range(T):
                t1, c1 = time.perf_counter(), time.thread_time()
                q[t] = self._advance(frames[t], dt)
                if root is not None:
                    root[t] = self._root
                compute[t] = time.perf_counter() - t1 + share
                cpu[t] = time.thread_time() - c1 + share
                if progress is not None and (t % 16 == 15 or t == T - 1):
                    progress(16 if t % 16 == 15 else T % 16)
        finally:
            self._unlimited = False
        if nearest and T > 1:
            t1, c1 = time.perf_counter(), time.thread_time()
            q = self._velocity_feasible(q, dt)
            post, post_cpu = time.perf_counter() - t1, time.thread_time() - c1
            compute += post / T
            cpu += post_cpu / T
            self._q, self._q_prev2 = q[-1].copy(), q[-2].copy()
            self._set_state(self._q)
        info = {"retargeter": self.backend, "targets_s": build_s, "solver_failures": self.failures,
                "nonfinite_input_frames": self.nonfinite_frames,
                "collision_backtracks": 0 if self.collision_guard is None else self.collision_guard.backtracks,
                "scales": dict(self.builder.scales), "hand_orientation": self.hand_orientation,
                "compute_cpu_s": cpu}
        if self.whole is not None:
            info["whole_body"] = dict(self._whole_info, ground_fallbacks=dict(self.ground_fallbacks))
        return JointTrajectory(self.robot.joint_names, motion.times, q, compute_s=compute, info=info,
                               root_pos=None if root is None else root[:, :3],
                               root_quat=None if root is None else root[:, 3:])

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

    def targets(self, motion: Motion) -> Targets:
        """The TargetBuilder targets of a whole clip with this retargeter's settings (its heading,
        scales and axes): what its metrics are measured against."""
        motion, _ = self._finite(motion)
        if self.whole is not None:
            tg = self.whole.build(motion).upper
        else:
            tg = self.builder.build(motion, self.builder.heading_tracker())
        return tg if self.config.arm_tasks == "shoulder" else replace(tg, arm_bases={})

    def frame_targets(self, motion: Motion, heading=None) -> list[FrameTargets]:
        """Per-frame targets of a motion (world and shoulder-relative positions, torso and hand
        rotations); ``heading``: the heading tracker (default a fresh one)."""
        motion, self.nonfinite_frames = self._finite(motion)
        if self.whole is not None:
            tg = self.whole.build(motion).upper
            wb = tg.whole_body
            self._whole_info = dict(wb.info, contact_share={s: float(f.contact.mean()) for s, f in wb.feet.items()})
        else:
            tg = self.builder.build(motion, heading)
        return self._frame_targets(tg)

    def _frame_targets(self, tg: Targets) -> list[FrameTargets]:
        """Per-frame targets from a clip's targets (and their whole-body part)."""
        pos = {f: tg.position(f) for f in self.position_frames}
        rel = {f: tg.relative(f) for f in self.relative_frames}
        torso = tg.torso_rotation if self.use_torso else None
        hands = {f: tg.hand_rotations[f] for f in self.hand_frames}
        out = [FrameTargets({f: p[t] for f, p in pos.items()}, None if torso is None else torso[t],
                            {f: r[t] for f, r in hands.items()}, {f: v[t] for f, v in rel.items()})
               for t in range(len(tg))]
        wb = tg.whole_body
        if wb is not None:
            for t, ft in enumerate(out):
                ft.root = (wb.root_position[t], float(wb.root_yaw[t]))
                ft.feet = {s: (f.position[t], float(f.yaw[t]), bool(f.planted[t])) for s, f in wb.feet.items()}
                ft.knees = {s: k[t] for s, k in wb.knees.items()}
        return out

    def _velocity_feasible(self, q: np.ndarray, dt: float) -> np.ndarray:
        """The velocity-feasible trajectory nearest to ``q`` in the metric of the tasks
        (:class:`TaskMetric`), within the ranges and collision-free."""
        from retargetkit.retargeting.velocity import nearest_velocity_feasible

        if self._metric is None:
            self._metric = TaskMetric(self)
        step = self.vmax * dt
        out = np.clip(nearest_velocity_feasible(q, step, metric=self._metric(q)), self.lo, self.hi)
        if self.whole_body:  # the legs were solved within their limits and carry the planted soles
            out[:, self.leg_mask] = q[:, self.leg_mask]
        guard = self.collision_guard
        if guard is not None:
            if guard.min_distance(out[0], 0.0) < min(guard.min_distance(q[0], 0.0), 0.0):
                out[0] = q[0]  # the first pass's first frame was solved with the collision constraint
            for t in range(1, len(out)):
                # a shortened step moves the next frame's box: clamp into it, then towards the previous frame
                prev = out[t - 1].copy()
                prev[self.leg_mask] = out[t, self.leg_mask]  # (the legs stay: the step is the other joints')
                out[t] = np.clip(out[t], prev - step, prev + step)
                out[t] = guard.backtrack(prev, out[t])
        return out

    def _advance(self, targets: FrameTargets, dt: float) -> np.ndarray:
        q_prev = self._q
        # no velocity limit for this frame (a floating base's legs keep theirs: :meth:`retarget`)
        first = self._first or (self._unlimited and not self.whole_body)
        q_pred = None if first or self._q_prev2 is None else np.clip(2.0 * q_prev - self._q_prev2, self.lo, self.hi)
        try:
            iterations = (self.config.first_frame_iterations if self._first else
                          self.config.whole_body.iterations if self.whole_body else self.config.iterations)
            q = self._solve(targets, q_prev, q_pred, None if first else dt, iterations)
            ok = q is not None and bool(np.all(np.isfinite(q)))
        except Exception:  # a failed QP or a numerical error: hold the last good pose
            q, ok = None, False
        if not ok:
            self.failures += 1
            q = q_prev.copy()
            self._set_state(q)
        elif self.whole_body:
            self._root = self._solved_root()
        q = self._guard(q, q_prev, None if first else dt)
        if self.collision_guard is not None and not self._first and not self.whole_body:
            # (a floating base keeps the solve: shortening the joints' step alone would move planted soles)
            q = self.collision_guard.backtrack(q_prev, q)
        self._q_prev2 = None if first else q_prev
        self._q = q
        self._first = False
        return q.copy()

    def _guard(self, q: np.ndarray, q_prev: np.ndarray, dt: float | None) -> np.ndarray:
        """Last guard: within the per-frame velocity box, then within the joint range."""
        if dt is not None:
            step = self.vmax * dt
            if self._unlimited:  # a floating base's first pass: only the legs are limited
                step = np.where(self.leg_mask, step, np.inf)
            q = np.clip(q, q_prev - step, q_prev + step)
        return np.clip(q, self.lo, self.hi)


class TargetTasks:
    """The target-following tasks of an IK retargeter on a MuJoCo model with frame sites (mink
    tasks): world points, shoulder-relative arm points, torso and hand orientations. The mink back
    end solves with them; :class:`TaskMetric` weighs joint errors by their Jacobians."""

    def __init__(self, rt: IKRetargeter, model, position_gain: float = 1.0, orientation_gain: float = 1.0):
        from retargetkit.retargeting.ik.model import shoulder_base_body, site_name
        from retargetkit.retargeting.ik.tasks import BodyOrientationsTask, RelativeSitePositionsTask, SitePositionsTask

        w, robot = rt.position_weights, rt.robot
        self.position_frames, self.relative_frames = rt.position_frames, rt.relative_frames
        self.position = None
        if self.position_frames:
            self.position = SitePositionsTask(model, [site_name(f) for f in self.position_frames],
                                              [w[f] for f in self.position_frames], gain=position_gain)
        self.relative = None
        if self.relative_frames:
            bases = [ARM_BASES[f] for f in self.relative_frames]
            self.relative = RelativeSitePositionsTask(
                model, [site_name(f) for f in self.relative_frames], [site_name(b) for b in bases],
                [shoulder_base_body(model, robot, b) for b in bases], [w[f] for f in self.relative_frames],
                gain=position_gain)
        #: frames with an orientation task (the torso, the hands), stacked in one task
        self.orientation_frames = (("torso",) if rt.use_torso else ()) + tuple(rt.hand_frames)
        self.orientation = None
        if self.orientation_frames:
            cw = rt.config.weights
            self.orientation = BodyOrientationsTask(
                model, [robot.frames[f].body for f in self.orientation_frames],
                [cw["torso"] if f == "torso" else cw["hand_orientation"] for f in self.orientation_frames],
                gain=orientation_gain)

    def tasks(self) -> list:
        return [t for t in (self.position, self.relative, self.orientation) if t is not None]

    def set_targets(self, targets: FrameTargets) -> None:
        if self.position is not None:
            for i, f in enumerate(self.position_frames):
                self.position.set_target(i, targets.positions[f])
        if self.relative is not None:
            for i, f in enumerate(self.relative_frames):
                self.relative.set_target(i, targets.relative[f])
        if self.orientation is not None:
            for i, f in enumerate(self.orientation_frames):
                self.orientation.set_target(i, targets.torso_rotation if f == "torso" else targets.hand_rotations[f])


class TaskMetric:
    """Per-frame joint-space metric ``M_t = sum_k (w_k J_k)^T (w_k J_k) + alpha * tr/n * I`` of a
    retargeter's :class:`TargetTasks` at a trajectory's frames: how much a joint error costs there.
    The identity share ``alpha`` keeps the metric definite and the joints near the unlimited
    solution where the tasks do not see them. The same for every back end."""

    def __init__(self, rt: IKRetargeter, alpha: float = 0.3):
        import mink

        from retargetkit.retargeting.ik.model import joint_addresses, model_with_frame_sites

        model = model_with_frame_sites(rt.robot)
        self.configuration = mink.Configuration(model)
        self.qadr, self.dofadr = joint_addresses(model, rt.robot)
        self.tasks = TargetTasks(rt, model).tasks()
        self.alpha = alpha

    def __call__(self, q: np.ndarray) -> np.ndarray:
        c = self.configuration
        n = q.shape[1]
        out = np.empty((len(q), n, n))
        full = c.model.qpos0.copy()
        for t in range(len(q)):
            full[self.qadr] = q[t]
            c.update(full)
            J = np.vstack([task.cost[:, None] * task.compute_jacobian(c)[:, self.dofadr] for task in self.tasks]
                          or [np.zeros((0, n))])
            H = J.T @ J
            out[t] = H + self.alpha * max(float(np.trace(H)) / n, 1e-6) * np.eye(n)
        return out
