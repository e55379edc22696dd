"""Robot bundles: a robot model plus the paper's intermediate BVH skeleton.

A bundle is a folder with a ``robot.yaml``::

    name: torobo
    model: torobo.xml                 # MJCF, relative to robot.yaml
    height: 1.32                      # m, base to the top of the head
    base_body: base_link
    velocity_limits: {default: 3.0, torso/joint_1: 1.5}   # rad/s
    home: {left_arm/joint_2: -0.2}    # rad, joints not named are 0
    frames:                           # named robot frames: body + offset (m)
      head: {body: head/link_3, pos: [0.1, 0, 0]}
    end_effectors: {head: head, left_hand: left_hand, right_hand: right_hand}
    intermediate_skeleton:
      units: cm
      axes_from_robot: [[0, 1, 0], [0, 0, 1], [1, 0, 0]]  # BVH = M @ robot
      tpose: {left_arm/joint_2: -1.5708}                  # q at the T-pose
      joints:
        - {name: Root, offset: [0, 0, 0]}
        - {name: WaistYaw, parent: Root, offset: [0, 42.5, 0],
           robot_joint: torso/joint_1, axis: [0, 1, 0], sign: 1}
        - {name: HeadEnd, parent: HeadPitch, offset: [0, 0, 10], end_effector: head}
      roles: {pelvis: Root, chest: Chest}

Each actuated skeleton joint drives one robot joint:
``q = tpose[robot_joint] + sign * theta`` where ``theta`` is the joint's
rotation about ``axis`` (in the skeleton's rest frame). Joints without a
``robot_joint`` are fixed.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.config import Checker, load_yaml
from retargetkit.errors import RobotBundleError
from retargetkit.kinematics.skeleton import BODY_ROLES, END_EFFECTOR_ROLES, Skeleton

if TYPE_CHECKING:
    from retargetkit.kinematics.motion import Motion
    from retargetkit.trajectory import JointTrajectory

ROBOT_KEYS = (
    "name", "description", "license", "model", "height", "base_body", "velocity_limits",
    "acceleration_limits", "home", "frames", "end_effectors", "intermediate_skeleton", "plugins",
)
#: the named robot frames the core knows (IK targets, metrics, viewers); others are refused
FRAME_NAMES = (
    "waist", "torso", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hand", "right_hand",
)


@dataclass(frozen=True)
class RobotFrame:
    """A point fixed to a robot body (offset in the body frame, metres)."""

    name: str
    body: str
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class IntermediateSkeleton:
    """The paper's intermediate BVH skeleton of a robot and its joint mapping.

    Attributes:
        skeleton: BVH skeleton (rest pose = the robot at ``tpose``).
        robot_joint: per skeleton joint, the robot joint it drives, or None.
        axis: per skeleton joint, unit rotation axis in the rest frame (zeros if fixed).
        sign: per skeleton joint, +1 or -1.
        tpose: robot joint values at the rest pose.
        axes_from_robot: 3x3 rotation mapping robot world coordinates to BVH ones.
    """

    skeleton: Skeleton
    robot_joint: tuple[str | None, ...]
    axis: np.ndarray
    sign: np.ndarray
    tpose: Mapping[str, float]
    axes_from_robot: np.ndarray

    @property
    def actuated(self) -> list[int]:
        """Indices of skeleton joints that drive a robot joint."""
        return [i for i, r in enumerate(self.robot_joint) if r is not None]

    def rotations_from_q(self, q: Mapping[str, float] | np.ndarray, joint_names: list[str] | None = None) -> np.ndarray:
        """Local skeleton rotations ``(..., J, 4)`` for robot joint values.

        ``q`` is a mapping name -> value or an array ``(..., n)`` ordered as
        ``joint_names``.
        """
        if isinstance(q, Mapping):
            get = lambda name: np.asarray(q.get(name, 0.0), dtype=np.float64)
            shape = np.shape(next(iter(q.values()))) if q else ()
        else:
            arr = np.asarray(q, dtype=np.float64)
            index = {n: i for i, n in enumerate(joint_names or [])}
            get = lambda name: arr[..., index[name]]
            shape = arr.shape[:-1]
        out = rot.identity(shape + (self.skeleton.n_joints,))
        for j, name in enumerate(self.robot_joint):
            if name is None:
                continue
            theta = self.sign[j] * (get(name) - self.tpose.get(name, 0.0))
            out[..., j, :] = rot.from_axis_angle(self.axis[j], theta)
        return out

    def q_from_rotations(self, rotations: np.ndarray, joint_names: list[str]) -> np.ndarray:
        """Robot joint values ``(..., n)`` from skeleton rotations by twist about each axis.

        Where several skeleton joints drive one robot joint the first wins.
        Angles are wrapped to (-pi, pi] around the T-pose value; unwrapping
        over time and clamping to limits is the caller's job.
        """
        rotations = np.asarray(rotations, dtype=np.float64)
        q = np.zeros(rotations.shape[:-2] + (len(joint_names),))
        for j in reversed(self.actuated):
            name = self.robot_joint[j]
            if name not in joint_names:
                continue
            theta = rot.twist_angle(rotations[..., j, :], self.axis[j])
            q[..., joint_names.index(name)] = self.tpose.get(name, 0.0) + self.sign[j] * theta
        return q


@dataclass(frozen=True)
class RobotBundle:
    """A robot: its MJCF model, limits, named frames and intermediate skeleton."""

    name: str
    root: Path
    model_path: Path
    height: float
    base_body: str
    joint_names: tuple[str, ...]
    joint_ranges: np.ndarray
    velocity_limits: np.ndarray
    acceleration_limits: np.ndarray
    home: np.ndarray
    frames: Mapping[str, RobotFrame]
    end_effectors: Mapping[str, str]
    intermediate: IntermediateSkeleton
    description: str = ""
    license: str = ""
    plugins: Mapping[str, Any] = field(default_factory=dict)

    def plugin_section(self, name: str) -> Mapping[str, Any]:
        """robot.yaml's ``plugins.<name>`` (validated by the plugin that registered ``name``), or {}."""
        return self.plugins.get(name, {})

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def joint_index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"robot {self.name!r} has no joint {name!r} (joints: {', '.join(self.joint_names)})") from None

    def q_from_mapping(self, values: Mapping[str, float]) -> np.ndarray:
        """Joint vector from a name -> value mapping (others 0); unknown names raise."""
        q = np.zeros(self.n_joints)
        for k, v in values.items():
            q[self.joint_index(k)] = float(v)
        return q

    def trajectory_q(self, traj: "JointTrajectory") -> np.ndarray:
        """``(T, n)`` joint values of ``traj`` in this robot's joint order (missing joints at home)."""
        if tuple(traj.joint_names) == tuple(self.joint_names):
            return traj.q
        q = np.tile(self.home, (traj.n_frames, 1))
        for i, n in enumerate(traj.joint_names):
            q[:, self.joint_index(n)] = traj.q[:, i]
        return q

    def trajectory_motion(self, traj: "JointTrajectory", fps: float | None = None) -> "Motion":
        """``traj`` as a motion of the intermediate BVH skeleton (root fixed at its offset), at
        ``fps`` (default: the trajectory's, else 30)."""
        from retargetkit.kinematics.motion import Motion

        inter = self.intermediate
        rotations = inter.rotations_from_q(self.trajectory_q(traj), list(self.joint_names))
        root = np.broadcast_to(inter.skeleton.offsets[0], (traj.n_frames, 3))
        fps = fps or traj.fps
        return Motion(inter.skeleton, rotations, root, fps if fps and fps > 0 else 30.0)

    def clamp(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.joint_ranges[:, 0], self.joint_ranges[:, 1])

    @cached_property
    def kinematics(self) -> "RobotKinematics":
        from retargetkit.robots.fk import RobotKinematics

        return RobotKinematics(self)


