"""MJCF -> URDF for kinematics: the compiled MuJoCo model of a bundle as a URDF string.

placo (pinocchio) reads URDF. The exporter walks the *compiled* model, so
defaults, ``childclass``, euler/axis-angle orientations and ``autolimits``
have already been resolved by MuJoCo:

* every body becomes a link of the same name, with its inertial;
* a body's hinge (slide) joints become revolute (prismatic) joints of the
  same names, with the body offset as origin and the MuJoCo axis. A joint
  anchored off the body origin, or a second joint in one body, gets
  intermediate links (``<body>__j<k>``) so that the kinematics match MuJoCo's
  (each joint rotates the body about its own anchor, in order);
* a body without joints is attached by a fixed joint;
* the world is the root link ``world_root`` (placo's floating base is masked,
  so it stays at the MuJoCo world origin), except for a floating base: a body
  with a free joint (a child of the world) is the root link instead, and
  placo's free flyer is its pose (MuJoCo's free-joint ``qpos``); only that
  body's subtree is exported (the world's other bodies are scenery);
* every bundle frame becomes a fixed child link (``<frame>``, or
  ``rk_frame_<frame>`` if a body or joint already has that name) at its offset.

Joint limits and velocities are the bundle's. Visual geometry is not
exported; with ``collision_bodies`` the collidable primitive geoms of those
bodies are (sphere, box, cylinder; a capsule as a cylinder and two spheres,
since URDF has no capsule; other geom types are skipped).
Ball joints, free joints below the world and more than one free body are not supported (raise
ValueError).
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np

from retargetkit.robots.bundle import RobotBundle

ROOT_LINK = "world_root"


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=np.float64))
    return m.reshape(3, 3)


def matrix_to_rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    sy = -r[2, 0]
    pitch = float(np.arcsin(np.clip(sy, -1.0, 1.0)))
    if abs(sy) < 1.0 - 1e-9:
        roll = float(np.arctan2(r[2, 1], r[2, 2]))
        yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = float(np.arctan2(-r[0, 1], r[1, 1]))
    return roll, pitch, yaw


def _fmt(v) -> str:
    return " ".join(f"{float(x):.12g}" for x in v)


def _origin(pos, rot: np.ndarray | None = None) -> str:
    rpy = (0.0, 0.0, 0.0) if rot is None else matrix_to_rpy(rot)
    return f'<origin xyz="{_fmt(pos)}" rpy="{_fmt(rpy)}"/>'


def frame_link_names(bundle: RobotBundle, taken: set[str]) -> dict[str, str]:
    """Bundle frame -> URDF link name: the frame's name unless a body or joint already uses it
    (pinocchio looks frames up by name across links and joints: Unitree H1 has a joint
    ``left_elbow``)."""
    out = {}
    for name in bundle.frames:
        link = name if name not in taken and name != ROOT_LINK else f"rk_frame_{name}"
        out[name] = link
    return out


def _collisions(model: mujoco.MjModel, body: int) -> str:
    """URDF ``<collision>`` elements for the collidable primitive geoms of a body."""
    out = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        t = int(model.geom_type[g])
        size = model.geom_size[g]
        pos, rot = model.geom_pos[g], quat_to_matrix(model.geom_quat[g])
        shapes = []
        if t == int(mujoco.mjtGeom.mjGEOM_SPHERE):
            shapes.append((pos, f'<sphere radius="{size[0]:.12g}"/>'))
        elif t == int(mujoco.mjtGeom.mjGEOM_BOX):
            shapes.append((pos, f'<box size="{_fmt(2 * size[:3])}"/>'))
        elif t == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
            shapes.append((pos, f'<cylinder radius="{size[0]:.12g}" length="{2 * size[1]:.12g}"/>'))
        elif t == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
            shapes.append((pos, f'<cylinder radius="{size[0]:.12g}" length="{2 * size[1]:.12g}"/>'))
            for sign in (1.0, -1.0):
                shapes.append((pos + rot[:, 2] * sign * size[1], f'<sphere radius="{size[0]:.12g}"/>'))
        for p, geometry in shapes:
            out.append(f"    <collision>\n      {_origin(p, rot)}\n      <geometry>{geometry}</geometry>\n    </collision>")
    return "\n".join(out)


def free_body(model: mujoco.MjModel) -> int | None:
    """The body whose (only) joint is a free joint, a child of the world; None without one."""
    free = [b for b in range(1, model.nbody) if model.body_jntnum[b]
            and int(model.jnt_type[model.body_jntadr[b]]) == int(mujoco.mjtJoint.mjJNT_FREE)]
    if not free:
        return None
    if len(free) > 1:
        raise ValueError(f"{len(free)} bodies with a free joint: only one floating base can be exported to URDF")
    b = free[0]
    if model.body_parentid[b] != 0 or model.body_jntnum[b] != 1:
        raise ValueError(f"body {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)!r}: a free joint must be the "
                         "only joint of a child of the world to be exported to URDF")
    return b


def bundle_to_urdf(bundle: RobotBundle, model: mujoco.MjModel | None = None,
                   collision_bodies: set[str] | None = None,
                   extra_links: dict[str, tuple[str, np.ndarray]] | None = None) -> tuple[str, dict[str, str]]:
    """URDF text of the bundle's model and the frame -> link name map.

    ``extra_links``: more fixed links, name -> (parent body, position in the body's axes).
    """
    if model is None:
        model = mujoco.MjModel.from_xml_path(str(bundle.model_path))
    name = lambda kind, i: mujoco.mj_id2name(model, kind, i)
    body_names = [name(mujoco.mjtObj.mjOBJ_BODY, b) or f"body_{b}" for b in range(model.nbody)]
    body_names[0] = ROOT_LINK
    ranges = {n: bundle.joint_ranges[i] for i, n in enumerate(bundle.joint_names)}
    vel = {n: float(bundle.velocity_limits[i]) for i, n in enumerate(bundle.joint_names)}
    links: list[str] = []
    joints: list[str] = []

    collide = set(collision_bodies or ())

    def link(lname: str, body: int | None = None) -> None:
        parts = []
        if body is not None and model.body_mass[body] > 0:
            ri = quat_to_matrix(model.body_iquat[body])
            ix, iy, iz = model.body_inertia[body]
            parts.append(
                f"    <inertial>\n      {_origin(model.body_ipos[body], ri)}\n"
                f"      <mass value=\"{float(model.body_mass[body]):.12g}\"/>\n"
                f"      <inertia ixx=\"{ix:.12g}\" ixy=\"0\" ixz=\"0\" iyy=\"{iy:.12g}\" iyz=\"0\" izz=\"{iz:.12g}\"/>\n"
                f"    </inertial>")
        if body is not None and body_names[body] in collide:
            c = _collisions(model, body)
            if c:
                parts.append(c)
        if not parts:
            links.append(f"  <link name={quoteattr(lname)}/>")
        else:
            links.append(f"  <link name={quoteattr(lname)}>\n" + "\n".join(parts) + "\n  </link>")

    def joint(jname: str, jtype: str, parent: str, child: str, pos, rot=None, axis=None, limit=None) -> None:
        s = f"  <joint name={quoteattr(jname)} type=\"{jtype}\">\n    {_origin(pos, rot)}\n"
        s += f"    <parent link={quoteattr(parent)}/>\n    <child link={quoteattr(child)}/>\n"
        if axis is not None:
            s += f"    <axis xyz=\"{_fmt(axis)}\"/>\n"
        if limit is not None:
            lo, hi, v = limit
            s += f"    <limit lower=\"{lo:.12g}\" upper=\"{hi:.12g}\" effort=\"1000\" velocity=\"{v:.12g}\"/>\n"
        joints.append(s + "  </joint>")

    root = free_body(model)
    if root is None:
        link(ROOT_LINK)
    for b in range(1, model.nbody):
        parent = body_names[model.body_parentid[b]]
        bname = body_names[b]
        pos0 = model.body_pos[b].copy()
        rot0 = quat_to_matrix(model.body_quat[b])
        first, count = model.body_jntadr[b], model.body_jntnum[b]
        if root is not None and model.body_rootid[b] != root:
            continue  # not part of the floating robot
        if b == root:
            link(bname, b)  # the root link: placo's free flyer is its world pose
            continue
        if count == 0:
            link(bname, b)
            joint(f"{bname}__fixed", "fixed", parent, bname, pos0, rot0)
            continue
        prev_link, prev_anchor = parent, None
        for k in range(count):
            j = first + k
            jtype = int(model.jnt_type[j])
            jname = name(mujoco.mjtObj.mjOBJ_JOINT, j) or f"{bname}__joint{k}"
            if jtype == int(mujoco.mjtJoint.mjJNT_HINGE):
                utype = "revolute"
            elif jtype == int(mujoco.mjtJoint.mjJNT_SLIDE):
                utype = "prismatic"
            else:
                raise ValueError(f"joint {jname!r}: only hinge and slide joints can be exported to URDF")
            anchor = model.jnt_pos[j].copy() if jtype == int(mujoco.mjtJoint.mjJNT_HINGE) else np.zeros(3)
            if k == 0:
                pos, rot = pos0 + rot0 @ anchor, rot0
            else:
                pos, rot = anchor - prev_anchor, None
            last = k == count - 1
            child = bname if last and not np.any(anchor) else f"{bname}__j{k}"
            link(child, b if child == bname else None)
            if jname in ranges:
                lo, hi = (float(x) for x in ranges[jname])
                v = vel[jname]
            elif model.jnt_limited[j]:
                lo, hi = (float(x) for x in model.jnt_range[j])
                v = 100.0
            else:
                lo, hi, v = -np.pi, np.pi, 100.0
            joint(jname, utype, prev_link, child, pos, rot, model.jnt_axis[j], (lo, hi, v))
            prev_link, prev_anchor = child, anchor
        if prev_link != bname:
            link(bname, b)
            joint(f"{bname}__anchor", "fixed", prev_link, bname, -prev_anchor)
    joint_names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)}
    frames = frame_link_names(bundle, set(body_names) | joint_names)
    for fname, lname in frames.items():
        f = bundle.frames[fname]
        link(lname)
        joint(f"{lname}__fixed", "fixed", f.body, lname, f.pos)
    for lname, (body, pos) in (extra_links or {}).items():
        if lname in body_names or lname in frames.values():
            raise ValueError(f"extra link {lname!r} clashes with a body or frame link")
        link(lname)
        joint(f"{lname}__fixed", "fixed", body, lname, np.asarray(pos, dtype=np.float64))
    robot = quoteattr(bundle.name or "robot")
    text = f'<?xml version="1.0"?>\n<robot name={robot}>\n' + "\n".join(links) + "\n" + "\n".join(joints) + "\n</robot>\n"
    return text, frames
