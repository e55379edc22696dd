"""The robot model in MuJoCo: joint addresses, a floating base's free joint, the floor, trajectory
sampling, self-collisions, the human overlay and the base's ground track."""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass

import mujoco
import numpy as np

from retargetkit.errors import RetargetkitError
from retargetkit.kinematics import rotations as rot
from retargetkit.retargeting.targets import HANDS, SEGMENTS
from retargetkit.trajectory import JointTrajectory

log = logging.getLogger(__name__)
#: why a human cannot be drawn beside the robot (a skeleton without the roles, a degenerate clip)
_NOT_DRAWABLE = (RetargetkitError, ValueError, KeyError, LookupError, IndexError)


def _not_drawn(what: str, e: BaseException) -> None:
    log.warning("mujoco sink: %s not drawn: %s", what, e)

# Opaque on purpose: transparent geoms about double the software (llvmpipe) render time.
#: scaled human targets drawn over the robot (RGBA); they show where the robot is not
TARGET_RGBA = np.array([1.0, 0.55, 0.0, 1.0], dtype=np.float32)
#: the whole (scaled) human skeleton drawn beside the robot
HUMAN_RGBA = np.array([0.1, 0.75, 1.0, 1.0], dtype=np.float32)
#: a floating base's path on the floor, from the clip's start to the frame shown
TRAIL_RGBA = np.array([0.85, 0.15, 0.15, 1.0], dtype=np.float32)
#: the checker floor added to a floating-base model that has none (two greys, 0.5 m squares)
FLOOR_RGB = ((0.82, 0.82, 0.82), (0.62, 0.62, 0.62))
FLOOR_SQUARE_M = 0.5
#: the armature (kg, kg m^2) given to a driven base's six DOFs in physics: the joints' reactions
#: do not move it, so it is where the trajectory puts it (see :meth:`RobotModel.driven_base_model`)
BASE_ARMATURE = 1e6


def world_planes(m) -> list[int]:
    """Plane geoms of the world body (the floor)."""
    plane = int(mujoco.mjtGeom.mjGEOM_PLANE)
    return [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) == 0 and int(m.geom_type[g]) == plane]