def _unknown_joint(name: Any, joint_names: list[str]) -> str:
    return f"unknown robot joint {name!r} (joints: {', '.join(joint_names)})"


def _load_model_joints(model_path: Path, error) -> tuple[list[str], np.ndarray, set[str]]:
    import mujoco

    try:
        model = mujoco.MjModel.from_xml_path(str(model_path))
    except Exception as e:  # mujoco raises ValueError with a multi-line message
        raise error(f"cannot load MJCF model: {str(e).splitlines()[0]}", "model") from None
    names, ranges = [], []
    for j in range(model.njnt):
        if int(model.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            continue
        names.append(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j))
        if model.jnt_limited[j]:
            ranges.append(model.jnt_range[j].copy())
        else:
            ranges.append(np.array([-np.pi, np.pi]))
    bodies = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody)}
    return names, np.array(ranges).reshape(-1, 2), bodies


def load_robot_bundle(path: str | os.PathLike) -> RobotBundle:
    """Load and validate ``robot.yaml`` (or a folder holding one)."""
    p = Path(path)
    if p.is_dir():
        p = p / "robot.yaml"
    data = load_yaml(p, RobotBundleError)
    c = Checker(data, str(p), "", RobotBundleError)
    c.mapping()
    c.only(ROBOT_KEYS)
    err = lambda msg, key: RobotBundleError(msg, str(p), key)
    name = c.get("name", types=str)
    model_path = (p.parent / c.get("model", types=str)).resolve()
    if not model_path.is_file():
        raise err(f"model file {model_path} not found", "model")
    joint_names, ranges, bodies = _load_model_joints(model_path, err)
    height = c.number("height", minimum=0.01)
    base_body = c.get("base_body", "world", types=str)
    if base_body not in bodies:
        raise err(f"unknown body {base_body!r} (bodies: {', '.join(sorted(bodies))})", "base_body")

    def per_joint(key: str, default_value: float) -> np.ndarray:
        sub = c.sub(key, {})
        m = sub.mapping()
        out = np.full(len(joint_names), float(m.get("default", default_value)))
        for k, v in m.items():
            if k == "default":
                continue
            if k not in joint_names:
                raise err(_unknown_joint(k, joint_names), f"{key}.{k}")
            out[joint_names.index(k)] = sub.number(k, minimum=1e-6)
        return out

    vel = per_joint("velocity_limits", 3.0)
    acc = per_joint("acceleration_limits", 30.0)
    home_c = c.sub("home", {})
    home = np.zeros(len(joint_names))
    for k in home_c.mapping():
        if k not in joint_names:
            raise err(_unknown_joint(k, joint_names), f"home.{k}")
        v = home_c.number(k)
        i = joint_names.index(k)
        if not ranges[i, 0] <= v <= ranges[i, 1]:
            raise err(f"home value {v} outside the joint range {ranges[i].tolist()}", f"home.{k}")
        home[i] = v

    frames: dict[str, RobotFrame] = {}
    fc = c.sub("frames", {})
    for fname in fc.mapping():
        if fname not in FRAME_NAMES:
            raise err(f"unknown frame name {fname!r} (known: {', '.join(FRAME_NAMES)})", f"frames.{fname}")
        f = fc.sub(fname)
        f.only(("body", "pos"))
        body = f.get("body", types=str)
        if body not in bodies:
            raise err(f"unknown body {body!r} (bodies: {', '.join(sorted(bodies))})", f"frames.{fname}.body")
        frames[fname] = RobotFrame(fname, body, tuple(f.vector("pos", 3, [0.0, 0.0, 0.0])))
    ee: dict[str, str] = {}
    ec = c.sub("end_effectors", {})
    for role in ec.mapping():
        if role not in END_EFFECTOR_ROLES:
            raise err(f"unknown end-effector role (allowed: {', '.join(END_EFFECTOR_ROLES)})", f"end_effectors.{role}")
        target = ec.get(role, types=str)
        if target not in frames:
            raise err(f"unknown frame {target!r} (frames: {', '.join(frames)})", f"end_effectors.{role}")
        ee[role] = target

    inter = _load_intermediate(c.sub("intermediate_skeleton"), joint_names, err)
    plugins = _plugin_sections(c.sub("plugins", {}), str(p), err)
    return RobotBundle(
        name=name, root=p.parent.resolve(), model_path=model_path, height=height, base_body=base_body,
        joint_names=tuple(joint_names), joint_ranges=ranges, velocity_limits=vel, acceleration_limits=acc,
        home=home, frames=frames, end_effectors=ee, intermediate=inter,
        description=c.get("description", "", types=str), license=c.get("license", "", types=str), plugins=plugins,
    )


