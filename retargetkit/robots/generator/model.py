"""Turning a robot description (MJCF or URDF) into the model a bundle ships: the upper body on a
fixed base, or the whole body on a floating base.

Through MuJoCo's model editing API (``mujoco.MjSpec``):

* meshes whose files are missing are dropped, with the geoms that use them;
* unnamed bodies and joints get names (``body_3``, ``joint_5``: robot.yaml refers to them by name);
* upper body: a floating base becomes a fixed one (free joints removed); whole body: the base
  keeps its free joint, or gets one (a URDF's root link is fixed to the world);
* hinges outside the driven ones (the legs of an upper body, fingers) are frozen at 0: the joint
  is removed, so frozen legs stand straight;
* where robot bodies are left without collision geometry, primitive capsules are built
  between the joint origins (:func:`add_primitive_geometry`);
* body pairs already touching at rest are excluded from contacts, as a hand-made model does.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from retargetkit.robots.generator.tree import BodyPlan, KinematicTree


@dataclass
class LoadedModel:
    spec: object                  # mujoco.MjSpec
    source: Path
    notes: list[str] = field(default_factory=list)
    mesh_files: dict[str, Path] = field(default_factory=dict)  # mesh name -> file kept
    velocity_limits: dict[str, float] = field(default_factory=dict)  # from a URDF's <limit velocity>


def _mesh_path(spec, source: Path, file: str) -> Path:
    meshdir = spec.meshdir or ""
    p = Path(file)
    return p if p.is_absolute() else (source.parent / meshdir / p)


def urdf_velocity_limits(path: Path) -> dict[str, float]:
    """Joint name -> ``<limit velocity>`` (rad/s) of a URDF (positive values only)."""
    out = {}
    for j in ET.parse(path).getroot().iter("joint"):
        lim = j.find("limit")
        if lim is not None and lim.get("velocity"):
            v = float(lim.get("velocity"))
            if v > 0:
                out[j.get("name")] = v
    return out


def load_model(path: Path, keep_free: bool = False) -> LoadedModel:
    """Parse ``path``; drop missing meshes and (unless ``keep_free``) free joints (what was done
    goes to ``notes``)."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(path))
    out = LoadedModel(spec, path)
    if path.suffix.lower() == ".urdf":
        out.velocity_limits = urdf_velocity_limits(path)
        spec.compiler.fusestatic = False  # keep the base and the fixed links (hands, head) as bodies
    missing = [m for m in spec.meshes if not _mesh_path(spec, path, m.file).is_file()]
    if missing:
        names = {m.name for m in missing}
        dropped = [g for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH and g.meshname in names]
        gone = {g.name for g in dropped if g.name}
        for pair in list(spec.pairs):  # explicit contact pairs naming a dropped geom
            if pair.geomname1 in gone or pair.geomname2 in gone:
                spec.delete(pair)
        for g in dropped:
            spec.delete(g)
        for m in missing:
            spec.delete(m)
        out.notes.append(f"{len(missing)} mesh files are missing: dropped them and their {len(dropped)} geoms")
    out.mesh_files = {m.name: _mesh_path(spec, path, m.file) for m in spec.meshes}
    free = [] if keep_free else [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    for j in free:
        spec.delete(j)
    if free:
        out.notes.append(f"floating base {', '.join(j.name or '(unnamed)' for j in free)} made fixed")
    named = name_unnamed(spec)
    if named:
        out.notes.append(f"{len(named)} unnamed bodies and joints named after their kind and index: "
                         f"{', '.join(named[:6])}{' ...' if len(named) > 6 else ''}")
    keys = list(spec.keys)
    for k in keys:  # their qpos no longer matches the joints
        spec.delete(k)
    if keys and (free or missing or keep_free):
        out.notes.append(f"{len(keys)} keyframes dropped ({', '.join(k.name or '(unnamed)' for k in keys)})")
    return out


def _unique(name: str, taken: set[str]) -> str:
    """``name``, or ``name_2``, ``name_3`` ... where that is taken (added to ``taken``)."""
    out, k = name, 2
    while out in taken:
        out, k = f"{name}_{k}", k + 1
    taken.add(out)
    return out


def name_unnamed(spec) -> list[str]:
    """Name the spec's unnamed bodies and joints ``body_<i>`` / ``joint_<i>`` (their index in the spec);
    returns the names given."""
    named = []
    for items, kind in ((list(spec.bodies), "body"), (list(spec.joints), "joint")):
        taken = {x.name for x in items if x.name}
        for i, x in enumerate(items):
            if not x.name:
                x.name = _unique(f"{kind}_{i}", taken)
                named.append(x.name)
    return named


def has_free_joint(model, body: int) -> bool:
    """True if ``body`` of the compiled ``model`` moves on a free joint."""
    import mujoco

    return any(int(model.jnt_bodyid[j]) == body and int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)
               for j in range(model.njnt))


def add_free_joint(spec, body_name: str) -> None:
    """Give ``body_name`` (a child of the world) a free joint: the floating base of a legged robot."""
    taken = {j.name for j in spec.joints if j.name}
    body = spec.body(body_name)
    j = body.add_freejoint()
    j.name = _unique("floating_base", taken)