def _load(model_path, floor: bool):
    """The compiled model; with ``floor``, a checker floor plane at z = 0 is added when the world has
    no plane (visual only: it touches nothing), and a light when the model has none."""
    try:
        m = mujoco.MjModel.from_xml_path(str(model_path))
        if not floor or world_planes(m):
            return m, False
        spec = mujoco.MjSpec.from_file(str(model_path))
        spec.add_texture(name="retargetkit_floor", type=mujoco.mjtTexture.mjTEXTURE_2D,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=list(FLOOR_RGB[0]),
                         rgb2=list(FLOOR_RGB[1]), width=256, height=256)
        mat = spec.add_material(name="retargetkit_floor", texrepeat=[0.5 / FLOOR_SQUARE_M] * 2, texuniform=True)
        mat.textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = "retargetkit_floor"
        spec.worldbody.add_geom(name="retargetkit_floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05],
                                material="retargetkit_floor", contype=0, conaffinity=0)
        if m.nlight == 0:  # the headlight alone leaves the floor dark
            spec.worldbody.add_light(name="retargetkit_light", pos=[0.0, 0.0, 4.0], dir=[0.3, 0.2, -1.0],
                                     diffuse=[0.6, 0.6, 0.6], castshadow=False,
                                     type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
        return spec.compile(), True
    except Exception as e:
        raise RetargetkitError(f"{model_path}: cannot load MJCF model: {str(e).splitlines()[0]}") from None


class RobotModel:
    """A private copy of the bundle's MJCF model with name -> address maps.

    ``floor``: add a checker floor plane at z = 0 when the model's world has no plane (the sink
    asks for it for floating-base robots, whose soles stand on z = 0). :meth:`for_robot` builds
    it for a bundle (its base body, its free joint).
    """

    def __init__(self, model_path, floor: bool = False):
        self.model, self.floor_added = _load(model_path, floor)
        m = self.model
        self.joint_qpos: dict[str, int] = {}
        self.joint_dof: dict[str, int] = {}
        for j in range(m.njnt):
            # int(): mujoco 4's enums do not compare equal to numpy ints inside ``in``
            if int(m.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
                self.joint_qpos[name] = int(m.jnt_qposadr[j])
                self.joint_dof[name] = int(m.jnt_dofadr[j])
        # position servos: joint-transmission actuators with an affine bias -kp * q
        self.servo_joint: dict[int, str] = {}
        jid_name = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n): n for n in self.joint_qpos}
        for a in range(m.nu):
            if int(m.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
                continue
            jid = int(m.actuator_trnid[a, 0])
            affine = int(m.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_AFFINE)
            if jid in jid_name and affine and m.actuator_biasprm[a, 1] < 0:
                self.servo_joint[a] = jid_name[jid]
        self.body_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}" for b in range(m.nbody)]
        cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "front")
        self.front_camera = cam if cam >= 0 else None
        self.robot_body = np.ones(m.nbody, dtype=bool)
        self.robot_body[0] = False
        #: a floating base's free joint: its qpos (7: position, quaternion w x y z) and dof (6) addresses
        self.root_qpos: int | None = None
        self.root_dof: int | None = None
        self.root_body: int | None = None
        self._driven = None

    @classmethod
    def for_robot(cls, robot) -> "RobotModel":
        """The model of bundle ``robot``: its base body's subtree is the robot; a floating base gets its
        free joint (and a floor, when the model has none)."""
        floating = bool(getattr(robot, "floating_base", False))
        rm = cls(robot.model_path, floor=floating)
        rm.set_base_body(getattr(robot, "base_body", None))
        if floating:
            rm.set_root(robot.base_body)
        return rm

    @property
    def floating(self) -> bool:
        return self.root_qpos is not None

    def set_root(self, base_body: str) -> None:
        """The free joint of ``base_body`` is the floating base's (its pose: ``JointTrajectory.root_*``)."""
        m = self.model
        if base_body not in self.body_names:
            raise RetargetkitError(f"the MuJoCo model has no body {base_body!r} (the robot's floating base)")
        b = self.body_names.index(base_body)
        free = [j for j in range(m.njnt) if int(m.jnt_bodyid[j]) == b and int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)]
        if not free:
            raise RetargetkitError(f"the robot has a floating base but its body {base_body!r} has no free joint")
        self.root_qpos, self.root_dof, self.root_body = int(m.jnt_qposadr[free[0]]), int(m.jnt_dofadr[free[0]]), b

    @property
    def reference_root(self) -> np.ndarray | None:
        """The free joint's reference pose (MuJoCo ``qpos0``): 7 values, or None for a fixed base."""
        return None if self.root_qpos is None else self.model.qpos0[self.root_qpos:self.root_qpos + 7].copy()

    def pose(self, data, qpos_adr: np.ndarray, q: np.ndarray, root: np.ndarray | None = None) -> None:
        """``data.qpos``: the reference, joints ``q`` at ``qpos_adr`` and a floating base's ``root``
        (position and quaternion, 7 values; None: the reference pose)."""
        data.qpos[:] = self.model.qpos0
        data.qpos[qpos_adr] = q
        if root is not None and self.root_qpos is not None:
            data.qpos[self.root_qpos:self.root_qpos + 7] = root

    def heading(self, root: np.ndarray | None) -> float:
        """The robot's heading (rad about z) at base pose ``root``: 0 where it faces +x, as at the reference
        pose (a bundle's rest pose faces +x); 0 for a fixed base."""
        if root is None or self.root_qpos is None:
            return 0.0
        turn = rot.multiply(rot.normalize(root[3:7]), rot.conjugate(rot.normalize(self.reference_root[3:7])))
        x = rot.rotate(turn, np.array([1.0, 0.0, 0.0]))
        return float(np.arctan2(x[1], x[0]))

    def cover_floor(self, points_xy: np.ndarray, margin: float = 3.0) -> None:
        """Make every finite floor plane reach ``margin`` metres beyond ``points_xy`` (a base's path), so a
        walking robot never leaves it (planes are infinite for collisions; their size is drawn only)."""
        m = self.model
        pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        if not len(pts):
            return
        for g in world_planes(m):
            if m.geom_size[g, 0] <= 0 or m.geom_size[g, 1] <= 0:  # infinite already
                continue
            reach = np.abs(pts - m.geom_pos[g, :2]).max(axis=0) + margin
            m.geom_size[g, :2] = np.maximum(m.geom_size[g, :2], reach)

    def driven_base_model(self):
        """The model the physics simulates: for a floating base a copy whose free joint is driven, not free.

        Its six DOFs get :data:`BASE_ARMATURE`: the joints' reactions and gravity hardly accelerate
        it, so that, with its pose and velocity set from the trajectory before each step (and its
        acceleration applied as a force), the base moves exactly as the trajectory says while the
        joints feel gravity and the base's motion as on a carried robot. The world's geoms (the
        floor) touch nothing: the feet would only push against a base that is not theirs to carry.
        A fixed base's model is the model itself.
        """
        if self.root_qpos is None:
            return self.model
        if self._driven is None:
            m = copy.deepcopy(self.model)
            m.dof_armature[self.root_dof:self.root_dof + 6] = BASE_ARMATURE
            world = m.geom_bodyid == 0
            m.geom_contype[world] = 0
            m.geom_conaffinity[world] = 0
            self._driven = m
        return self._driven

    def set_base_body(self, base_body: str | None) -> None:
        """Count only bodies in the subtree of ``base_body`` as the robot (default: every body but the world)."""
        m = self.model
        if not base_body or base_body == "world" or base_body not in self.body_names:
            return
        base = self.body_names.index(base_body)
        mask = np.zeros(m.nbody, dtype=bool)
        for b in range(1, m.nbody):  # parents come before children
            mask[b] = b == base or bool(mask[m.body_parentid[b]])
        self.robot_body = mask

    def addresses(self, joint_names) -> np.ndarray:
        """qpos addresses of ``joint_names``; unknown names raise with the model's joints."""
        missing = [n for n in joint_names if n not in self.joint_qpos]
        if missing:
            raise RetargetkitError(
                f"trajectory joints not in the MuJoCo model: {', '.join(missing)} (model joints: {', '.join(self.joint_qpos)})"
            )
        return np.array([self.joint_qpos[n] for n in joint_names], dtype=int)


