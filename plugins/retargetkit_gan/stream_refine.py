"""The streaming refinement: the newest frame's joint angles by damped Gauss-Newton steps (numpy).

:class:`FrameRefiner` minimises, for one frame,

    limb * |limb_r(q) - limb_h|^2 + stream_orient / 4 * sum_hands |log(R_h R_r(q)^T)|^2
        + stream_prior * |q - q_net|^2 + stream_previous * |q - q_prev|^2

(the offline refinement's limb and orientation terms, :mod:`.refine`; ``|log|^2 / 4`` is
the small-angle form of its ``1 - <q_r, q_h>^2``) plus, for every geom pair nearer than
``margin``, a row asking its distance (MuJoCo's, linearised with MuJoCo's point Jacobians)
back to the margin (weight ``stream_collision``). The joint ranges are kept by a bounded
step. The prior and previous terms damp the step (Levenberg-Marquardt-like); at
``stream_previous`` 0.01 a head target the robot could not reach made it overshoot about the
neck's yaw every frame.

The kinematics: :class:`BodySkeleton` (the fast path) reads the needed skeleton points and
hand frames off one ``mj_kinematics`` call, with ``mj_jac`` Jacobians, wherever the
intermediate skeleton reproduces the robot's chains (measured at load); otherwise
:class:`SkeletonFK`, the intermediate skeleton's own FK (each actuated joint turns its subtree
about its world axis; depth level by depth level). What keeps a step near 0.4 ms: one
Gauss-Newton step by default, the contact rows measured once per frame at the warm start
(and moved to first order with the step), the diagonal terms added to the normal equations
instead of stacked as rows, and the human side in plain floats.
"""

from __future__ import annotations

import math

import numpy as np

from .config import RefineConfig
from .fast import _qmul1


