"""The robot model in MuJoCo: joint addresses, trajectory sampling, self-collisions, human overlay."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from retargetkit.errors import RetargetkitError
from retargetkit.retargeting.targets import HANDS, SEGMENTS
from retargetkit.trajectory import JointTrajectory

# Opaque on purpose: transparent geoms about double the software (llvmpipe) render time.
#: scaled human targets drawn over the robot (RGBA); they show where the robot is not
TARGET_RGBA = np.array([1.0, 0.55, 0.0, 1.0], dtype=np.float32)
#: the whole (scaled) human skeleton drawn beside the robot
HUMAN_RGBA = np.array([0.1, 0.75, 1.0, 1.0], dtype=np.float32)


class RobotModel:
    """A private copy of the bundle's MJCF model with name -> address maps."""

    def __init__(self, model_path):
        try:
            self.model = mujoco.MjModel.from_xml_path(str(model_path))
        except Exception as e:
            raise RetargetkitError(f"{model_path}: cannot load MJCF model: {str(e).splitlines()[0]}") from None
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


@dataclass
class CollisionReport:
    frames: int
    total_frames: int
    pairs: dict[str, int]


def self_collisions(rm: RobotModel, data, qpos_adr: np.ndarray, q: np.ndarray) -> CollisionReport:
    """Frames of ``q`` with a contact between two robot bodies (world, floor and other non-robot bodies excluded)."""
    m = rm.model
    frames = 0
    pairs: dict[str, int] = {}
    for row in q:
        data.qpos[:] = m.qpos0
        data.qpos[qpos_adr] = row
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
    drawn beside it. Either may be None.
    """

    def __init__(self, fps: float, targets=None, target_bones=(), skeleton=None, skeleton_bones=(), radius=0.012):
        self.fps = fps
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


def build_overlay(result, lateral_offset: float | None = None) -> HumanOverlay | None:
    """The scaled human of ``result``: its targets over the robot and its skeleton beside it.

    The beside-skeleton is the human (``TargetBuilder.human_world``) scaled by
    the targets' mean segment scale, its pelvis at the robot's waist moved
    sideways by ``lateral_offset`` (default: 0.8 x the robot's height).
    """
    from retargetkit.retargeting.targets import TargetBuilder

    human = result.human
    robot = result.robot
    targets = result.targets
    builder = None
    if targets is None or not hasattr(targets, "positions"):
        try:
            builder = TargetBuilder(robot, human.skeleton)
            targets = builder.build(human)
        except Exception:
            targets = None
    skeleton = None
    bones: list[tuple[int, int]] = []
    try:
        builder = builder or TargetBuilder(robot, human.skeleton)
        world = builder.human_world(human)
        scales = (targets.scales if targets is not None else builder.scales) or {"all": 1.0}
        s = float(np.mean(list(scales.values())))
        waist = targets.position("waist")[0] if targets is not None and "waist" in targets.frames else np.array(
            builder.rest["waist"])
        offset = np.array([0.0, -(lateral_offset if lateral_offset is not None else 0.8 * robot.height), 0.0])
        skeleton = waist + offset + s * world
        bones = [(p, j) for j, p in enumerate(human.skeleton.parents) if p >= 0]
    except Exception:
        skeleton = None
    if targets is None and skeleton is None:
        return None
    tpos = None if targets is None else np.asarray(targets.positions)
    tb = [] if targets is None else target_bones(tuple(targets.frames))
    return HumanOverlay(human.fps, tpos, tb, skeleton, bones)