def _plugin_sections(c: Checker, path: str, err) -> dict[str, Any]:
    """``plugins:``: each section checked by the plugin that registered its name."""
    from retargetkit import registry
    from retargetkit.errors import ConfigError

    known = registry.all_registered("robot_section")
    out: dict[str, Any] = {}
    for name, section in c.mapping().items():
        if name not in known:
            raise err(f"no installed plugin owns section {name!r} (sections: {', '.join(sorted(known)) or 'none'})",
                      f"plugins.{name}")
        try:
            out[name] = known[name].target(section, path)
        except ConfigError as e:
            raise RobotBundleError(e.reason, path, f"plugins.{name}" + (f".{e.key}" if e.key else "")) from None
    return out


def _forward_parent_message(items: list, name: str, parent: Any, known: list[str]) -> str:
    """Why ``parent`` cannot be used yet: a cycle, a later declaration, or unknown."""
    parent_of = {x.get("name"): x.get("parent") for x in items if isinstance(x, dict)}
    if parent not in parent_of:
        return f"unknown parent {parent!r} (joints: {', '.join(known)})"
    chain, cur = [name], parent
    while cur is not None and cur in parent_of:
        if cur in chain:
            return f"cycle in parents: {' -> '.join(chain + [cur])}"
        chain.append(cur)
        cur = parent_of[cur]
    return f"parent {parent!r} must be declared before {name!r}"


