"""The whole body at inference (``model.body: whole``): the floating base, then planted feet.

**The base.** The network gives, per frame, the robot's posture (every joint, legs included, and
the base's tilt with the heading removed) and its root channels: the pelvis's velocity and turn in
its heading frame (:mod:`.root`). The heading is the human's own (the robot faces where the
performer faces; integrating the turn rate would drift), and the path is the network's velocity,
integrated in that heading from the standing start of the whole-body targets
(:class:`retargetkit.retargeting.whole_body.WholeBodyTargetBuilder`).

**Planted feet** (:class:`FootPlanter`). The network knows gaits, not the floor: integrated
velocities slide and drift, and a stance leg's length is only as right as the network. So the
refinement holds each sole that the human's foot has planted (the whole-body targets' contacts,
the same that score the IK) by its toe edge where it landed, on the floor (the heel may roll up
about it, as the IK's planted soles do), and keeps every collision geom
above the floor, frame by frame, by damped least squares over the base (6 dof) and the legs
(both hips, knees and ankles; their joint and speed limits are bounds inside the solve, so the rest of
a leg makes up for an ankle at its limit), staying close to the network's legs and to the base's path (whose
correction is carried on from frame to frame, so a held foot moves the path, not the gait). The
arms, waist and head are the network's (and the upper-body refinement's) as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.retargeting.ik.ground_rows import FloorRows

from . import root as root_channels
from .data import robot_axes
from .stream_refine import bounded_step

Z, X = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])


def base_rotation(robot, tilt: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """``(T, 4)`` (w, x, y, z) the base's world rotation from the network's ``tilt`` (the root's rotation in the
    intermediate skeleton's axes, heading removed) turned by ``yaw`` (rad about the robot's z)."""
    up, _ = robot_axes(robot)
    kin = robot.kinematics
    M = np.asarray(robot.intermediate.axes_from_robot, dtype=np.float64)
    qm = rot.from_matrix(M)
    q0 = rot.normalize(kin.model.qpos0[kin.root_adr + 3:kin.root_adr + 7])
    turn = rot.multiply(rot.from_axis_angle(up, np.asarray(yaw)), rot.normalize(tilt))
    # BVH root turn = (qm q) (qm q0)^-1  (RobotBundle.bvh_root), so q = qm^-1 turn qm q0
    return rot.normalize(rot.multiply(rot.multiply(rot.conjugate(qm), turn), rot.multiply(qm, q0)))


def next_path(prev: np.ndarray, ch: np.ndarray, yaw: float, fps: float, anchor: np.ndarray | None = None,
              pull: float = 0.0) -> np.ndarray:
    """The base's path one frame on from ``prev`` by root channels ``ch`` ``(4,)`` in the heading ``yaw``; its
    horizontal place drawn to ``anchor`` by ``pull`` of the gap (a complementary filter: the network's velocity
    from frame to frame, the anchor's place over seconds, so the integrated velocity does not drift away from
    where the performer went)."""
    p = np.asarray(prev, dtype=np.float64) + root_channels.velocity(ch, yaw, Z, X) / fps
    if anchor is not None and pull > 0.0:
        p[:2] += pull * (np.asarray(anchor)[:2] - p[:2])
    return p


def base_pose(robot, tilt: np.ndarray, ch: np.ndarray, yaw: np.ndarray, start: np.ndarray,
              fps: float, anchor: np.ndarray | None = None, pull: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The base's world pose ``(T, 3)`` m and ``(T, 4)`` (w, x, y, z) from the network's ``tilt``, root channels
    ``ch`` and the heading ``yaw`` (:func:`base_rotation`), the path starting at ``start`` and drawn to
    ``anchor`` ``(T, 3)`` by ``pull`` (:func:`next_path`)."""
    quat = base_rotation(robot, tilt, yaw)
    if anchor is None or pull <= 0.0:
        path, _ = root_channels.integrate(ch, Z, X, fps, start=start, yaw=yaw)
        return path, quat
    path = np.empty((len(ch), 3))
    path[0] = start
    for t in range(1, len(ch)):
        path[t] = next_path(path[t - 1], ch[t], yaw[t], fps, anchor[t], pull)
    return path, quat


