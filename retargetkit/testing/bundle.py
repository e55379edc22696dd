"""The robot-bundle contract: model and intermediate skeleton agree (with the root moved, for a
floating base), rest poses are sound, a floating base declares its legs and feet and stands with
its soles flat on the floor at home, and the installed IK retargeters run on it."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable

import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.motion import Motion
from retargetkit.robots.bundle import RobotBundle
from retargetkit.robots.schema import LEG_FRAME_NAMES, SIDES
from retargetkit.testing.contract import (AXIS_TOLERANCE, FK_TOLERANCE_M, ContractReport, demo_motion, load_bundle)
from retargetkit.testing.retargeter import check_retargeter

FLOOR_TOLERANCE_M = 1e-3  # the soles' corners at home vs the floor (z = 0); no geom lower than this below it
FLAT_TOLERANCE_DEG = 1.0  # a sole's tilt at home
LEG_ROLES = tuple(f"{s}_{p}" for s in SIDES for p in ("upper_leg", "lower_leg", "foot"))


def ik_retargeters() -> tuple[str, ...]:
    """The installed retargeters configured by the core's IK config: they need no trained model, so
    every bundle can be checked with them (the built-ins: mink and placo)."""
    from retargetkit import registry
    from retargetkit.retargeting.ik.config import IKConfig

    return tuple(sorted(name for name, reg in registry.all_registered("retargeter").items()
                        if isinstance(reg.config, type) and issubclass(reg.config, IKConfig)))


def check_robot_bundle(robot: RobotBundle | str | Path, *, retargeters: Iterable[str] | None = None,
                       clip: Motion | None = None, seconds: float = 6.0, strict: bool = True) -> ContractReport:
    """The bundle contract: the model and skeleton agree (FK within 1 mm, the model's own axes; for
    a floating base with the root moved and turned too), home and T-pose are in range and
    collision-free, the T-pose is a T, a floating base declares its legs and feet and has its soles
    flat on the floor at home, and each installed retargeter in ``retargeters`` (default:
    :func:`ik_retargeters`) passes :func:`check_retargeter` on it."""
    from retargetkit import registry

    report = ContractReport(f"robot {robot if not isinstance(robot, RobotBundle) else robot.name}")
    try:
        bundle = load_bundle(robot)
    except Exception as e:  # the loader's one-line error is the finding
        report.add("loads", False, f"{type(e).__name__}: {' '.join(str(e).split())}")
        return report.raise_for_failures() if strict else report
    report.subject = f"robot {bundle.name} ({bundle.root})"
    report.add("loads", True, f"{bundle.n_joints} joints, model {bundle.model_path.name}")
    report.run("end effectors and frames", lambda: _frames(bundle))
    report.run("skeleton drives each robot joint once", lambda: _skeleton_shape(bundle))
    report.run("feet and legs declared for a floating base", lambda: _legs_and_feet(bundle))
    report.run(f"soles flat on the floor at home (<= {FLOOR_TOLERANCE_M * 1000:g} mm)", lambda: _soles_on_floor(bundle))
    report.run("home and T-pose in range, collision-free", lambda: _rest_poses(bundle))
    report.run("T-pose: arms straight out sideways", lambda: _tpose_is_a_t(bundle))
    report.run(f"skeleton FK matches the robot (<= {FK_TOLERANCE_M * 1000:g} mm)", lambda: _fk_consistency(bundle, report))
    report.run("skeleton axes are the model's joint axes at the T-pose", lambda: _axes(bundle))
    report.run("q -> rotations -> q round trip", lambda: _round_trip(bundle))
    installed = registry.all_registered("retargeter")
    motion = clip
    for name in ik_retargeters() if retargeters is None else retargeters:
        if name not in installed:
            report.add(f"{name}", True, "not installed: skipped")
            continue
        if motion is None:  # read once, and only when a retargeter is checked (not for --no-ik)
            motion = demo_motion(seconds)
        sub = check_retargeter(name, bundle, clip=motion, strict=False)
        report.merge(sub, name)
    return report.raise_for_failures() if strict else report


def _frames(bundle: RobotBundle) -> str:
    ee = dict(bundle.end_effectors)
    missing = [r for r in ("head", "left_hand", "right_hand") if r not in ee]
    assert not missing, f"end_effectors lacks {', '.join(missing)}"
    sk = bundle.intermediate.skeleton
    assert set(sk.end_effectors) >= {"head", "left_hand", "right_hand"}, \
        f"intermediate skeleton end effectors: {sorted(sk.end_effectors)}"
    for e in sk.end_effectors.values():
        assert sk.children(sk.index(e)) == [], f"end joint {e} has children"
    ik = [f for f in ("left_shoulder", "right_shoulder", "torso", "waist") if f not in bundle.frames]
    return f"frames {', '.join(bundle.frames)}" + (f"; without {', '.join(ik)} the IK uses fewer tasks" if ik else "")


def _legs_and_feet(bundle: RobotBundle) -> str:
    """A floating base: both legs (hinges in chain order, hip to ankle), both soles on a body the
    leg's last hinge moves, the leg frames, and the skeleton's leg roles and foot ends."""
    if not bundle.floating_base:
        return "fixed base" + (f"; legs {', '.join(bundle.legs)} declared" if bundle.legs else "")
    missing = [f"legs.{s}" for s in SIDES if s not in bundle.legs] + [f"feet.{s}" for s in SIDES if s not in bundle.feet]
    missing += [f"frames.{f}" for f in LEG_FRAME_NAMES if f not in bundle.frames]
    sk = bundle.intermediate.skeleton
    missing += [f"role {r}" for r in LEG_ROLES if r not in sk.roles]
    missing += [f"skeleton end effector {s}_foot" for s in SIDES if f"{s}_foot" not in sk.end_effectors]
    assert not missing, f"a floating base needs {', '.join(missing)}"
    kin = bundle.kinematics
    m = kin.model
    for side in SIDES:
        bodies = [int(m.jnt_bodyid[m.joint(j).id]) for j in bundle.legs[side]]
        for a, b in zip(bodies, bodies[1:]):
            assert a in _ancestors(m, b), f"legs.{side}: {m.joint(int(m.body_jntadr[b])).name} is not below the previous hinge"
        foot = kin.body_id(bundle.frames[bundle.feet[side].frame].body)
        assert bodies[-1] in _ancestors(m, foot), \
            f"feet.{side}: frame {bundle.feet[side].frame!r} is not on a body the leg's last hinge moves"
    both = set(bundle.legs["left"]) & set(bundle.legs["right"])
    assert not both, f"joints in both legs: {', '.join(sorted(both))}"
    return ", ".join(f"{s} leg {len(bundle.legs[s])} hinges, sole {bundle.feet[s].length:.3f} x {bundle.feet[s].width:.3f} m"
                     for s in SIDES)


def _ancestors(model, body: int) -> list[int]:
    """``body`` and the bodies above it, up to the world."""
    out = [body]
    while out[-1] != 0:
        out.append(int(model.body_parentid[out[-1]]))
    return out


def _soles_on_floor(bundle: RobotBundle) -> str:
    """At home (the root at the model's reference pose) every sole corner is on z = 0 and each sole
    level; no collision geom is more than the tolerance below the floor."""
    if not bundle.floating_base:
        return "fixed base: no soles"
    kin = bundle.kinematics
    kin.set_q(bundle.home)
    out = []
    for side, sole in bundle.feet.items():
        f = bundle.frames[sole.frame]
        b = kin.body_id(f.body)
        R = kin.data.xmat[b].reshape(3, 3)
        z = (kin.data.xpos[b] + (np.asarray(f.pos) + sole.corners()) @ R.T)[:, 2]
        tilt = math.degrees(math.acos(min(1.0, abs(float(R[2, 2])))))
        assert tilt <= FLAT_TOLERANCE_DEG, f"{side} sole tilted {tilt:.2f} deg at home"
        assert np.all(np.abs(z) <= FLOOR_TOLERANCE_M), \
            f"{side} sole corners at z = {', '.join(f'{v * 1000:.1f}' for v in z)} mm at home (floor: 0)"
        out.append(f"{side} lowest corner {z.min() * 1000:+.2f} mm")
    low, geom = _lowest_geom(kin.model, kin.data)
    assert low >= -FLOOR_TOLERANCE_M, f"geom {geom} of body {kin.body_names[kin.model.geom_bodyid[geom]]} " \
                                      f"{-low * 1000:.1f} mm below the floor at home"
    return ", ".join(out) + f"; lowest geom {low * 1000:+.2f} mm"


def _lowest_geom(model, data) -> tuple[float, int]:
    """The lowest world z of the robot's collision geoms (closed forms; meshes by their vertices)
    and the geom it is on."""
    import mujoco

    T = mujoco.mjtGeom
    best, which = math.inf, -1
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0 or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        c, R, s, t = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3), model.geom_size[g], int(model.geom_type[g])
        if t == T.mjGEOM_SPHERE:
            low = c[2] - s[0]
        elif t == T.mjGEOM_CAPSULE:
            low = c[2] - abs(R[2, 2]) * s[1] - s[0]
        elif t == T.mjGEOM_CYLINDER:
            low = c[2] - abs(R[2, 2]) * s[1] - math.sqrt(max(0.0, 1.0 - R[2, 2] ** 2)) * s[0]
        elif t in (T.mjGEOM_BOX, T.mjGEOM_ELLIPSOID):
            low = c[2] - float(np.abs(R[2]) @ s[:3])  # the box (an ellipsoid's bounding box)
        elif t == T.mjGEOM_MESH:
            adr, n = int(model.mesh_vertadr[model.geom_dataid[g]]), int(model.mesh_vertnum[model.geom_dataid[g]])
            low = float((model.mesh_vert[adr:adr + n] @ R.T)[:, 2].min()) + c[2]
        else:  # planes, height fields: not robot geometry
            continue
        if low < best:
            best, which = float(low), g
    return best, which


def _skeleton_shape(bundle: RobotBundle) -> str:
    inter = bundle.intermediate
    driven = [r for r in inter.robot_joint if r is not None]
    twice = sorted({r for r in driven if driven.count(r) > 1})
    missing = sorted(set(bundle.joint_names) - set(driven))
    assert not twice and not missing, f"driven twice: {twice}; not driven: {missing}"
    return f"{inter.skeleton.n_joints} skeleton joints, {len(driven)} actuated"


def _q_at(bundle: RobotBundle, name: str) -> np.ndarray:
    return bundle.home if name == "home" else bundle.q_from_mapping(bundle.intermediate.tpose)


def _rest_poses(bundle: RobotBundle) -> str:
    import mujoco

    kin = bundle.kinematics
    lo, hi = bundle.joint_ranges[:, 0], bundle.joint_ranges[:, 1]
    for pose in ("home", "tpose"):
        q = _q_at(bundle, pose)
        bad = [n for n, v, a, b in zip(bundle.joint_names, q, lo, hi) if not a - 1e-9 <= v <= b + 1e-9]
        assert not bad, f"{pose}: outside the joint range: {', '.join(bad)}"
        kin.set_q(q)
        mujoco.mj_collision(kin.model, kin.data)
        touching = sorted({tuple(sorted((kin.body_names[kin.model.geom_bodyid[c.geom1]], kin.body_names[kin.model.geom_bodyid[c.geom2]])))
                           for c in kin.data.contact[:kin.data.ncon]
                           if kin.model.geom_bodyid[c.geom1] and kin.model.geom_bodyid[c.geom2] and c.dist < 0})
        assert not touching, f"{pose}: bodies touch: {touching[:4]}"
    return ""


def _tpose_is_a_t(bundle: RobotBundle) -> str:
    from retargetkit.kinematics.fk import forward_kinematics

    inter = bundle.intermediate
    sk = inter.skeleton
    pos, _ = forward_kinematics(sk.parents, sk.offsets, rot.identity((sk.n_joints,)))
    out = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        hand, shoulder = sk.end_effectors.get(f"{side}_hand"), sk.roles.get(f"{side}_shoulder")
        assert hand, f"no {side}_hand end effector in the intermediate skeleton"
        assert shoulder, f"no {side}_shoulder role"
        v = pos[sk.index(hand)] - pos[sk.index(shoulder)]
        cos = float(v[0] * sign / np.linalg.norm(v))  # BVH +X = the robot's left
        assert cos > 0.95, f"{side} hand is {math.degrees(math.acos(min(1.0, cos))):.0f} deg off sideways"
        out.append(f"{side} {math.degrees(math.acos(min(1.0, cos))):.1f} deg")
    return "off sideways: " + ", ".join(out)


def _fk_consistency(bundle: RobotBundle, report: ContractReport) -> str:
    from retargetkit.kinematics.fk import forward_kinematics

    inter = bundle.intermediate
    sk = inter.skeleton
    names = list(bundle.joint_names)
    M = inter.axes_from_robot
    kin = bundle.kinematics
    m = kin.model
    jid = {n: m.joint(n).id for n in names}
    tpose = bundle.q_from_mapping(inter.tpose)
    kin.set_q(tpose)
    per_m = {"cm": 100.0, "m": 1.0, "mm": 1000.0}[sk.units]
    rest, _ = forward_kinematics(sk.parents, sk.offsets, rot.identity((sk.n_joints,)))
    rest = rest / per_m
    root_shift = rest[0] - M @ kin.data.xpos[kin.body_id(bundle.base_body)]  # the skeleton root vs the base body
    # a fixed joint rides on the body its nearest actuated ancestor moves (or the base)
    carrier: list[int] = []
    for j in range(sk.n_joints):
        a = j
        while a >= 0 and inter.robot_joint[a] is None:
            a = sk.parents[a]
        carrier.append(kin.body_id(bundle.base_body) if a < 0 else int(m.jnt_bodyid[jid[inter.robot_joint[a]]]))
    local = [kin.data.xmat[b].reshape(3, 3).T @ (M.T @ (rest[j] - root_shift) - kin.data.xpos[b]) for j, b in enumerate(carrier)]
    lo, hi = bundle.joint_ranges[:, 0], bundle.joint_ranges[:, 1]
    rng = np.random.default_rng(2)
    qs = rng.uniform(lo, hi, size=(100, len(names)))
    rotations = inter.rotations_from_q(qs, names)
    offsets = np.broadcast_to(sk.offsets, (len(qs),) + sk.offsets.shape).copy()
    root_pos = root_quat = [None] * len(qs)
    if bundle.floating_base:  # the root moved and turned: the skeleton's root follows the base body
        p0 = kin.model.qpos0[kin.root_adr:kin.root_adr + 3]
        root_pos = p0 + rng.uniform(-1.0, 1.0, size=(len(qs), 3))
        root_quat = rot.normalize(rng.normal(size=(len(qs), 4)))
        offsets[:, 0], turn = bundle.bvh_root(root_pos, root_quat)
        rotations[:, 0] = rot.multiply(turn, rotations[:, 0])
    pos, _ = forward_kinematics(sk.parents, offsets, rotations)
    pos = pos / per_m
    worst = 0.0
    frame_of = {sk.index(j): bundle.end_effectors[r] for r, j in sk.end_effectors.items()
                if r in bundle.end_effectors and bundle.floating_base}
    worst_frame = 0.0
    for t, q in enumerate(qs):
        kin.set_q(q, root_pos[t], root_quat[t])
        for j, b in enumerate(carrier):
            world = kin.data.xpos[b] + kin.data.xmat[b].reshape(3, 3) @ local[j]
            worst = max(worst, float(np.linalg.norm(pos[t, j] - (M @ world + root_shift))))
        for j, f in frame_of.items():  # the end joints are the robot's end-effector frames
            worst_frame = max(worst_frame, float(np.linalg.norm(pos[t, j] - (M @ kin.frame_position(f) + root_shift))))
    report.numbers["fk_error_mm"] = worst * 1000
    assert worst <= FK_TOLERANCE_M, f"max joint distance {worst * 1000:.3f} mm over 100 random poses"
    assert worst_frame <= FK_TOLERANCE_M, \
        f"max end joint to end-effector frame distance {worst_frame * 1000:.3f} mm over 100 random poses"
    poses = "joint and root poses" if bundle.floating_base else "poses"
    ends = f"; end joints vs end-effector frames {worst_frame * 1000:.4f} mm" if frame_of else ""
    return f"max {worst * 1000:.4f} mm over 100 random {poses}{ends}"


def _axes(bundle: RobotBundle) -> str:
    inter = bundle.intermediate
    kin = bundle.kinematics
    kin.set_q(bundle.q_from_mapping(inter.tpose))
    worst = 0.0
    for j in inter.actuated:
        jid = kin.model.joint(inter.robot_joint[j]).id
        worst = max(worst, float(np.max(np.abs(inter.axis[j] * inter.sign[j] - inter.axes_from_robot @ kin.data.xaxis[jid]))))
    assert worst <= AXIS_TOLERANCE, f"largest axis difference {worst:.2e}"
    return f"largest difference {worst:.1e}"


def _round_trip(bundle: RobotBundle) -> str:
    inter = bundle.intermediate
    names = list(bundle.joint_names)
    tpose = bundle.q_from_mapping(inter.tpose)
    lo = np.maximum(bundle.joint_ranges[:, 0], tpose - np.pi + 1e-3)
    hi = np.minimum(bundle.joint_ranges[:, 1], tpose + np.pi - 1e-3)
    far = [n for n, a, b in zip(names, lo, hi) if a > b]
    assert not far, f"T-pose more than pi outside the joint range of {', '.join(far)}"
    qs = np.random.default_rng(3).uniform(lo, hi, size=(100, len(names)))
    back = inter.q_from_rotations(inter.rotations_from_q(qs, names), names)
    err = float(np.max(np.abs(back - qs)))
    assert err < 1e-6, f"max difference {err:.2e} rad"
    return ""