def _load_intermediate(c: Checker, joint_names: list[str], err) -> IntermediateSkeleton:
    c.only(("units", "axes_from_robot", "tpose", "joints", "roles"))
    units = c.choice("units", ("cm", "m", "mm"), "cm")
    m = np.asarray(c.get("axes_from_robot", np.eye(3).tolist()), dtype=np.float64)
    if m.shape != (3, 3) or not np.allclose(m @ m.T, np.eye(3), atol=1e-6) or np.linalg.det(m) < 0:
        raise err("expected a 3x3 rotation matrix", f"{c.key}.axes_from_robot")
    tc = c.sub("tpose", {})
    tpose: dict[str, float] = {}
    for k in tc.mapping():
        if k not in joint_names:
            raise err(_unknown_joint(k, joint_names), f"{c.key}.tpose.{k}")
        tpose[k] = tc.number(k)
    jc = c.sub("joints")
    if not isinstance(jc.data, list) or not jc.data:
        raise err("expected a non-empty list of joints", jc.key)
    names: list[str] = []
    parents: list[int] = []
    offsets, axes, signs, robot_joint = [], [], [], []
    ee: dict[str, str] = {}
    declared_parent: dict[str, str | None] = {}
    for i, item in enumerate(jc.data):
        j = jc.child(i, item)
        j.only(("name", "parent", "offset", "robot_joint", "axis", "sign", "end_effector"))
        name = j.get("name", types=str)
        if name in names:
            raise err(f"duplicate joint name {name!r}", f"{j.key}.name")
        parent = j.get("parent", None)
        declared_parent[name] = parent
        if i == 0:
            if parent is not None:
                raise err("the first joint is the root and has no parent", f"{j.key}.parent")
            parents.append(-1)
        else:
            if parent is None:
                raise err("only the first joint may be the root; give a parent", f"{j.key}.parent")
            if parent not in names:
                raise err(_forward_parent_message(jc.data, name, parent, names), f"{j.key}.parent")
            parents.append(names.index(parent))
        names.append(name)
        offsets.append(j.vector("offset", 3))
        rj = j.get("robot_joint", None)
        if rj is not None:
            if rj not in joint_names:
                raise err(_unknown_joint(rj, joint_names), f"{j.key}.robot_joint")
            axis = np.asarray(j.vector("axis", 3), dtype=np.float64)
            if abs(np.linalg.norm(axis) - 1.0) > 1e-4:
                raise err(f"axis must be a unit vector, |axis| = {np.linalg.norm(axis):.6g}", f"{j.key}.axis")
            sign = j.get("sign", 1)
            if sign not in (1, -1):
                raise err(f"sign must be 1 or -1, got {sign!r}", f"{j.key}.sign")
            axes.append(axis / np.linalg.norm(axis))
            signs.append(float(sign))
        else:
            if "axis" in j.mapping() or "sign" in j.mapping():
                raise err("axis/sign need a robot_joint (this joint is fixed)", j.key)
            axes.append(np.zeros(3))
            signs.append(1.0)
        robot_joint.append(rj)
        e = j.get("end_effector", None)
        if e is not None:
            if e not in END_EFFECTOR_ROLES:
                raise err(f"unknown end-effector role {e!r} (allowed: {', '.join(END_EFFECTOR_ROLES)})", f"{j.key}.end_effector")
            ee[e] = name
    if robot_joint[0] is not None:
        raise err("the root joint is fixed and cannot drive a robot joint", f"{jc.key}[0].robot_joint")
    rc = c.sub("roles", {})
    roles: dict[str, str] = {}
    for role in rc.mapping():
        if role not in BODY_ROLES:
            raise err(f"unknown role (allowed: {', '.join(BODY_ROLES)})", f"{c.key}.roles.{role}")
        target = rc.get(role, types=str)
        if target not in names:
            raise err(f"unknown skeleton joint {target!r}", f"{c.key}.roles.{role}")
        roles[role] = target
    skeleton = Skeleton(tuple(names), tuple(parents), np.array(offsets), units, roles, ee, profile="robot")
    return IntermediateSkeleton(
        skeleton, tuple(robot_joint), np.array(axes), np.array(signs), tpose, m,
    )