def raise_base(spec, body_name: str, dz: float) -> None:
    """Move the base body (and with it the free joint's reference pose) up by ``dz`` (m)."""
    body = spec.body(body_name)
    body.pos = (np.asarray(body.pos, dtype=float) + np.array([0.0, 0.0, dz])).tolist()


def freeze_joints(spec, names: list[str], model=None) -> None:
    """Remove joints (their bodies stay at q = 0) and whatever refers to them: actuators,
    sensors, equalities, keyframes and (given the compiled ``model``) tendons over them."""
    import mujoco

    names = set(names)
    if model is not None and model.ntendon:
        tendons = list(spec.tendons)
        gone_tendons = set()
        for t in range(model.ntendon):
            adr, num = int(model.tendon_adr[t]), int(model.tendon_num[t])
            for w in range(adr, adr + num):
                if int(model.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_JOINT) and model.joint(int(model.wrap_objid[w])).name in names:
                    gone_tendons.add(t)
        for t in sorted(gone_tendons):
            tname = tendons[t].name
            for a in list(spec.actuators):
                if a.trntype == mujoco.mjtTrn.mjTRN_TENDON and tname and a.target == tname:
                    spec.delete(a)
            for e in list(spec.equalities):
                if e.type == mujoco.mjtEq.mjEQ_TENDON and tname and tname in (e.name1, e.name2):
                    spec.delete(e)
            spec.delete(tendons[t])
    for a in list(spec.actuators):
        if a.target in names:
            spec.delete(a)
    for s in list(spec.sensors):
        if s.objname in names:
            spec.delete(s)
    for e in list(spec.equalities):
        if e.name1 in names or e.name2 in names:
            spec.delete(e)
    for j in list(spec.joints):
        if j.name in names:
            spec.delete(j)
    for k in list(spec.keys):  # keyframes no longer match qpos
        spec.delete(k)


def robot_bodies_with_collision(model) -> set[int]:
    return {int(model.geom_bodyid[g]) for g in range(model.ngeom)
            if model.geom_bodyid[g] != 0 and (model.geom_contype[g] or model.geom_conaffinity[g])}


@dataclass
class PrimitiveSizes:
    """Radii (m) of the primitive geometry, from the arm length ``L`` and the half shoulder width ``w``."""

    arm: float
    leg: float
    hand: float
    head: float
    trunk: float

    @classmethod
    def for_robot(cls, arm_length: float, half_width: float) -> "PrimitiveSizes":
        L, w = arm_length, half_width
        return cls(arm=0.08 * L, leg=0.1 * L, hand=0.07 * L, head=0.2 * L, trunk=0.7 * w)


def add_primitive_geometry(spec, model, plan: BodyPlan, points: dict[str, np.ndarray], rgba=(0.7, 0.7, 0.75, 1.0),
                           floor: float | None = None) -> int:
    """Capsules between joint origins on every robot body that has no collision geometry.

    ``model`` is the compiled ``spec`` at q = 0; ``points`` holds world points at q = 0:
    ``left_shoulder``/``right_shoulder`` (first arm anchors), ``chest``, ``head`` (head end),
    ``left_hand``/``right_hand`` (hand ends). With ``floor`` (the world z of the soles at q = 0),
    leg capsules are kept 5 mm above it (thinner near the ankle; none where that leaves less than
    1 cm). Returns the number of geoms added.
    """
    import mujoco

    tree = KinematicTree(model)
    d = tree.data  # at q = 0
    has = robot_bodies_with_collision(model)
    arm_bodies = {b for s in plan.arms.values() for b in tree.subtree(s.bodies[0])}
    leg_bodies = {b for s in plan.legs.values() for b in tree.subtree(s.bodies[0])}
    L = float(np.linalg.norm(points["left_hand"] - points["left_shoulder"]))
    w = 0.5 * float(np.linalg.norm(points["left_shoulder"] - points["right_shoulder"]))
    size = PrimitiveSizes.for_robot(L, w)
    added = 0

    def local(b: int, p: np.ndarray) -> np.ndarray:
        return d.xmat[b].reshape(3, 3).T @ (np.asarray(p) - d.xpos[b])

    def capsule(b: int, p0: np.ndarray, p1: np.ndarray, r: float, world: bool = True) -> None:
        nonlocal added
        if floor is not None and b in leg_bodies:
            r = min(r, min(float(p0[2]), float(p1[2])) - floor - 0.005)
            if r < 0.01:
                return
        a, c = (local(b, p0), local(b, p1)) if world else (np.asarray(p0), np.asarray(p1))
        body = spec.body(model.body(b).name)
        g = body.add_geom()
        g.rgba = rgba
        if np.linalg.norm(c - a) < 1e-4:
            g.type = mujoco.mjtGeom.mjGEOM_SPHERE
            g.size = [r, 0.0, 0.0]
            g.pos = a.tolist()
        else:
            g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            g.fromto = np.concatenate([a, c]).tolist()
            g.size = [r, 0.0, 0.0]
        added += 1

    arm_roots = {s.bodies[0] for s in plan.arms.values()}
    leg_roots = {s.bodies[0] for s in plan.legs.values()} if plan.legs else set()
    hand_ends = {s.end_body: points[f"{side}_hand"] for side, s in plan.arms.items()}
    for b in range(1, model.nbody):
        if b in has or model.body_mass[b] <= 0:
            continue
        r = size.arm if b in arm_bodies else size.leg if b in leg_bodies else size.trunk
        if b == plan.chest_body:
            capsule(b, points["left_shoulder"], points["right_shoulder"], 0.6 * size.trunk)
            capsule(b, d.xpos[b], points["chest"], size.trunk)
            capsule(b, points["head"], points["head"], size.head)
        if b in hand_ends:
            capsule(b, d.xpos[b], hand_ends[b], size.hand)
        kids = [c for c in tree.children[b] if tree.subtree_mass(c) > 0]
        if b == plan.base_body and len(leg_roots) == 2:
            l, rr = sorted(leg_roots)
            capsule(b, d.xpos[l], d.xpos[rr], size.leg)
        for c in kids:
            if b == plan.chest_body and c in arm_roots:
                continue  # the shoulder bar covers it
            if b == plan.base_body and c in leg_roots:
                continue  # the hip bar covers it
            if np.linalg.norm(d.xpos[c] - d.xpos[b]) > 0.01:
                capsule(b, d.xpos[b], d.xpos[c], r)
        if not kids and b in leg_bodies:
            capsule(b, d.xpos[b], d.xpos[b], r)  # a foot: a sphere at its origin
    return added


