"""The ``mink`` retargeter: differential IK on the bundle's MJCF through mink.

Per frame, warm-started from the previous frame's solution, a few QP
iterations minimise

    sum_frames (w_f * |p_f(q) - p_f*|)^2            (head, ...: world points)
  + sum_arm (w_a * |R_c^T ((p_a(q) - p_s(q)) - v_a*)|)^2   (elbows, wrists, palms relative to
                                                    their shoulder s, in the chest's axes R_c)
  + (w_torso * |log(R_torso(q) R_torso*^T)|)^2      (+ the hand orientations; one stacked task)
  + (w_posture * |q - q_home|)^2                    (+ optional velocity / acceleration smoothing)
  + damping * |dq|^2

subject to the joint ranges (mink ConfigurationLimit), the per-frame
velocity limit (|q - q_prev| <= v_max / fps, summed over the iterations) and,
by default, self-collision avoidance (mink CollisionAvoidanceLimit on the
body pairs of :mod:`retargetkit.retargeting.ik.collisions`). The common loop
(:class:`retargetkit.retargeting.ik.base.IKRetargeter`) then clamps to the velocity box
and the joint ranges, shortens a step that still ends in a collision, and holds
the last good pose if the QP fails.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from retargetkit.robots.bundle import RobotBundle
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.retargeting.ik.base import FrameTargets, IKRetargeter, TargetTasks
from retargetkit.robots.collision_pairs import CollisionGuard, collision_body_pairs
from retargetkit.retargeting.ik.collisions import collision_limit
from retargetkit.retargeting.ik.config import IKConfig
from retargetkit.retargeting.ik.ground_rows import LIMIT_GAIN, SETTLE_STEPS
from retargetkit.retargeting.ik.model import joint_addresses, model_with_frame_sites
from .limits import FrameVelocityLimit


def available_solvers() -> tuple[str, ...]:
    """qpsolvers back ends installed here (the config's ``solver`` must be one of them)."""
    import qpsolvers

    return tuple(qpsolvers.available_solvers)


class MinkRetargeter(IKRetargeter):
    """Retargets through mink (MuJoCo kinematics, qpsolvers QP)."""

    backend = "mink"

    def __init__(self, robot: RobotBundle, human: Skeleton, config: IKConfig | None = None, fps: float = 30.0):
        super().__init__(robot, human, config, fps)
        cfg = self.config
        self.model = model_with_frame_sites(robot)
        self.configuration = mink.Configuration(self.model)
        self.data = self.configuration.data
        self.qadr, self.dofadr = joint_addresses(self.model, robot)
        self.target_tasks = TargetTasks(self, self.model, cfg.gains["position"], cfg.gains["orientation"])
        self.posture_task = None
        if cfg.weights.get("posture", 0.0) > 0:
            self.posture_task = mink.PostureTask(self.model, cost=cfg.weights["posture"], gain=cfg.gains["posture"])
            q_home = self.model.qpos0.copy()
            q_home[self.qadr] = self.home
            self.posture_task.set_target(q_home)
        wv, wa = cfg.weights.get("velocity", 0.0), cfg.weights.get("acceleration", 0.0)
        self.velocity_task = mink.PostureTask(self.model, cost=wv) if wv > 0 else None
        self.acceleration_task = mink.PostureTask(self.model, cost=wa) if wa > 0 else None
        self._q_full = self.model.qpos0.copy()
        self.config_limit = mink.ConfigurationLimit(self.model, gain=LIMIT_GAIN, min_distance_from_limits=cfg.limit_margin)
        self.velocity_limit = FrameVelocityLimit(self.model, dict(zip(robot.joint_names, self.vmax)))
        self.limits = [self.config_limit, self.velocity_limit]
        self.collision_limit = None
        self.collision_pairs: list[tuple[str, str]] = []
        if cfg.self_collision:
            self.collision_pairs = collision_body_pairs(self.model, robot, self.qadr, clearance=cfg.collision_margin)
            if self.collision_pairs:
                self.collision_limit = collision_limit(self.model, self.collision_pairs, cfg.collision_margin,
                                                       cfg.collision_distance)
                self.limits.append(self.collision_limit)
                self.collision_guard = CollisionGuard(self.model, robot, self.collision_pairs, self.qadr)
        self.tasks = self.target_tasks.tasks() + ([self.posture_task] if self.posture_task is not None else [])
        self.smoothing_tasks = [t for t in (self.velocity_task, self.acceleration_task) if t is not None]
        self.whole_body_tasks = None
        self.root_adr = None
        if self.whole_body:
            from .whole_body import WholeBodyTasks

            self.whole_body_tasks = WholeBodyTasks(self.model, robot, cfg)
            self.limits.append(self.whole_body_tasks.limit)
            self.root_adr = int(self.model.jnt_qposadr[self.model.body(robot.base_body).jntadr[0]])
        self.reset()

    def _home_root(self) -> np.ndarray | None:
        if self.root_adr is None:
            return None
        if self.whole_body_tasks is not None:
            self.whole_body_tasks.reset()
        return self.model.qpos0[self.root_adr:self.root_adr + 7].copy()

    def _solved_root(self) -> np.ndarray | None:
        return None if self.root_adr is None else self.data.qpos[self.root_adr:self.root_adr + 7].copy()

    def _set_state(self, q: np.ndarray) -> None:
        self.data.qpos[:] = self.model.qpos0
        if self.root_adr is not None and self._root is not None:
            self.data.qpos[self.root_adr:self.root_adr + 7] = self._root
        self.data.qpos[self.qadr] = q
        self.configuration.update()

    def _full(self, q: np.ndarray) -> np.ndarray:
        full = self._q_full.copy()
        full[self.qadr] = q
        return full

    def _solve(self, targets: FrameTargets, q_prev: np.ndarray, q_pred: np.ndarray | None, dt: float | None,
               iterations: int) -> np.ndarray:
        cfg = self.config
        tasks = self.tasks
        data = self.data
        if not np.array_equal(data.qpos[self.qadr], q_prev):  # (a whole body plants soles from this state)
            self._set_state(q_prev)
        if self.whole_body_tasks is not None:
            tasks = list(tasks) + self.whole_body_tasks.set_targets(targets, data, first=self._first)
            self.whole_body_tasks.ground.start_frame(data, dt, targets.feet, cfg.whole_body.plant_feet, self._first)
        self.target_tasks.set_targets(targets)
        if dt is not None and self.smoothing_tasks:
            tasks = list(tasks)
            if self.velocity_task is not None:
                self.velocity_task.set_target(self._full(q_prev))
                tasks.append(self.velocity_task)
            if self.acceleration_task is not None and q_pred is not None:
                self.acceleration_task.set_target(self._full(q_pred))
                tasks.append(self.acceleration_task)
        free = ~self.leg_mask if self.whole_body and self._unlimited else None  # (retarget's first pass)
        self.velocity_limit.start_frame(data.qpos, dt, free)
        limits = self.limits
        damping = cfg.damping_of(dt is None, self.whole_body)
        wbt = self.whole_body_tasks
        try:
            self._iterate(tasks, limits, iterations, damping)
        except mink.NoSolutionFound:
            if wbt is None or not self._fall_back(tasks, limits, iterations, damping, q_prev, dt, free):
                raise
        if wbt is not None and self._first:
            wbt.plant_first(targets, data)
        elif wbt is not None:
            if wbt.swing is not None:
                wbt.swing.release()  # the settling steps put planted soles back; swinging ones need no cap
            self._settle(limits, damping)
        return data.qpos[self.qadr].copy()

    def _fall_back(self, tasks: list, limits: list, iterations: int, damping: float, q_prev: np.ndarray,
                   dt: float | None, free) -> bool:
        """A floating-base frame its hard rows make infeasible, solved with less, each way counted:
        without the swing caps; then with the planted soles held where they are (no correction
        towards the floor this frame); then with them as stiff tasks, planted again where they end
        up (a pivot, a limit). False when nothing can give way (the frame fails)."""
        data, wbt = self.data, self.whole_body_tasks

        def restart() -> None:
            self._set_state(q_prev)
            self.velocity_limit.start_frame(data.qpos, dt, free)

        if wbt.swing is not None and wbt.swing.active:
            restart()
            wbt.swing.release()
            try:
                self._iterate(tasks, limits, iterations, damping)
                self.ground_fallbacks["uncapped"] += 1
                return True
            except mink.NoSolutionFound:  # the planted soles are in the way too: the next fallback
                pass
        if not wbt.planted.held:
            return False
        restart()
        if wbt.swing is not None:
            wbt.swing.release()
        try:
            wbt.planted.hold_as_is(data)
            self._iterate(tasks, limits, iterations, damping)
            self.ground_fallbacks["held_as_is"] += 1
            return True
        except mink.NoSolutionFound:  # they cannot all be held: the last fallback
            pass
        restart()
        self._iterate(list(tasks) + wbt.soften(), limits, iterations, damping)
        wbt.replant(data)
        self.ground_fallbacks["softened"] += 1
        return True

    def _iterate(self, tasks: list, limits: list, iterations: int, damping: float) -> None:
        """A frame's warm-started IK iterations."""
        for it in range(iterations):
            if self.collision_limit is not None and (it == 0 or self._first):
                # collision rows: linearised once per frame (every iteration of the first, long frame)
                self.collision_limit.start_frame()
            dq = mink.solve_ik(self.configuration, tasks, 1.0, self.config.solver, damping=damping, limits=limits)
            self._step(dq)
            if np.max(np.abs(dq)) < self.config.tolerance:
                break

    def _step(self, dq: np.ndarray) -> None:
        """Integrate one QP step into the configuration, within the joint ranges."""
        mujoco.mj_integratePos(self.model, self.data.qpos, dq, 1.0)
        self.data.qpos[self.qadr] = np.clip(self.data.qpos[self.qadr], self.lo, self.hi)
        self.configuration.update()

    def _settle(self, limits: list, damping: float) -> None:
        """Newton steps of least joint motion that put planted soles back where they are held and
        every geom above the floor: the frame's iterations step far (the tasks pull), and the rows
        are exact only to first order, so a long step leaves a residual of millimetres."""
        ground = self.whole_body_tasks.ground
        for _ in range(SETTLE_STEPS):
            if ground.settled(self.data):
                return
            try:
                dq = mink.solve_ik(self.configuration, [], 1.0, self.config.solver, damping=max(damping, 1e-6),
                                   limits=limits)
            except mink.NoSolutionFound:  # held at a limit: the frame keeps its solve, counted
                self.ground_fallbacks["unsettled"] += 1
                return
            self._step(dq)