_bundle_cache: dict[str, RobotBundle] = {}


def is_bundle_path(name: str) -> bool:
    """True where a pipeline's ``robot:`` names a bundle folder or ``robot.yaml`` rather than an installed name."""
    return "/" in name or os.sep in name or name.endswith((".yaml", ".yml")) or Path(name).is_dir()


def find_bundle_yaml(path: str | os.PathLike) -> Path | None:
    """The ``robot.yaml`` at ``path``: the file itself, a bundle folder, or a package folder
    holding one bundle folder (``pyproject.toml`` + ``retargetkit_robot_NAME/``); else None."""
    p = Path(path)
    if p.is_file():
        return p
    if (p / "robot.yaml").is_file():
        return p / "robot.yaml"
    inner = sorted(p.glob("*/robot.yaml")) if p.is_dir() else []
    return inner[0] if len(inner) == 1 else None


def get_robot(name: str) -> RobotBundle:
    """The installed robot bundle ``name``, or the bundle at a path (a folder or its ``robot.yaml``,
    to try a bundle before it is packaged); loaded once. Unknown names list the installed ones."""
    from retargetkit import registry

    key = str(Path(name).resolve()) if is_bundle_path(name) else name
    if key not in _bundle_cache:
        if is_bundle_path(name):
            p = find_bundle_yaml(name)
            if p is None:
                raise RobotBundleError(f"no robot bundle at {name} (expected a folder with robot.yaml, or the robot.yaml)")
            _bundle_cache[key] = load_robot_bundle(p)
        else:
            reg = registry.lookup("robot", name)
            target = reg.target
            _bundle_cache[key] = target if isinstance(target, RobotBundle) else load_robot_bundle(target)
    return _bundle_cache[key]
