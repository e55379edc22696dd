"""The ``placo`` retargeter: the same tasks and limits as ``mink``, through placo's KinematicsSolver.

The arm tasks relative to the shoulders are placo relative position tasks
from a link at the shoulder fixed to the chest, their world-axes targets
re-expressed in the chest's axes every iteration (what mink's
RelativeSitePositionsTask computes). The bundle's MJCF is exported to URDF (:mod:`retargetkit_placo.urdf`) and
loaded from the string. placo always has a floating base; on a fixed-base robot it is masked.
Per frame, warm-started from the previous solution, a few QP iterations
minimise the same weighted sum as the mink retargeter (placo weights are the
squared mink costs, its regularisation is the damping), under placo's joint
limits and velocity limits (``dt = 1/fps``) plus a hard joint-space box
``|q - q_prev| <= v_max / fps`` that keeps the *frame's* total motion within
the velocity limit when several iterations are run.

Self-collision avoidance (``self_collision``) adds hard joint-space rows
``n^T J dq <= gain (d - margin)`` for the near geom pairs, with distances and
normals from MuJoCo on the same model and pairs as the mink retargeter:
placo's own self-collision constraint needs collision geometry in the URDF
(no capsules) and computes every pair's distance at every solve, about
5 ms per frame on Torobo's 141 body pairs, where MuJoCo's broadphase skips
the far ones.

A floating-base robot (``base: floating``) is the mink back end's whole-body problem with placo's
floating base unmasked (:mod:`retargetkit_placo.whole_body`): the pelvis, swinging soles, knees
and a pull towards flat as tasks (mink's costs, and mink's frame-task error for the pelvis and the
soles), planted soles and the floor as hard rows; a frame whose planted soles cannot be held keeps
them where they are, then holds them as stiff tasks and plants them again; a few Newton steps put
planted soles back where they are held. Its QP is assembled on placo's Problem from the solver's
tasks (the solver's own ``solve()`` cannot take rows on the floating base).
"""

from __future__ import annotations

import mujoco
import numpy as np
import placo

from retargetkit.robots.bundle import RobotBundle
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.retargeting.targets import ARM_BASES
from retargetkit.robots.collision_pairs import CollisionGuard
from retargetkit.retargeting.ik.collisions import CollisionRows
from retargetkit.retargeting.ik.base import FrameTargets, IKRetargeter
from retargetkit.retargeting.ik.config import IKConfig
from retargetkit.retargeting.ik.ground_rows import LIMIT_GAIN
from retargetkit.retargeting.ik.model import shoulder_base_body

from .urdf import bundle_to_urdf

_FREE = 1e6  # a box bound that never binds


def _anchor_link(shoulder_frame: str) -> str:
    return f"rk_anchor_{shoulder_frame}"


