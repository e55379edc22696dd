"""The placo back end's whole body: the mink back end's problem (:mod:`retargetkit_mink.whole_body`)
on placo's kinematics, with its floating base unmasked.

* The pelvis, swinging soles and a planted sole's pull towards flat are mink's FrameTask on
  placo's kinematics (:class:`FrameTask`: the body twist ``log(T_frame^-1 T_target)`` with its
  log Jacobian, pinocchio's ``log6``, ``Jlog6`` and local frame Jacobian), with mink's costs: the
  same error as mink, whose translation and rotation are coupled through the SE(3) logarithm.
  placo's own position and orientation tasks are decoupled and take the rotation error's
  Jacobian as the angular velocity's; on a running sole, whose target can be ~3 rad from its
  pose, that makes the Gauss-Newton steps swing between the velocity bounds. The knees are placo
  position tasks (mink's knee task is a world point too); placo weights are mink's costs squared
  (a placo weight multiplies the squared error).
* Planted soles (an equality band) and the floor (inequalities) are the rows of
  :mod:`retargetkit.retargeting.ik.ground_rows`, computed on a MuJoCo model of the bundle kept at
  the same configuration, and mapped from MuJoCo's dof space to pinocchio's (:class:`DofMap`).
* placo's KinematicsSolver cannot take such rows: its only generic row constraint
  (``add_joint_space_half_spaces_constraint``) ignores the floating base's columns, and its tasks
  and constraints cannot be written in Python. So the whole body's QP is assembled here on placo's
  own QP (``placo.Problem``, eiquadprog), from the solver's tasks (each task's ``A``, ``b`` after
  ``update()``, as ``KinematicsSolver.solve`` uses them) and the hard rows: joint limits, the
  frame's velocity box, the ground rows and the self-collision rows.
* A step is integrated as MuJoCo integrates a free joint (world-frame linear step, body-frame
  rotation), so the rows linearised on the MuJoCo model are exact to first order in the step taken.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import placo

from retargetkit.retargeting.ik.base import FrameTargets
from retargetkit.retargeting.ik.ground_rows import FloorRows, GroundRows, PlantedSoles, SwingCaps
from retargetkit.retargeting.ik.model import joint_addresses, model_with_frame_sites, site_name
from retargetkit.retargeting.whole_body import yaw_matrices


class Infeasible(RuntimeError):
    """placo's QP found no point satisfying the hard rows."""


class DofMap:
    """MuJoCo's dof space and pinocchio's tangent space of the same robot (a free joint plus hinges).

    MuJoCo's free joint velocity is (linear in the world frame, angular in the body frame);
    pinocchio's free flyer is (linear, angular) both in the body frame: ``v_world = R v_local``,
    the angular parts are equal, hinges and slides map one to one by name.
    """

    def __init__(self, model: mujoco.MjModel, wrapper, root_body: str):
        self.model, self.wrapper = model, wrapper
        free = int(model.body(root_body).jntadr[0])
        if int(model.jnt_type[free]) != int(mujoco.mjtJoint.mjJNT_FREE):
            raise ValueError(f"body {root_body!r} has no free joint")
        self.root_qadr, self.root_dof = int(model.jnt_qposadr[free]), int(model.jnt_dofadr[free])
        qadr, dof, pq, pv = [], [], [], []
        for j in range(model.njnt):
            if int(model.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                continue
            name = model.joint(j).name
            qadr.append(model.jnt_qposadr[j])
            dof.append(model.jnt_dofadr[j])
            pq.append(wrapper.get_joint_offset(name))
            pv.append(wrapper.get_joint_v_offset(name))
        self.qadr, self.dof = np.array(qadr, dtype=int), np.array(dof, dtype=int)
        self.pin_q, self.pin_v = np.array(pq, dtype=int), np.array(pv, dtype=int)
        self.nv = int(wrapper.model.nv)
        self.state = np.asarray(wrapper.state.q).copy()

    def _rotation(self, data: mujoco.MjData) -> np.ndarray:
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, data.qpos[self.root_qadr + 3:self.root_qadr + 7])
        return m.reshape(3, 3)

    def rows(self, G: np.ndarray, data: mujoco.MjData) -> np.ndarray:
        """Rows ``G dq_mujoco`` as rows in pinocchio's tangent space at ``data``'s configuration."""
        out = np.zeros((len(G), self.nv))
        out[:, self.pin_v] = G[:, self.dof]
        r = self.root_dof
        out[:, 0:3] = G[:, r:r + 3] @ self._rotation(data)
        out[:, 3:6] = G[:, r + 3:r + 6]
        return out

    def to_mujoco(self, dq: np.ndarray, data: mujoco.MjData) -> np.ndarray:
        """A pinocchio tangent step in MuJoCo's dof space."""
        v = np.zeros(self.model.nv)
        v[self.dof] = dq[self.pin_v]
        r = self.root_dof
        v[r:r + 3] = self._rotation(data) @ dq[0:3]
        v[r + 3:r + 6] = dq[3:6]
        return v

    def sync(self, data: mujoco.MjData) -> None:
        """placo's state at MuJoCo's configuration (both kinematics updated)."""
        q = self.state
        r = self.root_qadr
        q[0:3] = data.qpos[r:r + 3]
        q[3:6] = data.qpos[r + 4:r + 7]  # placo: x y z w; MuJoCo: w x y z
        q[6] = data.qpos[r + 3]
        q[self.pin_q] = data.qpos[self.qadr]
        self.wrapper.state.q = q
        self.wrapper.update_kinematics()
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_comPos(self.model, data)