def interpolate(traj: JointTrajectory, times: np.ndarray) -> np.ndarray:
    """Joint values ``(len(times), n)`` at ``times`` (linear, clamped to the ends)."""
    if traj.n_frames == 1:
        return np.repeat(traj.q, len(times), axis=0)
    out = np.empty((len(times), traj.q.shape[1]))
    for k in range(traj.q.shape[1]):
        out[:, k] = np.interp(times, traj.times, traj.q[:, k])
    return out


def interpolate_pose(times_in: np.ndarray, pos: np.ndarray, quat: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Poses ``(len(times), 7)`` (position, unit quaternion w x y z) at ``times`` from poses at
    ``times_in``: positions linear, quaternions along the shortest arc (slerp), clamped to the ends."""
    times = np.asarray(times, dtype=np.float64)
    quat = rot.make_continuous(rot.normalize(quat))
    if len(times_in) == 1:
        return np.repeat(np.concatenate([pos, quat], axis=1), len(times), axis=0)
    out = np.empty((len(times), 7))
    for k in range(3):
        out[:, k] = np.interp(times, times_in, pos[:, k])
    tc = np.clip(times, times_in[0], times_in[-1])
    i = np.clip(np.searchsorted(times_in, tc, side="right") - 1, 0, len(times_in) - 2)
    span = np.maximum(times_in[i + 1] - times_in[i], 1e-12)
    out[:, 3:] = rot.slerp(quat[i], quat[i + 1], np.clip((tc - times_in[i]) / span, 0.0, 1.0))
    return out


def root_poses(traj: JointTrajectory, times: np.ndarray) -> np.ndarray | None:
    """A floating base's poses ``(len(times), 7)`` at ``times`` (:func:`interpolate_pose`), or None
    when the trajectory has no root."""
    if not traj.has_root:
        return None
    return interpolate_pose(traj.times, traj.root_pos, traj.root_quat, times)


@dataclass
class CollisionReport:
    frames: int
    total_frames: int
    pairs: dict[str, int]


def self_collisions(rm: RobotModel, data, qpos_adr: np.ndarray, q: np.ndarray,
                    roots: np.ndarray | None = None) -> CollisionReport:
    """Frames of ``q`` with a contact between two robot bodies (world, floor and other non-robot bodies excluded);
    ``roots``: a floating base's pose per frame (``(T, 7)``, :func:`root_poses`)."""
    m = rm.model
    frames = 0
    pairs: dict[str, int] = {}
    for i, row in enumerate(q):
        rm.pose(data, qpos_adr, row, None if roots is None else roots[i])
        mujoco.mj_fwdPosition(m, data)
        touching: set[str] = set()
        for i in range(data.ncon):
            c = data.contact[i]
            if c.dist > 0:
                continue
            b1, b2 = int(m.geom_bodyid[c.geom[0]]), int(m.geom_bodyid[c.geom[1]])
            if b1 == b2 or not (rm.robot_body[b1] and rm.robot_body[b2]):
                continue
            touching.add(" / ".join(sorted((rm.body_names[b1], rm.body_names[b2]))))
        for key in touching:  # frames per body pair
            pairs[key] = pairs.get(key, 0) + 1
        frames += bool(touching)
    return CollisionReport(frames, len(q), pairs)


# -- human overlay --------------------------------------------------------------------------------

def target_bones(frames: tuple[str, ...]) -> list[tuple[int, int]]:
    """(parent, child) index pairs of the target frames (torso-elbow-wrist-hand chains)."""
    parent = {f: p[0] for f, p in SEGMENTS.items()}
    parent.update({f: p[0] for f, p in HANDS.items()})
    index = {f: i for i, f in enumerate(frames)}
    return [(index[parent[f]], index[f]) for f in frames if f in parent and parent[f] in index]


class HumanOverlay:
    """Capsules and spheres for the scaled human, per frame index.

    ``targets``: ``(T, K, 3)`` robot-world target positions drawn over the robot;
    ``skeleton``: ``(T, J, 3)`` whole human skeleton (already scaled and placed),
    drawn beside it; ``skeleton_joints``: the human joint each of its points is (default: all, in
    order). Either may be None.
    """

    def __init__(self, fps: float, targets=None, target_bones=(), skeleton=None, skeleton_bones=(), radius=0.012,
                 skeleton_joints=None):
        self.fps = fps
        self.skeleton_joints = (None if skeleton is None else np.arange(skeleton.shape[1])) \
            if skeleton_joints is None else np.asarray(skeleton_joints)
        self.targets = targets
        self.target_bones = list(target_bones)
        self.skeleton = skeleton
        self.skeleton_bones = list(skeleton_bones)
        self.radius = radius

    @property
    def n_geoms(self) -> int:
        n = 0
        if self.targets is not None:
            n += len(self.target_bones) + self.targets.shape[1]
        if self.skeleton is not None:
            n += len(self.skeleton_bones) + self.skeleton.shape[1]
        return n

    def frame_at(self, t: float, n: int) -> int:
        return int(np.clip(round(t * self.fps), 0, n - 1))

    def add_to(self, scene, t: float) -> None:
        """Append this time's geoms to ``scene`` (after ``update_scene``)."""
        if self.targets is not None:
            p = self.targets[self.frame_at(t, len(self.targets))]
            self._draw(scene, p, self.target_bones, TARGET_RGBA, self.radius * 1.3)
        if self.skeleton is not None:
            p = self.skeleton[self.frame_at(t, len(self.skeleton))]
            self._draw(scene, p, self.skeleton_bones, HUMAN_RGBA, self.radius)

    @staticmethod
    def _draw(scene, points: np.ndarray, bones, rgba, radius: float) -> None:
        eye = np.eye(3).ravel()
        for a, b in bones:
            if scene.ngeom >= scene.maxgeom:
                return
            g = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), eye, rgba)
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, points[a], points[b])
            scene.ngeom += 1
        size = np.array([radius * 1.6, 0.0, 0.0])
        for pt in points:
            if scene.ngeom >= scene.maxgeom:
                return
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, size, pt, eye, rgba)
            scene.ngeom += 1