def limb_weights(setup, cfg: RefineConfig) -> list[float]:
    """Per robot end effector (the model's order): its weight in the limb term."""
    return [cfg.limb_head if e.role == "head" else 1.0 for e in setup.dom_r.end_effectors]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` over the last axis without its axis bookkeeping (a few microseconds matter here)."""
    a, b = np.broadcast_arrays(a, b)
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], -1)


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` of rotation matrices ``(..., 3, 3)`` (angle in [0, pi])."""
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    cos = np.clip((R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    s = np.sin(angle)
    small = s < 1e-6
    scale = np.where(small, 0.5, angle / (2.0 * np.where(small, 1.0, s)))
    out = v * scale[..., None]
    near_pi = small & (cos < 0)
    if near_pi.any():  # angle ~ pi: the axis from the symmetric part
        for idx in zip(*np.nonzero(near_pi)):
            M = (R[idx] + np.eye(3)) / 2.0
            k = int(np.argmax(np.diag(M)))
            axis = M[k] / np.sqrt(max(M[k, k], 1e-12))
            out[idx] = np.pi * axis / max(np.linalg.norm(axis), 1e-12)
    return out


class SkeletonFK:
    """Forward kinematics of a robot's intermediate skeleton in numpy, for joint values in the bundle's order.

    Rest pose = the robot at ``intermediate.tpose``; coordinates are the skeleton's (BVH axes, metres).
    """

    def __init__(self, robot):
        inter = robot.intermediate
        sk = inter.skeleton
        self.parents = np.asarray(sk.parents, dtype=int)
        self.offsets = np.asarray(sk.offsets, dtype=np.float64) * sk.scale_to_m
        names = list(robot.joint_names)
        self.n_joints = len(names)
        J = sk.n_joints
        # (robot joint, skeleton joint) drive pairs; the first drive of a skeleton joint turns it
        pairs, seen = [], set()
        for j, name in enumerate(inter.robot_joint):
            if name is not None and name in names and j not in seen:
                pairs.append((names.index(name), j))
                seen.add(j)
        self.k_robot = np.array([i for i, _ in pairs], dtype=int)
        self.k_skel = np.array([j for _, j in pairs], dtype=int)
        self.k_parent = self.parents[self.k_skel]
        self.k_axis = np.asarray(inter.axis, dtype=np.float64)[self.k_skel]
        self.k_sign = np.asarray(inter.sign, dtype=np.float64)[self.k_skel]
        self.k_q0 = np.array([inter.tpose.get(names[i], 0.0) for i in self.k_robot])
        a = self.k_axis
        self._K = np.zeros((len(a), 3, 3))
        self._K[:, 0, 1], self._K[:, 0, 2], self._K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
        self._K[:, 1, 0], self._K[:, 2, 0], self._K[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
        self._KK = self._K @ self._K
        #: drive -> robot joint scatter ``(K, n)``: a Jacobian over drives times this is one over joints
        self.scatter = np.zeros((len(pairs), self.n_joints))
        self.scatter[np.arange(len(pairs)), self.k_robot] = 1.0
        depth = np.zeros(J, dtype=int)
        for j in range(J):
            p = self.parents[j]
            depth[j] = 0 if p < 0 else depth[p] + 1
        self.roots = np.flatnonzero(depth == 0)
        self.levels = [(np.flatnonzero(depth == d), self.parents[depth == d]) for d in range(1, int(depth.max()) + 1)]
        anc = np.zeros((J, J), dtype=bool)  # anc[a, j]: j is a or an ancestor of a
        for j in range(J):
            k = j
            while k >= 0:
                anc[j, k] = True
                k = self.parents[k]
        #: ``moves[a, k]``: drive k turns skeleton joint a's frame (k's joint is a or above it)
        self.moves = anc[:, self.k_skel].astype(np.float64)

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions ``(J, 3)`` and world rotations ``(J, 3, 3)`` (each joint's own turn included)."""
        J = len(self.parents)
        theta = self.k_sign * (np.asarray(q, dtype=np.float64)[self.k_robot] - self.k_q0)
        local = np.empty((J, 3, 3))
        local[:] = np.eye(3)
        local[self.k_skel] = np.eye(3) + np.sin(theta)[:, None, None] * self._K + (1.0 - np.cos(theta))[:, None, None] * self._KK
        G = np.empty((J, 3, 3))
        pos = np.empty((J, 3))
        G[self.roots], pos[self.roots] = local[self.roots], self.offsets[self.roots]
        for js, ps in self.levels:
            Gp = G[ps]
            G[js] = Gp @ local[js]
            pos[js] = pos[ps] + (Gp @ self.offsets[js][:, :, None])[..., 0]
        return pos, G

    def world_rotations(self, q: np.ndarray) -> np.ndarray:
        return self.fk(q)[1]

    def drive_axes(self, pos: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each drive's world axis ``(K, 3)`` (signed: d rotation / d q) and its joint's position ``(K, 3)``."""
        Gp = np.where((self.k_parent >= 0)[:, None, None], G[np.maximum(self.k_parent, 0)], np.eye(3))
        return self.k_sign[:, None] * (Gp @ self.k_axis[:, :, None])[..., 0], pos[self.k_skel]


class BodySkeleton:
    """The points and hand frames :class:`FrameRefiner` needs, read off MuJoCo's kinematics of the robot.

    Each needed skeleton joint is fixed in the MuJoCo body its last drive moves (the base body
    above every drive); one ``mj_kinematics`` call then gives every position and rotation, and
    ``mj_jac`` / ``mj_jacBody`` the Jacobians. That equals :class:`SkeletonFK` exactly when the
    intermediate skeleton reproduces the robot's chains (hinges only), which :meth:`matches`
    measures; otherwise the refiner keeps :class:`SkeletonFK`.
    """

    def __init__(self, robot, fk: SkeletonFK, points: np.ndarray, hand_joints: np.ndarray):
        import mujoco

        from retargetkit.kinematics import rotations as rot

        self._mj = mujoco
        kin = robot.kinematics
        m = self.model = kin.model
        self.data = mujoco.MjData(m)
        self.qadr = np.asarray(kin.qpos_adr)
        self.dof = np.asarray(kin.dof_adr)
        self._dof_all = bool(np.array_equal(self.dof, np.arange(m.nv)))  # no gather needed
        self._all_q = bool(np.array_equal(np.sort(self.qadr), np.arange(m.nq)))
        self.data.qpos[:] = m.qpos0
        jnt = np.array([m.dof_jntid[a] for a in kin.dof_adr], dtype=int)  # bundle joint -> MuJoCo joint
        self.hinge = bool(np.all(m.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_HINGE))
        self.A = np.asarray(robot.intermediate.axes_from_robot, dtype=np.float64)
        base = kin.body_id(robot.base_body)
        # the body each skeleton joint is fixed in: that of its nearest drive at or above it
        drive_body = {int(j): int(m.jnt_bodyid[jnt[i]]) for i, j in zip(fk.k_robot, fk.k_skel)}

        def body_of(j: int) -> int:
            while j >= 0 and j not in drive_body:
                j = int(fk.parents[j])
            return drive_body.get(j, base)

        self.points = np.asarray(points, dtype=int)
        self.hand_joints = np.asarray(hand_joints, dtype=int)
        self.point_body = [body_of(j) for j in self.points]
        self.hand_body = [body_of(j) for j in self.hand_joints]
        # constants from the T-pose: the points in their bodies' frames, the hand bodies' rest rotations
        q_t = robot.q_from_mapping(robot.intermediate.tpose)
        pos_t, _ = fk.fk(q_t)
        self._set(q_t)
        d = self.data
        anchor = d.xanchor[jnt[fk.k_robot[0]]].copy()
        origin = anchor - self.A.T @ pos_t[fk.k_skel[0]]  # the skeleton's origin in the robot's world
        xm = d.xmat.reshape(-1, 3, 3)
        world_t = origin + pos_t[self.points] @ self.A  # (P, 3) robot world
        pb = np.array(self.point_body, dtype=int)
        self.local = np.einsum("pji,pj->pi", xm[pb], world_t - d.xpos[pb])
        a = rot.from_matrix(self.A)
        #: per hand, the quaternions that take MuJoCo's body quaternion to the skeleton's rotation from the T-pose
        self._hand_q = [(tuple(a.tolist()), tuple(rot.conjugate(rot.multiply(a, d.xquat[b])).tolist()))
                        for b in self.hand_body]
        self._jp = np.zeros((len(self.points), 3, m.nv))
        self._jr = np.zeros((len(self.hand_body), 3, m.nv))

    def _set(self, q: np.ndarray) -> None:
        if not self._all_q:  # other coordinates (a free joint, passive joints) at the model's defaults
            self.data.qpos[:] = self.model.qpos0
        self.data.qpos[self.qadr] = q
        self._mj.mj_kinematics(self.model, self.data)

    def poses(self, q: np.ndarray, jacobians: bool = True):
        """Points ``(P, 3)`` (skeleton axes) and the hands' rotations from the T-pose (skeleton axes, a
        ``(w, x, y, z)`` tuple per hand); with ``jacobians`` also ``(P, 3, n)`` (d point / d q) and
        ``(H, 3, n)`` (world angular velocity / d q), in skeleton axes."""
        mj, m, d = self._mj, self.model, self.data
        self._set(q)
        xm = d.xmat.reshape(-1, 3, 3)
        pb = self.point_body
        world = d.xpos[pb] + (xm[pb] @ self.local[:, :, None])[..., 0]
        hands = [_qmul1(_qmul1(a, tuple(d.xquat[b].tolist())), rest) for (a, rest), b in zip(self._hand_q, self.hand_body)]
        if not jacobians:
            return world @ self.A.T, hands
        mj.mj_comPos(m, d)
        for k, b in enumerate(pb):
            mj.mj_jac(m, d, self._jp[k], None, world[k], b)
        for k, b in enumerate(self.hand_body):
            mj.mj_jacBody(m, d, None, self._jr[k], b)
        A = self.A
        jp, jr = (self._jp, self._jr) if self._dof_all else (self._jp[:, :, self.dof], self._jr[:, :, self.dof])
        return world @ A.T, hands, A @ jp, A @ jr

    def matches(self, fk: SkeletonFK, robot, trials: int = 8, seed: int = 0) -> bool:
        """Whether it gives :class:`SkeletonFK`'s point differences (to 0.1 mm) and hand rotations (to 0.05 deg)
        at random joint values within the ranges."""
        from retargetkit.kinematics import rotations as rot

        if not self.hinge:
            return False
        rng = np.random.default_rng(seed)
        lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
        for _ in range(trials):
            q = rng.uniform(lo, hi)
            pos, G = fk.fk(q)
            p, hands = self.poses(q, jacobians=False)
            ref = pos[self.points]
            if np.abs((p - p[:1]) - (ref - ref[:1])).max() > 1e-4:
                return False
            if hands and np.abs(rot.to_matrix(np.array(hands)) - G[self.hand_joints]).max() > 1e-3:
                return False
        return True


def rotation_vector(target, current) -> tuple[float, float, float]:
    """The rotation vector (rad) of ``target * current^-1`` for two unit quaternions (tuples, w first)."""
    w, x, y, z = _qmul1(target, (current[0], -current[1], -current[2], -current[3]))
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return (2.0 * x, 2.0 * y, 2.0 * z)
    k = 2.0 * math.atan2(s, w) / s
    return (k * x, k * y, k * z)


class FrameRefiner:
    """Streaming: the newest frame's angles by damped Gauss-Newton steps (the module docstring)."""

    def __init__(self, robot, setup, cfg: RefineConfig, collision=None, hands=None, frozen=None):
        """``hands``: the :class:`~.hands.HandEdges` of the orientation term (None: no such term);
        ``frozen``: indices of joints left at the network's values (a whole body's legs, which the feet's
        refinement places)."""
        self.cfg = cfg
        self.frozen = None if frozen is None or not len(frozen) else np.asarray(frozen, dtype=int)
        self.collision = collision
        self.robot = robot
        self.setup = setup
        self.fk = SkeletonFK(robot)
        jm = setup.jmap
        self.lo, self.hi = jm.lo, jm.hi
        n = len(robot.joint_names)
        self._diag = np.diag_indices(n)
        ee = setup.ee["r"]
        self.ee_joint = ee.joint.cpu().numpy()
        self.ee_base = ee.base.cpu().numpy()
        self.ee_len = ee.length.cpu().numpy().astype(np.float64)
        self.ee_rows = np.repeat(np.sqrt(limb_weights(setup, cfg)), 3)  # row scale of the limb residual
        self._limb_scale = np.sqrt(cfg.limb) * self.ee_rows
        self._orient_scale = np.sqrt(cfg.stream_orient / 4.0)
        self.hands = hands if cfg.stream_orient > 0 else None
        hand_joints = np.zeros(0, dtype=int)
        if self.hands is not None:
            from retargetkit.kinematics import rotations as rot

            hand_joints = self.hand_joint = np.asarray(self.hands.robot_joint, dtype=int)
            self.mask_hand = self.fk.moves[self.hand_joint]  # (H, K)
            c = rot.from_matrix(self.hands.axes)
            # target = c * (W_h * d) * c^-1 per hand (hands.HandEdges)
            self._hand_q = [(int(k), tuple(d.tolist())) for k, d in zip(self.hands.human, self.hands.human_rest)]
            self._axes_q = (tuple(c.tolist()), tuple(rot.conjugate(c).tolist()))
        self._human = None
        # the fast kinematics where it reproduces the skeleton's (every generated bundle), else the skeleton's own
        points = np.concatenate([self.ee_joint, self.ee_base])
        bodies = BodySkeleton(robot, self.fk, points, hand_joints)
        self.bodies = bodies if bodies.matches(self.fk, robot) else None

    # -- the residuals and their Jacobians -----------------------------------------------
    def residuals(self, q: np.ndarray, limb_h: np.ndarray, hands_h=None, jacobian: bool = True):
        """Weighted residual ``r`` and, with ``jacobian``, the Jacobian ``J`` (``d r / d q = -J``: a step
        ``dq`` leaves ``r - J dq``) of the limb rows and, where there are hand targets (``(w, x, y, z)``
        per hand, :meth:`human_targets`), the orientation rows."""
        if self.bodies is None:
            return self._skeleton_residuals(q, limb_h, hands_h)
        E = len(self.ee_joint)
        use_hands = self.hands is not None and hands_h is not None
        out = self.bodies.poses(q, jacobian)
        p, got = out[0], out[1]
        res = self._limb_scale * ((limb_h - (p[:E] - p[E:]) / self.ee_len[:, None]).reshape(-1))
        if use_hands:
            e = [rotation_vector(t, g) for t, g in zip(hands_h, got)]
            res = np.concatenate([res, self._orient_scale * np.array(e).reshape(-1)])
        if not jacobian:
            return res, None
        Jp, Jr = out[2], out[3]
        Jl = ((Jp[:E] - Jp[E:]) / self.ee_len[:, None, None]).reshape(-1, Jp.shape[-1]) * self._limb_scale[:, None]
        if use_hands:
            Jl = np.concatenate([Jl, self._orient_scale * Jr.reshape(-1, Jr.shape[-1])])
        return res, Jl

    def _skeleton_residuals(self, q: np.ndarray, limb_h: np.ndarray, hands_h) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`residuals` through :class:`SkeletonFK` (any intermediate skeleton)."""
        from retargetkit.kinematics import rotations as rot

        pos, G = self.fk.fk(q)
        w, pj = self.fk.drive_axes(pos, G)
        # limb: d (ee - base) / L; a drive above both moves both, hence the mask difference
        vec = (pos[self.ee_joint] - pos[self.ee_base]) / self.ee_len[:, None]
        de = _cross(w[None], pos[self.ee_joint][:, None] - pj[None])  # (E, K, 3)
        db = _cross(w[None], pos[self.ee_base][:, None] - pj[None])
        me, mb = self.fk.moves[self.ee_joint], self.fk.moves[self.ee_base]
        d = (de * me[..., None] - db * mb[..., None]) / self.ee_len[:, None, None]
        Jl = d.transpose(0, 2, 1).reshape(-1, d.shape[1]) @ self.fk.scatter  # (3E, n)
        s = self._limb_scale
        rows, res = [s[:, None] * Jl], [s * (limb_h - vec).reshape(-1)]
        if self.hands is not None and hands_h is not None:
            R = G[self.hand_joint]
            e = rotation_log(rot.to_matrix(np.asarray(hands_h)) @ np.swapaxes(R, -1, -2))  # (H, 3) still to go
            Jo = (self.mask_hand[:, :, None] * w[None]).transpose(0, 2, 1).reshape(-1, w.shape[0]) @ self.fk.scatter
            rows.append(self._orient_scale * Jo)
            res.append(self._orient_scale * e.reshape(-1))
        return np.concatenate(res), np.concatenate(rows)

    # -- the human side -------------------------------------------------------------------
    def human_targets(self, f: np.ndarray) -> tuple[np.ndarray, list | None]:
        """The limb-relative end effectors ``(3 ee, 3)`` and hand rotations (``(w, x, y, z)`` tuples in the
        robot skeleton's axes; None without an orientation term) of one raw human feature frame ``(C,)``:
        the edge FK of the human domain, as :class:`~.domain.Kinematics` does in torch, in plain floats
        (15 edges: cheaper than numpy's per-call cost)."""
        if self._human is None:
            kin = self.setup.kin["h"]
            ee = self.setup.ee["h"]
            order = [(k, pe, pj, cj) for ks, pes, pjs, cjs in kin.groups for k, pe, pj, cj in zip(ks, pes, pjs, cjs)]
            off = [tuple(v) for v in kin.offsets.cpu().numpy().astype(np.float64).tolist()]
            self._human = (order, off, kin.E, kin.J, ee.joint.cpu().numpy().tolist(), ee.base.cpu().numpy().tolist(),
                           ee.length.cpu().numpy().astype(np.float64))
        order, off, E, J, ej, eb, el = self._human
        qa = np.asarray(f, dtype=np.float64)[: 4 * E].reshape(E, 4)
        qa = (qa / np.maximum(np.sqrt((qa * qa).sum(-1, keepdims=True)), 1e-8)).tolist()
        world: list = [None] * E
        pos: list = [(0.0, 0.0, 0.0)] * J
        for k, pe, pj, cj in order:  # _qmul1 and _rotate1 inlined (about half the time)
            bw, bx, by, bz = qa[k]
            if pe < 0:
                w, x, y, z = bw, bx, by, bz
            else:
                aw, ax, ay, az = world[pe]
                w = aw * bw - ax * bx - ay * by - az * bz
                x = aw * bx + ax * bw + ay * bz - az * by
                y = aw * by - ax * bz + ay * bw + az * bx
                z = aw * bz + ax * by - ay * bx + az * bw
            world[k] = (w, x, y, z)
            vx, vy, vz = off[cj]
            tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
            px, py, pz = pos[pj]
            pos[cj] = (px + vx + w * tx + y * tz - z * ty, py + vy + w * ty + z * tx - x * tz,
                       pz + vz + w * tz + x * ty - y * tx)
        limb = (np.array([pos[j] for j in ej]) - np.array([pos[j] for j in eb])) / el[:, None]
        if self.hands is None:
            return limb, None
        c, ci = self._axes_q
        return limb, [_qmul1(_qmul1(c, _qmul1(world[k], d)), ci) for k, d in self._hand_q]

    # -- one frame ------------------------------------------------------------------------
    def __call__(self, q_net: np.ndarray, human, prev: np.ndarray | None) -> np.ndarray:
        """The refined angles of the newest frame: warm-started from ``prev`` (the robot's last command;
        the network's ``q_net`` at the first frame, which then takes more steps), within the joint ranges.

        ``human``: :meth:`human_targets` of the frame (or only its limb-relative end effectors). The
        Jacobian of the first step is reused by the later ones of the frame (the angles move little
        within one frame); the residuals are measured anew at every step.
        (Bounds: the joint ranges only; a velocity box around ``prev`` tracks worse, docs/gan.md.)"""
        c = self.cfg
        limb_h, hands_h = human if isinstance(human, tuple) else (human, None)
        limb_h = np.asarray(limb_h, dtype=np.float64).reshape(-1, 3)
        q_net = np.asarray(q_net, dtype=np.float64)
        q = np.clip(q_net if prev is None else np.asarray(prev, dtype=np.float64), self.lo, self.hi)
        lo, hi = self.lo, self.hi
        if self.frozen is not None:  # held at the network's values: a box of zero width
            q[self.frozen] = np.clip(q_net[self.frozen], self.lo[self.frozen], self.hi[self.frozen])
            lo, hi = self.lo.copy(), self.hi.copy()
            lo[self.frozen] = hi[self.frozen] = q[self.frozen]
        diag = c.stream_prior + (c.stream_previous if prev is not None else 0.0) + 1e-6
        contacts = None
        if self.collision is not None:  # measured once, at the warm start (the module docstring)
            q_start = q.copy()
            contacts = self.collision.contact_rows(q, self.collision.margin + 0.05)
            if not len(contacts[1]):
                contacts = None
        Rc = d0 = None
        if contacts is not None:
            Rc, d0 = contacts
            d0 = d0 - Rc @ q_start  # the linearised distances: d0 + Rc @ q
        margin = self.collision.margin if self.collision is not None else 0.0
        wc, sp, spv = c.stream_collision, c.stream_prior, (c.stream_previous if prev is not None else 0.0)
        # Gauss-Newton, damped by the prior and previous terms (Levenberg-Marquardt-like: with
        # stream_previous at 0.01 a head target the robot cannot reach made the steps overshoot about
        # the neck's yaw every frame, a 3 rad/s flip-flop; at 0.3 they do not, docs/gan.md)
        A = AtA = None
        for it in range(c.stream_steps if prev is not None else 5 * c.stream_steps):
            if A is None or prev is None:  # later steps of a frame keep its first Jacobian
                r, A = self.residuals(q, limb_h, hands_h)
                AtA = A.T @ A
                AtA[self._diag] += diag
            else:
                r, _ = self.residuals(q, limb_h, hands_h, jacobian=False)
            g0 = A.T @ r + sp * (q_net - q)
            if spv > 0:
                g0 = g0 + spv * (prev - q)
            H, g = AtA, g0
            dq = np.linalg.solve(H, g)
            if Rc is not None:
                # active set: pairs whose linearised distance after the step would fall below the margin
                # get a row asking it back to the margin (weight ``stream_collision``), then re-solve
                d = d0 + Rc @ q
                active = np.zeros(len(d), dtype=bool)
                for _ in range(3):
                    new = (d + Rc @ dq < margin) & ~active
                    if not new.any():
                        break
                    active |= new
                    Ra = Rc[active]
                    H = AtA + wc * Ra.T @ Ra
                    g = g0 + wc * Ra.T @ (margin - d[active])
                    dq = np.linalg.solve(H, g)
            q = q + bounded_step(H, g, dq, lo - q, hi - q)
        return q


def bounded_step(H: np.ndarray, g: np.ndarray, dq: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 passes: int = 4) -> np.ndarray:
    """The minimiser of ``dq^T H dq / 2 - g^T dq`` within ``lo <= dq <= hi``, approximately: joints whose
    unconstrained step leaves the box are fixed at the bound and the others re-solved (a few passes)."""
    free = np.ones(len(dq), dtype=bool)
    step = dq.copy()
    for _ in range(passes):
        out = free & ((step < lo) | (step > hi))
        if not out.any():
            break
        free &= ~out
        step = np.clip(step, lo, hi)
        if free.any():
            fixed = ~free
            rhs = g[free] - H[np.ix_(free, fixed)] @ step[fixed]
            step[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
    return np.clip(step, lo, hi)
