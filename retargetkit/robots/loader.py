"""Loading a bundle's ``robot.yaml`` (:mod:`retargetkit.robots.schema`) against its MJCF model into a
:class:`~retargetkit.robots.types.RobotBundle`."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from retargetkit.config import load_yaml
from retargetkit.errors import RobotBundleError
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.robots.schema import IntermediateSpec, RobotYaml
from retargetkit.robots.types import IntermediateSkeleton, RobotBundle, RobotFrame, Sole

Error = Callable[[str, str], RobotBundleError]


def _unknown_joint(name: Any, joint_names: list[str]) -> str:
    return f"unknown robot joint {name!r} (joints: {', '.join(joint_names)})"


def _load_model_joints(model_path: Path, error: Error) -> tuple[list[str], np.ndarray, set[str], set[str]]:
    import mujoco

    try:
        model = mujoco.MjModel.from_xml_path(str(model_path))
    except Exception as e:  # mujoco raises ValueError with a multi-line message
        raise error(f"cannot load MJCF model: {str(e).splitlines()[0]}", "model") from None
    names, ranges = [], []
    for j in range(model.njnt):
        if int(model.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        if not name:
            b = int(model.jnt_bodyid[j])
            body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"#{b}"
            raise error(f"joint {j} (on body {body!r}) has no name: every hinge and slide joint needs one", "model")
        names.append(name)
        if model.jnt_limited[j]:
            ranges.append(model.jnt_range[j].copy())
        else:
            ranges.append(np.array([-np.pi, np.pi]))
    # unnamed bodies cannot be named in robot.yaml
    bodies = {n for b in range(model.nbody) if (n := mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b))}
    free = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.jnt_bodyid[j])) for j in range(model.njnt)
            if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)} - {None}
    return names, np.array(ranges).reshape(-1, 2), bodies, free


def _check_joints(values: Mapping[str, Any], joint_names: list[str], key: str, err: Error, skip: str | None = None) -> None:
    for k in values:
        if k != skip and k not in joint_names:
            raise err(_unknown_joint(k, joint_names), f"{key}.{k}")


def _per_joint(values: Mapping[str, float], joint_names: list[str], default: float, key: str, err: Error) -> np.ndarray:
    """``{default: v, joint: v}`` as one value per joint."""
    _check_joints(values, joint_names, key, err, skip="default")
    out = np.full(len(joint_names), float(values.get("default", default)))
    for k, v in values.items():
        if k != "default":
            out[joint_names.index(k)] = v
    return out


def _check_body(body: str, bodies: set[str], key: str, err: Error) -> None:
    if body not in bodies:
        raise err(f"unknown body {body!r} (bodies: {', '.join(sorted(bodies))})", key)


def load_robot_bundle(path: str | os.PathLike) -> RobotBundle:
    """Load and validate ``robot.yaml`` (or a folder holding one)."""
    p = Path(path)
    if p.is_dir():
        p = p / "robot.yaml"
    y = RobotYaml.from_data(load_yaml(p, RobotBundleError), p, error_cls=RobotBundleError)
    err: Error = lambda msg, key: RobotBundleError(msg, str(p), key)
    model_path = (p.parent / y.model).resolve()
    if not model_path.is_file():
        raise err(f"model file {model_path} not found", "model")
    joint_names, ranges, bodies, free_bodies = _load_model_joints(model_path, err)
    _check_body(y.base_body, bodies, "base_body", err)
    if (y.base == "floating") != (y.base_body in free_bodies):
        raise err(f"base {y.base} but the model's body {y.base_body!r} has {'no' if y.base == 'floating' else 'a'} "
                  "free joint", "base")
    for side, joints in y.legs.items():
        for i, j in enumerate(joints):
            if j not in joint_names:
                raise err(_unknown_joint(j, joint_names), f"legs.{side}[{i}]")
    vel = _per_joint(y.velocity_limits, joint_names, 3.0, "velocity_limits", err)
    acc = _per_joint(y.acceleration_limits, joint_names, 30.0, "acceleration_limits", err)
    _check_joints(y.home, joint_names, "home", err)
    home = np.zeros(len(joint_names))
    for k, v in y.home.items():
        i = joint_names.index(k)
        if not ranges[i, 0] <= v <= ranges[i, 1]:
            raise err(f"home value {v} outside the joint range {ranges[i].tolist()}", f"home.{k}")
        home[i] = v
    frames: dict[str, RobotFrame] = {}
    for name, f in y.frames.items():
        _check_body(f.body, bodies, f"frames.{name}.body", err)
        frames[name] = RobotFrame(name, f.body, tuple(f.pos))
    return RobotBundle(
        name=y.name, root=p.parent.resolve(), model_path=model_path, height=y.height, base_body=y.base_body,
        joint_names=tuple(joint_names), joint_ranges=ranges, velocity_limits=vel, acceleration_limits=acc,
        home=home, frames=frames, end_effectors=dict(y.end_effectors),
        intermediate=_intermediate(y.intermediate_skeleton, joint_names, err),
        description=y.description, license=y.license, plugins=_plugin_sections(y.plugins, str(p), err),
        floating_base=y.base == "floating",
        feet={side: Sole(side, s.frame, float(s.size[0]), float(s.size[1])) for side, s in y.feet.items()},
        legs={side: tuple(j) for side, j in y.legs.items()},
    )


def _plugin_sections(sections: Mapping[str, Any], path: str, err: Error) -> dict[str, Any]:
    """``plugins:``: each section checked by the plugin that registered its name."""
    from retargetkit import registry
    from retargetkit.errors import ConfigError

    known = registry.all_registered("robot_section")
    out: dict[str, Any] = {}
    for name, section in sections.items():
        if name not in known:
            raise err(f"no installed plugin owns section {name!r} (sections: {', '.join(sorted(known)) or 'none'})",
                      f"plugins.{name}")
        try:
            out[name] = known[name].target(section, path)
        except ConfigError as e:
            raise RobotBundleError(e.reason, path, f"plugins.{name}" + (f".{e.key}" if e.key else "")) from None
    return out


def _forward_parent_message(spec: IntermediateSpec, name: str, parent: Any, known: list[str]) -> str:
    """Why ``parent`` cannot be used yet: a cycle, a later declaration, or unknown."""
    parent_of = {j.name: j.parent for j in spec.joints}
    if parent not in parent_of:
        return f"unknown parent {parent!r} (joints: {', '.join(known)})"
    chain, cur = [name], parent
    while cur is not None and cur in parent_of:
        if cur in chain:
            return f"cycle in parents: {' -> '.join(chain + [cur])}"
        chain.append(cur)
        cur = parent_of[cur]
    return f"parent {parent!r} must be declared before {name!r}"


def _intermediate(spec: IntermediateSpec, joint_names: list[str], err: Error) -> IntermediateSkeleton:
    key = "intermediate_skeleton"
    _check_joints(spec.tpose, joint_names, f"{key}.tpose", err)
    names: list[str] = []
    parents: list[int] = []
    offsets, axes, signs, robot_joint = [], [], [], []
    ee: dict[str, str] = {}
    for i, j in enumerate(spec.joints):
        jkey = f"{key}.joints[{i}]"
        if j.name in names:
            raise err(f"duplicate joint name {j.name!r}", f"{jkey}.name")
        if i == 0:
            if j.parent is not None:
                raise err("the first joint is the root and has no parent", f"{jkey}.parent")
            parents.append(-1)
        else:
            if j.parent is None:
                raise err("only the first joint may be the root; give a parent", f"{jkey}.parent")
            if j.parent not in names:
                raise err(_forward_parent_message(spec, j.name, j.parent, names), f"{jkey}.parent")
            parents.append(names.index(j.parent))
        names.append(j.name)
        offsets.append(j.offset)
        if j.robot_joint is not None:
            if j.robot_joint not in joint_names:
                raise err(_unknown_joint(j.robot_joint, joint_names), f"{jkey}.robot_joint")
            axis = np.asarray(j.axis, dtype=np.float64)
            axes.append(axis / np.linalg.norm(axis))
            signs.append(float(j.sign))
        else:
            axes.append(np.zeros(3))
            signs.append(1.0)
        robot_joint.append(j.robot_joint)
        if j.end_effector is not None:
            ee[j.end_effector] = j.name
    if robot_joint[0] is not None:
        raise err("the root joint is fixed and cannot drive a robot joint", f"{key}.joints[0].robot_joint")
    skeleton = Skeleton(tuple(names), tuple(parents), np.array(offsets), spec.units, dict(spec.roles), ee, profile="robot")
    return IntermediateSkeleton(skeleton, tuple(robot_joint), np.array(axes), np.array(signs), dict(spec.tpose),
                                spec.axes_from_robot)