@dataclass
class PlanterConfig:
    """Weights of the foot refinement's rows (squared metres, radians) and its iterations per frame."""

    iterations: int = 8
    plant: float = 300.0     # a planted sole's toe corners on their held places
    floor: float = 300.0     # every collision geom's lowest point at or above the floor (held on it once under)
    legs: float = 0.05       # the legs' joints near the network's
    base: float = 1.0        # the base near its path (position, m) ...
    base_turn: float = 0.3   # ... and its rotation (rad)
    apart: float = 30.0      # each pair of left-leg and right-leg geoms at least ``margin`` apart
    margin: float = 0.01     # m
    damping: float = 1e-3
    max_step: float = 0.2    # the largest step of one iteration (m and rad together: a trust region)


class FootPlanter:
    """Planted soles held, the floor kept, frame by frame (the module docstring)."""

    def __init__(self, robot, cfg: PlanterConfig | None = None):
        self.robot = robot
        self.cfg = cfg or PlanterConfig()
        kin = robot.kinematics
        self.model = kin.model
        self.data = mujoco.MjData(self.model)
        self.qadr = kin.qpos_adr
        self.root_adr = kin.root_adr
        free = [j for j in range(self.model.njnt) if int(self.model.jnt_qposadr[j]) == kin.root_adr][0]
        root_dof = int(self.model.jnt_dofadr[free])
        self.leg_joints = np.array(robot.leg_joint_indices(), dtype=int)
        self.dofs = np.concatenate([np.arange(root_dof, root_dof + 6), kin.dof_adr[self.leg_joints]])
        self.root_dof = root_dof
        self.floor = FloorRows(self.model)
        self.soles = {}
        for side, sole in robot.feet.items():
            f = robot.frames[sole.frame]
            self.soles[side] = (kin.body_id(f.body), np.asarray(f.pos, dtype=np.float64), sole.corners())
        self.legs_apart = self._legs_apart(robot)
        self.lo = robot.joint_ranges[self.leg_joints, 0]
        self.hi = robot.joint_ranges[self.leg_joints, 1]
        self._jacp = np.zeros((3, self.model.nv))
        nd, nl = len(self.dofs), len(self.leg_joints)
        self._leg_rows = np.zeros((nl, nd))      # the legs' prior: the identity on their dofs
        self._leg_rows[:, 6:] = np.eye(nl)
        self._base_rows = np.zeros((6, nd))      # the base's prior: the identity on its 6 dofs
        self._base_rows[:, :6] = np.eye(6)
        self._base_free = np.full(6, np.inf)     # the base's dofs are unbounded in the step
        self.reset()

    def _legs_apart(self, robot):
        """The distances of every left-leg geom to every right-leg geom (:class:`~.collision.SelfCollision` over
        those body pairs; None for fewer than two legs)."""
        from .collision import SelfCollision

        m = self.model
        sides = []
        for side in robot.legs:
            top = {int(m.jnt_bodyid[m.joint(j).id]) for j in robot.legs[side]}
            below = set()
            for b in range(1, m.nbody):  # a leg's bodies: those at or under one of its joints' bodies
                k = b
                while k > 0 and k not in top:
                    k = int(m.body_parentid[k])
                if k > 0:
                    below.add(m.body(b).name)
            sides.append(sorted(below))
        if len(sides) != 2:
            return None
        pairs = [(a, b) for a in sides[0] for b in sides[1]]
        apart = SelfCollision(robot, robot.joint_names, self.cfg.margin, body_pairs=pairs)
        return apart if apart.n_pairs else None

    def corners(self, side: str) -> np.ndarray:
        """``(4, 3)`` world corners of a sole at the current configuration."""
        body, pos, corners = self.soles[side]
        R = self.data.xmat[body].reshape(3, 3)
        return self.data.xpos[body] + (pos + corners) @ R.T

    def _set(self, q: np.ndarray, root_pos: np.ndarray, root_quat: np.ndarray) -> None:
        d = self.data
        d.qpos[:] = self.model.qpos0
        d.qpos[self.qadr] = q
        d.qpos[self.root_adr:self.root_adr + 3] = root_pos
        d.qpos[self.root_adr + 3:self.root_adr + 7] = root_quat
        self._forward()

    def _forward(self) -> None:
        """Kinematics and the com-based dofs the Jacobians read."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def reset(self) -> None:
        """Forget the held soles, the carried correction and the last legs (a new clip or stream)."""
        self.held: dict[str, np.ndarray] = {}   # side -> (2, 3) the held toe corners
        self.last: dict[str, np.ndarray] = {}   # side -> (2, 3) the toe corners of the frame before
        self.was: dict[str, bool] = {}          # side -> in contact on the frame before
        self.offset = np.zeros(3)               # the base's correction, carried to the next frame
        self.prev_legs: np.ndarray | None = None

    def run(self, q: np.ndarray, root_pos: np.ndarray, root_quat: np.ndarray, contact: dict[str, np.ndarray],
            vmax: np.ndarray | None = None, fps: float = 30.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """The refined ``(q, root_pos, root_quat)`` of a clip and what the refinement did; ``contact``: side ->
        ``(T,)`` the human foot's contact flags; ``vmax``: joint speed limits (rad/s, all joints) the legs keep
        from frame to frame at ``fps`` (None: none)."""
        self.reset()
        q, root_pos, root_quat = q.copy(), root_pos.copy(), root_quat.copy()
        moved = np.zeros(len(q))
        for t in range(len(q)):
            want = root_pos[t] + self.offset
            q[t], root_pos[t], root_quat[t] = self.step(q[t], root_pos[t], root_quat[t],
                                                        {s: bool(c[t]) for s, c in contact.items()}, vmax, fps)
            moved[t] = float(np.linalg.norm(root_pos[t] - want))
        return q, root_pos, root_quat, {"base_moved_cm_mean": 100.0 * float(moved.mean()) if len(q) else 0.0,
                                        "base_offset_cm_end": 100.0 * float(np.linalg.norm(self.offset))}

    def step(self, q: np.ndarray, root_pos: np.ndarray, root_quat: np.ndarray, contact: dict[str, bool],
             vmax: np.ndarray | None = None, fps: float = 30.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One frame (after :meth:`reset`, frames in order): the refined ``(q (n,), root_pos (3,), root_quat (4,))``
        of the network's, ``contact``: side -> the human foot in contact on this frame."""
        c = self.cfg
        nd = len(self.dofs)
        step_max = None if vmax is None else np.asarray(vmax, dtype=np.float64)[self.leg_joints] / float(fps)
        q = np.array(q, dtype=np.float64)
        want_pos = np.asarray(root_pos, dtype=np.float64) + self.offset
        want_quat = np.asarray(root_quat, dtype=np.float64)
        q_net = q[self.leg_joints].copy()
        self._set(q, want_pos, want_quat)
        held, last = self.held, self.last
        for side in self.soles:
            # held on the contact frames and the one after (so the sole leaves the floor after the
            # human's last contact frame, not on it), from where its toe edge was the frame before
            # (so the landing frame does not still carry the swing's speed)
            if bool(contact[side]) or self.was.get(side, False):
                if side not in held:
                    p = (last[side] if side in last else self.corners(side)[:2]).copy()
                    p[:, 2] = 0.0
                    held[side] = p
            else:
                held.pop(side, None)
            self.was[side] = bool(contact[side])
        # the legs' joint ranges and, from the frame before, their speed limits: bounds of every iteration's step
        lo, hi = self.lo, self.hi
        if step_max is not None and self.prev_legs is not None:
            lo, hi = np.maximum(lo, self.prev_legs - step_max), np.minimum(hi, self.prev_legs + step_max)
        active = np.zeros(len(self.floor.geoms), dtype=bool)
        apart_active = False
        for _ in range(c.iterations):
            rows, errs, weights = [], [], []
            for side, target in held.items():
                body, _, _ = self.soles[side]
                for k, p in enumerate(self.corners(side)[:2]):
                    mujoco.mj_jac(self.model, self.data, self._jacp, None, p, body)
                    rows.append(self._jacp[:, self.dofs].copy())
                    errs.append(target[k] - p)
                    weights.append(np.full(3, c.plant))
            # every geom found under the floor in this frame stays in the rows (an active set: dropped
            # once above, the base's pull would sink it again): raised to the floor while under it,
            # kept from moving down once above it
            low = self.floor.lowest_points(self.data)
            active |= low[:, 2] < 0.0
            for k in np.flatnonzero(active):
                mujoco.mj_jac(self.model, self.data, self._jacp, None, low[k],
                              int(self.model.geom_bodyid[self.floor.geoms[k]]))
                rows.append(self._jacp[2:3, self.dofs].copy())
                errs.append(np.array([max(-low[k, 2], 0.0)]))
                weights.append(np.array([c.floor]))
            # the two legs kept apart, on the legs' columns: once a pair is nearer than the margin in this
            # frame, every pair within 5 cm more keeps a row (pushed out to the margin while nearer, kept
            # from closing once there: without them the legs' prior pulled the knees back together on the
            # next iteration, an oscillation)
            if self.legs_apart is not None and c.apart > 0:
                Rc, dist = self.legs_apart.contact_rows(self.data.qpos[self.qadr], c.margin + 0.05)
                apart_active |= bool((dist < c.margin).any())
                if apart_active and len(dist):
                    r = np.zeros((len(dist), nd))
                    r[:, 6:] = Rc[:, self.leg_joints]
                    rows.append(r)
                    errs.append(np.maximum(c.margin - dist, 0.0))
                    weights.append(np.full(len(dist), c.apart))
            # the legs near the network's, the base near its path
            cur = self.data.qpos[self.qadr][self.leg_joints]
            rows.append(self._leg_rows)
            errs.append(q_net - cur)
            weights.append(np.full(len(self.leg_joints), c.legs))
            rows.append(self._base_rows)
            dq_rot = np.zeros(3)
            cur_quat = self.data.qpos[self.root_adr + 3:self.root_adr + 7].copy()
            mujoco.mju_subQuat(dq_rot, want_quat, cur_quat)  # in the base's frame (free joint's angular dofs)
            errs.append(np.concatenate([want_pos - self.data.qpos[self.root_adr:self.root_adr + 3], dq_rot]))
            weights.append(np.array([c.base] * 3 + [c.base_turn] * 3))
            J = np.concatenate([r.reshape(-1, nd) for r in rows])
            e = np.concatenate([np.ravel(x) for x in errs])
            w = np.concatenate(weights)
            # the step within the legs' bounds (the base's 6 dofs unbounded)
            H = J.T @ (J * w[:, None]) + c.damping * np.eye(nd)
            g = J.T @ (w * e)
            dx = bounded_step(H, g, np.linalg.solve(H, g), np.concatenate([-self._base_free, lo - cur]),
                              np.concatenate([self._base_free, hi - cur]))
            norm = float(np.linalg.norm(dx))
            if norm > c.max_step:  # conflicting rows far from their linearisation: a short step
                dx *= c.max_step / norm
            v = np.zeros(self.model.nv)
            v[self.dofs] = dx
            mujoco.mj_integratePos(self.model, self.data.qpos, v, 1.0)
            # (a leg that began outside its bounds, the network's beyond the speed box, can stay outside
            # after the trust region's shortened step)
            self.data.qpos[self.qadr[self.leg_joints]] = np.clip(self.data.qpos[self.qadr][self.leg_joints], lo, hi)
            self._forward()
        self.last = {side: self.corners(side)[:2].copy() for side in self.soles}
        new_pos = self.data.qpos[self.root_adr:self.root_adr + 3].copy()
        self.offset = new_pos - np.asarray(root_pos, dtype=np.float64)
        q[self.leg_joints] = self.prev_legs = self.data.qpos[self.qadr][self.leg_joints].copy()
        return q, new_pos, rot.normalize(self.data.qpos[self.root_adr + 3:self.root_adr + 7].copy())