def exclude_touching_pairs(spec, model, poses: list[np.ndarray], clearance: float = 0.002) -> list[tuple[str, str]]:
    """Add ``<exclude>`` for robot body pairs whose geoms touch in any of ``poses`` (qpos vectors)."""
    import mujoco

    d = mujoco.MjData(model)
    by_body: dict[int, list[int]] = {}
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if b and (model.geom_contype[g] or model.geom_conaffinity[g]):
            by_body.setdefault(b, []).append(g)
    existing = {(int(s >> 16), int(s & 0xFFFF)) for s in model.exclude_signature}
    pairs: set[tuple[int, int]] = set()
    fromto = np.zeros(6)
    bodies = sorted(by_body)
    for qpos in poses:
        d.qpos[:] = qpos
        mujoco.mj_kinematics(model, d)
        for i, a in enumerate(bodies):
            for b in bodies[i + 1:]:
                if model.body_weldid[a] == 0 and model.body_weldid[b] == 0:
                    continue  # both welded to the world: never in contact
                if (model.body_parentid[b] == a and model.body_weldid[a] != 0) or (model.body_parentid[a] == b and model.body_weldid[b] != 0):
                    continue  # MuJoCo filters parent-child contacts itself (not where the parent is welded to the world)
                if (a, b) in existing or (b, a) in existing or (a, b) in pairs:
                    continue
                if any(mujoco.mj_geomDistance(model, d, g1, g2, clearance + 0.01, fromto) <= clearance
                       for g1 in by_body[a] for g2 in by_body[b]):
                    pairs.add((a, b))
    names = []
    for a, b in sorted(pairs):
        e = spec.add_exclude()
        e.bodyname1, e.bodyname2 = model.body(a).name, model.body(b).name
        names.append((e.bodyname1, e.bodyname2))
    return names


def has_position_servos(model) -> bool:
    """True if some actuator is a position servo on a joint (affine bias ``-kp * q``)."""
    import mujoco

    return any(int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)
               and int(model.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_AFFINE) and model.actuator_biasprm[a, 1] < 0
               for a in range(model.nu))


def add_position_actuators(spec, model, kp: float = 100.0, kv: float = 10.0, armature: float = 0.1) -> int:
    """Replace the joint actuators by a position servo per hinge (ctrlrange = the joint range;
    force range = the joint's ``actuatorfrcrange`` where set), for the MuJoCo sink's physics mode,
    with at least ``armature`` on each hinge and the implicit-fast integrator. Returns the number added."""
    import mujoco

    for a in list(spec.actuators):
        if a.trntype == mujoco.mjtTrn.mjTRN_JOINT:
            spec.delete(a)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # stiff servos on light links
    for j in spec.joints:
        if j.type == mujoco.mjtJoint.mjJNT_HINGE and (j.armature or 0.0) < armature:
            j.armature = armature  # the rotor inertia a geared servo adds; keeps kp stable at the 2 ms step
    n = 0
    for j in range(model.njnt):
        if int(model.jnt_type[j]) != int(mujoco.mjtJoint.mjJNT_HINGE):
            continue
        a = spec.add_actuator()
        a.name = model.joint(j).name
        a.target = model.joint(j).name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=kp, kv=kv)
        if model.jnt_limited[j]:
            a.ctrlrange = model.jnt_range[j].tolist()
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        if model.jnt_actfrclimited[j]:
            a.forcerange = model.jnt_actfrcrange[j].tolist()
            a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        n += 1
    return n