class FrameTask:
    """mink's FrameTask on placo's kinematics: rows ``A dq = b`` (pinocchio tangent space) with
    ``b = log6(T_t^-1 T)`` and ``A = -Jlog6(T_t^-1 T) J_local``, i.e. ``J dq = -e`` for mink's body
    twist error ``e = log(T^-1 T_t)``; each row scaled by its cost (position rows, then rotation)."""

    def __init__(self, wrapper, frame: str, position_cost: float, orientation_cost: float):
        self.wrapper, self.frame = wrapper, frame
        self.costs = np.repeat(np.array([position_cost, orientation_cost], dtype=np.float64), 3)
        self.target = pin.SE3.Identity()

    def set_target(self, rotation: np.ndarray, position: np.ndarray) -> None:
        self.target = pin.SE3(np.asarray(rotation, dtype=np.float64), np.asarray(position, dtype=np.float64))

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        T = self.wrapper.get_T_world_frame(self.frame)
        T_tb = self.target.actInv(pin.SE3(T[:3, :3], T[:3, 3]))
        A = -pin.Jlog6(T_tb) @ self.wrapper.frame_jacobian(self.frame, "local")
        c = self.costs
        return c[:, None] * A, c * pin.log6(T_tb).vector


class RowQP:
    """One QP in pinocchio's tangent space on placo's Problem: soft tasks stacked into one
    weighted least-squares term, hard rows ``G dq <= h`` stacked into one inequality."""

    def __init__(self, nv: int):
        self.nv = nv
        self.problem = placo.Problem()
        self.dq = self.problem.add_variable(nv)

    def solve(self, tasks: list[tuple[object, float]], damping: float, G: np.ndarray | None,
              h: np.ndarray | None, equalities: tuple[np.ndarray | None, np.ndarray | None] = (None, None)
              ) -> np.ndarray:
        """``argmin sum w |A dq - b|^2 + damping |dq|^2`` subject to ``G dq <= h`` and
        ``equalities`` ``(A_eq, b_eq)``: ``A_eq dq = b_eq``; ``tasks``: (placo task, weight) pairs,
        their ``update()`` called here, or (:class:`FrameTask`, 1.0): its cost-scaled rows."""
        A, b = [np.sqrt(damping) * np.eye(self.nv)], [np.zeros(self.nv)]
        for task, w in tasks:
            if isinstance(task, FrameTask):
                a, r = task.rows()
                A.append(a)
                b.append(r)
                continue
            task.update()
            if w <= 0 or task.A.shape[0] == 0:
                continue
            s = np.sqrt(w)
            A.append(s * task.A)
            b.append(s * task.b)
        p = self.problem
        p.clear_constraints()
        e = placo.Expression()
        e.A = np.vstack(A)
        e.b = -np.concatenate(b)
        p.add_constraint(e == 0).configure("soft", 1.0)
        if G is not None and len(G):
            g = placo.Expression()
            g.A = G
            g.b = np.zeros(len(G))
            p.add_constraint(g <= h)
        A_eq, b_eq = equalities
        if A_eq is not None and len(A_eq):
            q = placo.Expression()
            q.A = A_eq
            q.b = -np.asarray(b_eq, dtype=np.float64)
            p.add_constraint(q == 0)
        try:
            p.solve()
        except RuntimeError as err:  # placo.QPError: infeasible hard rows
            raise Infeasible(str(err)) from None
        return np.asarray(self.dq.value).copy()