def _body_joints(skeleton) -> np.ndarray:
    """Joint indices of the human body: every joint but the pelvis's ancestors (a rig's reference root
    at the floor's origin, say, which would be drawn as a bone from the origin to the hips)."""
    keep = np.ones(len(skeleton.parents), dtype=bool)
    if skeleton.has_role("pelvis"):
        j = skeleton.parents[skeleton.role_index("pelvis")]
        while j >= 0:
            keep[j] = False
            j = skeleton.parents[j]
    return np.flatnonzero(keep)


def _skeleton_and_bones(skeleton, points: np.ndarray) -> dict:
    """The overlay's skeleton arguments: ``points (T, J, 3)`` of the body joints only
    (:func:`_body_joints`), their bones and their joint indices in ``skeleton``."""
    keep = _body_joints(skeleton)
    index = {int(j): i for i, j in enumerate(keep)}
    bones = [(index[p], index[j]) for j, p in enumerate(skeleton.parents) if p >= 0 and p in index and j in index]
    return {"skeleton": points[:, keep], "skeleton_bones": bones, "skeleton_joints": keep}


def lateral(heading: float, distance: float) -> np.ndarray:
    """``distance`` metres to the right of a robot facing ``heading`` (rad about z; 0: +x, right = -y)."""
    return distance * np.array([np.sin(heading), -np.cos(heading), 0.0])