class PlacoRetargeter(IKRetargeter):
    """Retargets through placo (pinocchio kinematics, eiquadprog QP)."""

    backend = "placo"

    def __init__(self, robot: RobotBundle, human: Skeleton, config: IKConfig | None = None, fps: float = 30.0):
        super().__init__(robot, human, config, fps)
        cfg = self.config
        model = mujoco.MjModel.from_xml_path(str(robot.model_path))
        anchors = self._shoulder_anchors(robot, model)
        text, self.frame_links = bundle_to_urdf(robot, model, extra_links=anchors)
        self.urdf = text
        self.wrapper = placo.RobotWrapper(str(robot.root), 0, text)
        w = self.wrapper
        for name, v in zip(robot.joint_names, self.vmax):
            w.set_velocity_limit(name, float(v))
        for name, lo, hi in zip(robot.joint_names, self.lo, self.hi):
            w.set_joint_limits(name, float(lo), float(hi))
        self.q_index = np.array([w.get_joint_offset(n) for n in robot.joint_names], dtype=int)
        nq = len(w.state.q)
        self.solver = s = placo.KinematicsSolver(w)
        s.mask_fbase(True)
        s.enable_joint_limits(True)
        s.enable_velocity_limits(True)
        s.dt = 1.0 / self.fps
        self.gains = dict(cfg.gains)
        self.position_tasks = {}
        for f in self.position_frames:
            task = s.add_position_task(self.frame_links[f], np.zeros(3))
            task.configure(f"position_{f}", "soft", self.position_weights[f] ** 2)
            self.position_tasks[f] = task
        #: arm frame -> (task, anchor link): the frame's position in the anchor's axes (see _shoulder_anchors)
        self.relative_tasks = {}
        for f in self.relative_frames:
            anchor = _anchor_link(ARM_BASES[f])
            task = s.add_relative_position_task(anchor, self.frame_links[f], np.zeros(3))
            task.configure(f"relative_{f}", "soft", self.position_weights[f] ** 2)
            self.relative_tasks[f] = (task, anchor)
        self.torso_task = None
        if self.use_torso:
            self.torso_task = s.add_orientation_task(robot.frames["torso"].body, np.eye(3))
            self.torso_task.configure("torso_orientation", "soft", cfg.weights["torso"] ** 2)
        self.hand_tasks = {}
        for f in self.hand_frames:
            task = s.add_orientation_task(robot.frames[f].body, np.eye(3))
            task.configure(f"orientation_{f}", "soft", cfg.weights["hand_orientation"] ** 2)
            self.hand_tasks[f] = task
        self.posture_task = None
        self._home_map = {n: float(v) for n, v in zip(robot.joint_names, self.home)}
        if cfg.weights.get("posture", 0.0) > 0:
            self.posture_task = s.add_joints_task()
            self.posture_task.set_joints(self._home_map)
            self.posture_task.configure("posture", "soft", cfg.weights["posture"] ** 2)
        self.velocity_task = self.acceleration_task = None
        if cfg.weights.get("velocity", 0.0) > 0:
            self.velocity_task = s.add_joints_task()
            self.velocity_task.set_joints(self._home_map)
            self.velocity_task.configure("velocity", "soft", 0.0)
        if cfg.weights.get("acceleration", 0.0) > 0:
            self.acceleration_task = s.add_joints_task()
            self.acceleration_task.set_joints(self._home_map)
            self.acceleration_task.configure("acceleration", "soft", 0.0)
        self.regularization = s.add_regularization_task(1.0)
        self.regularization.configure("damping", "soft", max(cfg.damping, 1e-12))
        # hard per-frame velocity box on q: [I; -I] q <= [q_prev + budget; -(q_prev - budget)]
        n = robot.n_joints
        A = np.zeros((2 * n, nq))
        A[np.arange(n), self.q_index] = 1.0
        A[n + np.arange(n), self.q_index] = -1.0
        self.box = s.add_joint_space_half_spaces_constraint(A, np.full(2 * n, _FREE))
        self.box.configure("frame_velocity_box", "hard", 1.0)
        self.collisions = None
        if cfg.self_collision:
            self.collisions = CollisionRows(model, robot, cfg)
        self.collision_pairs = [] if self.collisions is None else self.collisions.pairs
        if self.collision_pairs:
            self.collision_guard = CollisionGuard(model, robot, self.collision_pairs, self.collisions.qadr)
        self.collision_constraint = None
        if self.collision_pairs:
            self._no_rows = (np.zeros((1, nq)), np.ones(1))
            self.collision_constraint = s.add_joint_space_half_spaces_constraint(*self._no_rows)
            self.collision_constraint.configure("self_collisions", "hard", 1.0)
        self.whole_body_tasks = None
        if self.whole_body:
            self._init_whole_body()
        self.reset()

    # -- the whole body (a floating base) ---------------------------------------
    def _init_whole_body(self) -> None:
        from .whole_body import RowQP, WholeBodyTasks

        robot = self.robot
        self.solver.mask_fbase(False)
        wbt = self.whole_body_tasks = WholeBodyTasks(robot, self.config, self.solver, self.wrapper, self.frame_links)
        dmap = wbt.map
        self.qp = RowQP(dmap.nv)
        # joint limits of every hinge in the map's order (the bundle's, with its margin, for its joints)
        names = [wbt.model.joint(int(j)).name for j in wbt.model.dof_jntid[dmap.dof]]
        lo = np.array([self.wrapper.get_joint_limits(n)[0] for n in names])
        hi = np.array([self.wrapper.get_joint_limits(n)[1] for n in names])
        index = {n: k for k, n in enumerate(names)}
        self._bundle_in_map = np.array([index[n] for n in robot.joint_names], dtype=int)
        lo[self._bundle_in_map], hi[self._bundle_in_map] = self.lo, self.hi
        self._map_lo, self._map_hi = lo, hi
        n = len(names)
        self._limit_rows = np.zeros((2 * n, dmap.nv))
        self._limit_rows[np.arange(n), dmap.pin_v] = 1.0
        self._limit_rows[n + np.arange(n), dmap.pin_v] = -1.0
        self._bundle_v = dmap.pin_v[self._bundle_in_map]
        self._collision_rows: tuple | None = None  # (rows, bundle-column rows, h, q at linearisation)
        self._smoothing: list[tuple[object, float]] = []

    def _shoulder_anchors(self, robot: RobotBundle, model: mujoco.MjModel) -> dict[str, tuple[str, np.ndarray]]:
        """Links at the shoulder frames fixed to the chest (the shoulder body's parent), whose
        axes the relative arm targets are taken in, as mink's RelativeSitePositionsTask does."""
        bases = {ARM_BASES[f] for f in self.relative_frames}
        if not bases:
            return {}
        kin = robot.kinematics
        q = robot.q_from_mapping(robot.intermediate.tpose)
        frames = kin.frame_positions(q)
        out = {}
        for b in sorted(bases):
            parent = shoulder_base_body(model, robot, b)
            kin.set_q(q)
            pid = kin.body_id(parent)
            R, x = kin.data.xmat[pid].reshape(3, 3), kin.data.xpos[pid]
            out[_anchor_link(b)] = (parent, R.T @ (frames[b] - x))
        return out

    def _update_collision_rows(self) -> None:
        """Hard rows ``A q <= b`` keeping near geom pairs apart, linearised at the current q."""
        q = self._current_q()
        G, h = self.collisions.rows(q)
        c = self.collision_constraint
        if G is None:
            c.A, c.b = self._no_rows
            return
        A = np.zeros((len(h), self._no_rows[0].shape[1]))
        A[:, self.q_index] = G
        c.A, c.b = A, h + G @ q

    def _home_root(self) -> np.ndarray | None:
        wbt = self.whole_body_tasks
        if wbt is None:
            return None
        wbt.reset()
        r = wbt.root_qadr
        return wbt.model.qpos0[r:r + 7].copy()

    def _solved_root(self) -> np.ndarray | None:
        wbt = self.whole_body_tasks
        return None if wbt is None else wbt.data.qpos[wbt.root_qadr:wbt.root_qadr + 7].copy()

    def _set_state(self, q: np.ndarray) -> None:
        wbt = self.whole_body_tasks
        if wbt is not None:
            d = wbt.data
            d.qpos[:] = wbt.model.qpos0
            if self._root is not None:
                d.qpos[wbt.root_qadr:wbt.root_qadr + 7] = self._root
            d.qpos[wbt.qadr] = q
            wbt.map.sync(d)
            return
        state_q = self.wrapper.state.q
        state_q[:7] = [0, 0, 0, 0, 0, 0, 1]
        state_q[self.q_index] = q
        self.wrapper.state.q = state_q
        self.wrapper.update_kinematics()

    def _current_q(self) -> np.ndarray:
        return np.asarray(self.wrapper.state.q)[self.q_index]

    def _set_targets(self, targets: FrameTargets) -> None:
        gp, go = self.gains["position"], self.gains["orientation"]
        w = self.wrapper
        for f, task in self.position_tasks.items():
            p = targets.positions[f]
            if gp < 1.0:  # mink's task gain: move a fraction of the error per iteration
                cur = w.get_T_world_frame(self.frame_links[f])[:3, 3]
                p = cur + gp * (p - cur)
            task.target_world = p
        for f, (task, anchor) in self.relative_tasks.items():
            v = targets.relative[f]
            R = w.get_T_world_frame(anchor)[:3, :3]
            if gp < 1.0:
                cur = w.get_T_world_frame(self.frame_links[f])[:3, 3] - w.get_T_world_frame(anchor)[:3, 3]
                v = cur + gp * (v - cur)
            task.target = R.T @ v  # re-expressed in the chest's current axes every iteration
        if self.torso_task is not None and targets.torso_rotation is not None:
            self.torso_task.R_world_frame = self._blend(self.robot.frames["torso"].body, targets.torso_rotation, go)
        for f, task in self.hand_tasks.items():
            task.R_world_frame = self._blend(self.robot.frames[f].body, targets.hand_rotations[f], go)
        if self.posture_task is not None and self.gains["posture"] < 1.0:
            g = self.gains["posture"]
            q = self._current_q()
            self.posture_task.set_joints({n: float(c + g * (h - c)) for n, c, h in
                                          zip(self.robot.joint_names, q, self.home)})

    def _blend(self, frame: str, target: np.ndarray, gain: float) -> np.ndarray:
        if gain >= 1.0:
            return target
        cur = self.wrapper.get_T_world_frame(frame)[:3, :3]
        rel = cur.T @ target
        angle = np.arccos(np.clip((np.trace(rel) - 1) / 2, -1.0, 1.0))
        if angle < 1e-9:
            return target
        axis = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]]) / (2 * np.sin(angle))
        a = gain * angle
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        return cur @ (np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k)

    def _joint_map(self, q: np.ndarray) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.robot.joint_names, q)}

    def _solve(self, targets: FrameTargets, q_prev: np.ndarray, q_pred: np.ndarray | None, dt: float | None,
               iterations: int) -> np.ndarray:
        if self.whole_body_tasks is not None:
            return self._solve_whole_body(targets, q_prev, q_pred, dt, iterations)
        cfg = self.config
        wts = cfg.weights
        self.regularization.configure("damping", "soft", max(cfg.damping_for(dt is None), 1e-12))
        if self.velocity_task is not None:
            self.velocity_task.set_joints(self._joint_map(q_prev))
            self.velocity_task.configure("velocity", "soft", wts["velocity"] ** 2 if dt is not None else 0.0)
        if self.acceleration_task is not None:
            on = dt is not None and q_pred is not None
            if on:
                self.acceleration_task.set_joints(self._joint_map(q_pred))
            self.acceleration_task.configure("acceleration", "soft", wts["acceleration"] ** 2 if on else 0.0)
        if not np.array_equal(self._current_q(), q_prev):
            self._set_state(q_prev)
        n = self.robot.n_joints
        s = self.solver
        if dt is None:
            self.box.b = np.full(2 * n, _FREE)
            s.enable_velocity_limits(False)
        else:
            budget = self.vmax * dt
            self.box.b = np.concatenate([q_prev + budget, -(q_prev - budget)])
            s.enable_velocity_limits(True)
            s.dt = dt
        w = self.wrapper
        try:
            for it in range(iterations):
                self._set_targets(targets)
                if self.collision_constraint is not None and (it == 0 or self._first):
                    # rows on q itself stay valid across the frame's iterations (linearised at its start)
                    self._update_collision_rows()
                dq = s.solve(True)
                q = np.asarray(w.state.q)
                joints = np.clip(q[self.q_index], self.lo, self.hi)
                q[self.q_index] = joints
                q[:7] = [0, 0, 0, 0, 0, 0, 1]
                w.state.q = q
                w.update_kinematics()
                if np.max(np.abs(dq)) < cfg.tolerance:
                    break
        finally:
            s.enable_velocity_limits(True)
        return self._current_q().copy()

    # -- the whole body's frame ------------------------------------------------
    def _solve_whole_body(self, targets: FrameTargets, q_prev: np.ndarray, q_pred: np.ndarray | None,
                          dt: float | None, iterations: int) -> np.ndarray:
        """One frame of a floating base: mink's ``_solve`` on placo's kinematics and QP."""
        from .whole_body import Infeasible

        cfg = self.config
        wbt = self.whole_body_tasks
        if not np.array_equal(self._current_q(), q_prev):
            self._set_state(q_prev)
        frame_tasks = wbt.set_targets(targets, first=self._first)
        wbt.ground.start_frame(wbt.data, dt, targets.feet, cfg.whole_body.plant_feet, self._first)
        wts = cfg.weights
        self._smoothing = []
        if dt is not None and self.velocity_task is not None:
            self.velocity_task.set_joints(self._joint_map(q_prev))
            self._smoothing.append((self.velocity_task, wts["velocity"] ** 2))
        if dt is not None and q_pred is not None and self.acceleration_task is not None:
            self.acceleration_task.set_joints(self._joint_map(q_pred))
            self._smoothing.append((self.acceleration_task, wts["acceleration"] ** 2))
        damping = cfg.damping_of(dt is None, True)
        budget = None
        if dt is not None:
            step = self.vmax * dt
            if self._unlimited:  # retarget's first pass: only the legs keep their velocity limit
                step = np.where(self.leg_mask, step, _FREE)
            budget = (q_prev.copy(), step)
        try:
            self._iterate_whole_body(targets, frame_tasks, iterations, damping, budget)
        except Infeasible:
            if not self._fall_back(targets, frame_tasks, iterations, damping, budget, q_prev):
                raise
        if self._first:
            wbt.plant_first(targets)
        else:
            if wbt.swing is not None:
                wbt.swing.release()  # the settling steps put planted soles back; swinging ones need no cap
            self._settle(damping, budget)
        return self._current_q().copy()

    def _fall_back(self, targets: FrameTargets, frame_tasks: list, iterations: int, damping: float, budget,
                   q_prev: np.ndarray) -> bool:
        """mink's ``_fall_back``: without the swing caps; then the planted soles held where they are;
        then as stiff tasks, planted again where they end up; each counted. False when nothing can
        give way."""
        from .whole_body import Infeasible

        wbt = self.whole_body_tasks
        if wbt.swing is not None and wbt.swing.active:
            self._set_state(q_prev)
            wbt.swing.release()
            try:
                self._iterate_whole_body(targets, frame_tasks, iterations, damping, budget)
                self.ground_fallbacks["uncapped"] += 1
                return True
            except Infeasible:  # the planted soles are in the way too: the next fallback
                pass
        if not wbt.planted.held:
            return False
        self._set_state(q_prev)
        if wbt.swing is not None:
            wbt.swing.release()
        try:
            wbt.planted.hold_as_is(wbt.data)
            self._iterate_whole_body(targets, frame_tasks, iterations, damping, budget)
            self.ground_fallbacks["held_as_is"] += 1
            return True
        except Infeasible:  # they cannot all be held: the last fallback
            pass
        self._set_state(q_prev)
        self._iterate_whole_body(targets, frame_tasks + wbt.soften(), iterations, damping, budget)
        wbt.replant()
        self.ground_fallbacks["softened"] += 1
        return True

    def _upper_tasks(self) -> list[tuple[object, float]]:
        """The upper body's (task, weight) pairs, as the fixed base's solve weighs them."""
        cfg = self.config
        out = [(t, self.position_weights[f] ** 2) for f, t in self.position_tasks.items()]
        out += [(t, self.position_weights[f] ** 2) for f, (t, _) in self.relative_tasks.items()]
        if self.torso_task is not None:
            out.append((self.torso_task, cfg.weights["torso"] ** 2))
        out += [(t, cfg.weights["hand_orientation"] ** 2) for t in self.hand_tasks.values()]
        if self.posture_task is not None:
            out.append((self.posture_task, cfg.weights["posture"] ** 2))
        return out + self._smoothing

    def _iterate_whole_body(self, targets: FrameTargets, frame_tasks: list, iterations: int, damping: float,
                            budget) -> None:
        """A frame's warm-started IK iterations on the floating base."""
        for it in range(iterations):
            self._set_targets(targets)
            if self.collisions is not None and (it == 0 or self._first):
                self._linearise_collisions()  # once per frame (every iteration of the first, long frame)
            G, h = self._hard_rows(budget)
            dq = self.qp.solve(self._upper_tasks() + frame_tasks, damping, G, h, self.whole_body_tasks.planted_rows())
            self._apply(dq)
            if np.max(np.abs(dq)) < self.config.tolerance:
                break

    def _settle(self, damping: float, budget) -> None:
        """Newton steps of least motion that put planted soles back where they are held and every
        geom above the floor (mink's ``_settle``: the rows are exact only to first order in a long step)."""
        from retargetkit.retargeting.ik.ground_rows import SETTLE_STEPS

        from .whole_body import Infeasible

        wbt = self.whole_body_tasks
        for _ in range(SETTLE_STEPS):
            if wbt.ground.settled(wbt.data):
                return
            G, h = self._hard_rows(budget)
            try:
                dq = self.qp.solve([], max(damping, 1e-6), G, h, wbt.planted_rows())
            except Infeasible:  # held at a limit: the frame keeps its solve, counted
                self.ground_fallbacks["unsettled"] += 1
                return
            self._apply(dq)

    def _linearise_collisions(self) -> None:
        """Self-collision rows at the current joints (bundle columns; the distances do not depend
        on the root), kept for the frame's later iterations with their linearisation point."""
        q = self._current_q()
        G, h = self.collisions.rows(q)
        if G is None:
            self._collision_rows = None
            return
        rows = np.zeros((len(h), self.whole_body_tasks.map.nv))
        rows[:, self._bundle_v] = G
        self._collision_rows = (rows, G, h, q.copy())

    def _hard_rows(self, budget) -> tuple[np.ndarray, np.ndarray]:
        """``G dq <= h`` of the step from the current configuration: joint limits and the frame's
        velocity box, the ground rows (the planted soles' band apart, as equalities), the
        self-collision rows."""
        wbt = self.whole_body_tasks
        q = wbt.data.qpos[wbt.map.qadr]
        # mink's ConfigurationLimit: a step covers at most 95 % of the way to a joint limit
        up = np.maximum(LIMIT_GAIN * (self._map_hi - q), 0.0)
        down = np.maximum(LIMIT_GAIN * (q - self._map_lo), 0.0)
        if budget is not None:
            start, step = budget
            k = self._bundle_in_map
            qb = q[k]
            up[k] = np.minimum(up[k], np.maximum(start + step - qb, 0.0))
            down[k] = np.minimum(down[k], np.maximum(qb - (start - step), 0.0))
        G = [self._limit_rows]
        h = [up, down]
        Gg, hg = wbt.ground_rows()
        if Gg is not None:
            G.append(Gg)
            h.append(hg)
        if self._collision_rows is not None:
            rows, Gc, hc, q0 = self._collision_rows
            G.append(rows)
            h.append(hc - Gc @ (q[self._bundle_in_map] - q0))
        return np.vstack(G), np.concatenate(h)

    def _apply(self, dq: np.ndarray) -> None:
        """Integrate a tangent step as MuJoCo integrates its free joint, within the joint ranges."""
        wbt = self.whole_body_tasks
        d = wbt.data
        mujoco.mj_integratePos(wbt.model, d.qpos, wbt.map.to_mujoco(dq, d), 1.0)
        d.qpos[wbt.qadr] = np.clip(d.qpos[wbt.qadr], self.lo, self.hi)
        wbt.map.sync(d)