class WholeBodyTasks:
    """The whole body's placo tasks, its ground rows and the MuJoCo model they are computed on."""

    def __init__(self, robot, config, solver, wrapper, frame_links: dict[str, str]):
        wb = config.whole_body
        self.config = wb
        self.solver, self.wrapper = solver, wrapper
        self.model = model_with_frame_sites(robot)
        self.data = mujoco.MjData(self.model)
        self.qadr, self.dofadr = joint_addresses(self.model, robot)
        self.map = DofMap(self.model, wrapper, robot.base_body)
        self.root_qadr = self.map.root_qadr
        self.sides = tuple(robot.feet)
        self.foot_links = {s: frame_links[robot.feet[s].frame] for s in self.sides}
        self.foot_sites = {s: site_name(robot.feet[s].frame) for s in self.sides}
        self.site_ids = {s: self.model.site(n).id for s, n in self.foot_sites.items()}
        self.root = FrameTask(wrapper, robot.base_body, wb.pelvis, wb.pelvis_orientation)
        self.feet = {s: FrameTask(wrapper, self.foot_links[s], wb.foot, wb.foot_orientation) for s in self.sides}
        #: a planted sole's pull towards lying flat (its toe edge is held; the heel may rise)
        self.flat = {s: FrameTask(wrapper, self.foot_links[s], 0.0, wb.planted_flat) for s in self.sides}
        self.knees = {}
        if wb.knee > 0:
            for s in self.sides:
                if f"{s}_knee" in robot.frames:
                    self.knees[s] = self._task(solver.add_position_task(frame_links[f"{s}_knee"], np.zeros(3)),
                                               f"{s}_knee", wb.knee ** 2)
        toes = {s: robot.feet[s].corners()[:2] for s in self.sides}  # the front corners
        self.planted = PlantedSoles(self.model, self.foot_sites, toes, turn_rate=wb.planted_turn_rate)
        self.swing = SwingCaps(self.planted, wb.swing_cap_speed, wb.planted_turn_rate) if wb.swing_cap_speed > 0 else None
        self.ground = GroundRows(self.planted, FloorRows(self.model) if wb.floor else None, swing=self.swing)
        self.reset()

    @staticmethod
    def _task(task, name: str, weight: float):
        task.configure(name, "soft", max(weight, 1e-12))
        return task

    def reset(self) -> None:
        self.planted.held.clear()
        if self.swing is not None:
            self.swing.reset()
        self._softened: list[str] = []
        self._pose: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # a planted sole's pose on planting (for soften)

    # -- rows ---------------------------------------------------------------
    def ground_rows(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The planted soles' turn rows and the floor, ``G dq <= h`` in pinocchio's tangent space
        (None, None without either); the band is :meth:`planted_rows`."""
        G, h = self.ground.rows(self.data, band=False)
        return (None, None) if G is None else (self.map.rows(G, self.data), h)

    def planted_rows(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The planted soles as equalities ``A dq = b`` in pinocchio's tangent space: eiquadprog
        takes an equality as one active row, where a thin band of two inequalities next to joints
        at their limits can read as infeasible."""
        A, b = self.planted.band(self.data)
        return (None, None) if A is None else (self.map.rows(A, self.data), b)

    # -- planting -------------------------------------------------------------
    def soften(self, position_cost: float = 1000.0, orientation_cost: float = 100.0) -> list:
        """The held soles as stiff tasks at their held poses, released from the constraint (for a
        frame where holding them all is infeasible); :meth:`replant` plants them again."""
        tasks = []
        self._softened = list(self.planted.held)
        for s in self._softened:
            self.planted.release(s)
            task = FrameTask(self.wrapper, self.foot_links[s], position_cost, orientation_cost)
            p, R = self._pose[s]
            task.set_target(R, p)
            tasks.append((task, 1.0))
        return tasks

    def plant_first(self, targets: FrameTargets) -> None:
        """After the first frame's solve: plant the soles whose human foot is in contact."""
        for s in self.sides:
            if targets.feet[s][2] and self.config.plant_feet:
                self._plant_here(s)

    def replant(self) -> None:
        """Plant the softened soles where they are now (flat, on the floor)."""
        for s in self._softened:
            self._plant_here(s)
        self._softened = []

    def _plant_here(self, side: str) -> None:
        d = self.data
        self.planted.hold_here(side, d)
        sid = self.site_ids[side]
        self._pose[side] = (d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy())

    def set_targets(self, targets: FrameTargets, first: bool = False) -> list[tuple[object, float]]:
        """Targets of one frame (mink's WholeBodyTasks.set_targets): plants a sole on its landing
        frame (where its toe edge is, on the floor) and releases it at lift-off. Returns the frame's
        active (task, weight) pairs. On the ``first`` frame the soles go to their targets as tasks,
        and :meth:`plant_first` plants the contact soles where they end up."""
        cfg = self.config
        for s in self.sides:
            if targets.feet[s][2] and cfg.plant_feet and s not in self.planted.held and not first:
                self._plant_here(s)  # the landing frame
        pos, yaw = targets.root
        self.root.set_target(yaw_matrices(np.array([yaw]))[0], pos)
        tasks = [(self.root, 1.0)]
        for s in self.sides:
            p, foot_yaw, contact = targets.feet[s]
            R = yaw_matrices(np.array([foot_yaw]))[0]
            if contact and cfg.plant_feet and not first:
                if cfg.planted_flat > 0:
                    self.flat[s].set_target(R, p)
                    tasks.append((self.flat[s], 1.0))
                continue
            self.planted.release(s)
            self.feet[s].set_target(R, p)
            tasks.append((self.feet[s], 1.0))
        for s, task in self.knees.items():
            task.target_world = np.asarray(targets.knees[s], dtype=np.float64)
            tasks.append((task, cfg.knee ** 2))
        return tasks