def build_overlay(result, lateral_offset: float | None = None, heading: float = 0.0) -> HumanOverlay | None:
    """The scaled human of ``result``: its targets over the robot and its skeleton beside it.

    Fixed base: the beside-skeleton is the human (``TargetBuilder.human_world``: pelvis-relative,
    heading removed) scaled by the targets' mean segment scale, its pelvis at the robot's waist
    moved sideways by ``lateral_offset`` (default: 0.8 x the robot's height) to the robot's right.

    Floating base (a trajectory with a root): the human walks its own path, placed as the
    whole-body targets place the robot's root (one leg scale ``s``, the clip's ground at z = 0, its
    hips at the root target's start) and moved by ``lateral_offset`` to the right of the robot's
    heading at the first frame (``heading``): both walk side by side, the human's pelvis
    ``lateral_offset`` from where the robot's should be. The targets drawn over the robot are
    the whole-body targets' upper body (robot world). Without whole-body targets the human is
    carried by the trajectory's root instead, and no targets are drawn.
    """
    if result.trajectory is not None and result.trajectory.has_root:
        return _floating_overlay(result, lateral_offset, heading)
    from retargetkit.retargeting.targets import TargetBuilder

    human = result.human
    robot = result.robot
    targets = result.targets
    builder = None
    if human is None:
        return None
    if targets is None or not hasattr(targets, "positions"):
        try:
            builder = TargetBuilder(robot, human.skeleton)
            targets = builder.build(human)
        except _NOT_DRAWABLE as e:
            _not_drawn("the targets", e)
            targets = None
    skeleton = None
    try:
        builder = builder or TargetBuilder(robot, human.skeleton)
        world = builder.human_world(human)
        scales = (targets.scales if targets is not None else builder.scales) or {"all": 1.0}
        s = float(np.mean(list(scales.values())))
        waist = targets.position("waist")[0] if targets is not None and "waist" in targets.frames else np.array(
            builder.rest["waist"])
        offset = lateral(0.0, lateral_offset if lateral_offset is not None else 0.8 * robot.height)
        skeleton = _skeleton_and_bones(human.skeleton, waist + offset + s * world)
    except _NOT_DRAWABLE as e:
        _not_drawn("the human", e)
        skeleton = None
    if targets is None and skeleton is None:
        return None
    tpos = None if targets is None else np.asarray(targets.positions)
    tb = [] if targets is None else target_bones(tuple(targets.frames))
    return HumanOverlay(human.fps, tpos, tb, **(skeleton or {}))


def _floating_overlay(result, lateral_offset: float | None, heading: float) -> HumanOverlay | None:
    from retargetkit.retargeting.targets import TargetBuilder

    human, robot, traj = result.human, result.robot, result.trajectory
    if human is None:
        return None
    side = lateral(heading, lateral_offset if lateral_offset is not None else 0.8 * robot.height)
    try:
        builder = TargetBuilder(robot, human.skeleton)
    except _NOT_DRAWABLE as e:
        _not_drawn("the human", e)
        return None
    wb = getattr(result.targets, "whole_body", None)
    if wb is None:
        try:
            from retargetkit.retargeting.whole_body import WholeBodyTargetBuilder

            wb = WholeBodyTargetBuilder(robot, human.skeleton, builder).build(human)
        except _NOT_DRAWABLE as e:
            log.info("mujoco sink: no whole-body targets (%s): the human is carried by the root", e)
            wb = None
    sk = human.skeleton
    if wb is not None:
        # the human's own path, placed as the whole-body targets place the root (whole_body._assemble)
        pos = human.positions() @ builder.axes.T * builder.to_m
        hips = 0.5 * (pos[:, sk.role_index("left_upper_leg")] + pos[:, sk.role_index("right_upper_leg")])
        origin = np.array([hips[0, 0], hips[0, 1], float(wb.contacts.ground)])
        start = np.array([wb.root_position[0, 0], wb.root_position[0, 1], 0.0])
        skeleton = _skeleton_and_bones(sk, start + side + float(wb.scale) * (pos - origin))
        up = wb.upper
        return HumanOverlay(human.fps, np.asarray(up.positions), target_bones(tuple(up.frames)), **skeleton)
    try:  # carried by the trajectory's root: the pelvis-relative human, turned by the base's heading
        world = builder.human_world(human)
        s = float(np.mean(list(builder.scales.values()) or [1.0]))
        times = np.arange(human.n_frames) / human.fps
        roots = root_poses(traj, times + float(traj.times[0]))
        turn = rot.multiply(rot.normalize(roots[:, 3:]), rot.conjugate(rot.normalize(traj.root_quat[0])))
        x = rot.rotate(turn, np.array([1.0, 0.0, 0.0]))
        yaw = np.arctan2(x[:, 1], x[:, 0]) + heading
        c, sn = np.cos(yaw), np.sin(yaw)
        R = np.zeros((len(yaw), 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -sn, sn, c, 1.0
        placed = roots[:, None, :3] + side + s * np.einsum("tij,tkj->tki", R, world)
        return HumanOverlay(human.fps, None, (), **_skeleton_and_bones(sk, placed))
    except _NOT_DRAWABLE as e:
        _not_drawn("the human", e)
        return None


class GroundTrack:
    """A floating base's path on the floor (a line from the clip's start to the frame shown, and a disc
    where it started).

    ``times (N,)``, ``points (N, 3)``: the base's positions, drawn at ``z`` (just above the floor);
    ``width``: the line's, in pixels (a line costs next to nothing to render: capsules, shadowed,
    doubled the software renderer's time per frame).
    """

    def __init__(self, times: np.ndarray, points: np.ndarray, z: float = 0.003, width: float = 3.0,
                 radius: float = 0.012, max_segments: int = 300):
        times = np.asarray(times, dtype=np.float64)
        points = np.asarray(points, dtype=np.float64)
        if len(times) > max_segments + 1:
            pick = np.linspace(0, len(times) - 1, max_segments + 1).round().astype(int)
            times, points = times[pick], points[pick]
        self.times = times
        self.points = np.column_stack([points[:, 0], points[:, 1], np.full(len(points), z)])
        self.width, self.radius = width, radius

    @property
    def n_geoms(self) -> int:
        return len(self.points) + 1

    def add_to(self, scene, t: float) -> None:
        """The path up to time ``t`` (after ``update_scene``)."""
        n = int(np.searchsorted(self.times, t, side="right"))
        pts = self.points[:max(n, 1)]
        eye = np.eye(3).ravel()
        for a, b in zip(pts[:-1], pts[1:]):
            if scene.ngeom >= scene.maxgeom:
                return
            if np.linalg.norm(b - a) < 1e-6:
                continue
            g = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), eye, TRAIL_RGBA)
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, self.width, a, b)
            scene.ngeom += 1
        if scene.ngeom < scene.maxgeom:  # where it started
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_CYLINDER,
                                np.array([4 * self.radius, 4 * self.radius, 0.001]), self.points[0], eye, TRAIL_RGBA)
            scene.ngeom += 1
