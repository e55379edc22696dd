"""The T-pose and the paper's intermediate BVH skeleton, generated from any humanoid's MJCF.

Construction (Yagi et al., Section V-A, for any humanoid's model):

* **T-pose.** Waist and head at 0 (or the nearest in-range value). Per arm, a grid over
  ``{0, +-pi/2, pi}`` clipped into each hinge's range picks the pose whose joint anchors point
  most straight out sideways (fewest and smallest non-zero values break ties). Then the
  first two hinges (the shoulder) are refined by least squares so that the elbow and
  the last arm joint are at the shoulder's height while the last joint keeps its
  fore-aft position: the arm horizontal, the twist joints untouched.
* **Joints.** A fixed ``Root`` at the base body; one skeleton joint per robot hinge at its
  anchor at the T-pose (coincident anchors chained with zero offsets); a fixed ``Chest``
  midway between the shoulders where the neck and both arms branch; fixed end joints one
  parent segment beyond the last hinge: the hand along the last arm body's axis that is
  closest to the arm's direction, the head straight up. Without a head hinge the head end
  is the model's highest head body (else half a shoulder width above the chest).
* **Legs** (a whole-body draft, :mod:`.legs`). Both leg chains hang from ``Root``, one skeleton
  joint per hinge at its anchor, at their home values (straight: 0 or the neutral value, the
  ankles levelling a tilted foot); a foot end joint per leg (``LeftFootEnd``, end effector
  ``left_foot``) at the sole's centre, on its underside, rides on the foot body.
* **Axes.** BVH = ``M @`` robot world (``M`` = :data:`AXES_FROM_ROBOT`: Y up, facing +Z,
  robot's left = +X), in cm. Each hinge's axis is ``M @`` its world axis at the T-pose, sign +1.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from retargetkit.robots.generator.tree import SIDES, BodyPlan, Chain, KinematicTree

if TYPE_CHECKING:
    from retargetkit.robots.generator.legs import LegDraft

AXES_FROM_ROBOT = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
LATERAL = {"left": np.array([0.0, 1.0, 0.0]), "right": np.array([0.0, -1.0, 0.0])}
GRID = (0.0, np.pi / 2, -np.pi / 2, np.pi)
TOLERANCE = 0.05  # grid poses within this x arm length (rms) of the straightest count as straight (a wrist
                  # hinge offset from the forearm's line, as Torobo's, is not a reason to turn the wrist)


class Pose:
    """Forward kinematics of a compiled model by joint id."""

    def __init__(self, model):
        import mujoco

        self.mj = mujoco
        self.m = model
        self.d = mujoco.MjData(model)

    def set(self, q: dict[int, float]) -> None:
        self.d.qpos[:] = self.m.qpos0
        for j, v in q.items():
            self.d.qpos[self.m.jnt_qposadr[j]] = v
        self.mj.mj_kinematics(self.m, self.d)

    def anchor(self, joint: int) -> np.ndarray:
        return self.d.xanchor[joint].copy()

    def axis(self, joint: int) -> np.ndarray:
        return self.d.xaxis[joint].copy()

    def body_pos(self, body: int) -> np.ndarray:
        return self.d.xpos[body].copy()

    def body_rot(self, body: int) -> np.ndarray:
        return self.d.xmat[body].reshape(3, 3).copy()


def neutral(model, joint: int) -> float:
    """0, or the nearest value inside the hinge's range."""
    if not model.jnt_limited[joint]:
        return 0.0
    lo, hi = model.jnt_range[joint]
    return float(np.clip(0.0, lo, hi))


def round_in_range(model, joint: int, v: float, digits: int = 4) -> float:
    """``v`` rounded to ``digits`` decimals, with more digits where the rounding would leave the
    hinge's range (a limit at 0.00872665 rad stays inside)."""
    for d in (digits, digits + 2, 12):
        r = round(float(v), d)
        if _in_range(model, joint, r) or not _in_range(model, joint, v):
            return r
    return float(v)


def _in_range(model, joint: int, v: float) -> bool:
    return not model.jnt_limited[joint] or model.jnt_range[joint][0] - 1e-9 <= v <= model.jnt_range[joint][1] + 1e-9


def elbow_index(pose: Pose, arm: Chain, q: dict[int, float]) -> int:
    """The arm hinge (after the first) that changes the shoulder-to-last-joint distance most."""
    pose.set(q)
    base = np.linalg.norm(pose.anchor(arm.joints[-1]) - pose.anchor(arm.joints[0]))
    best, best_k = -1.0, 1
    for k in range(1, len(arm.joints) - 1):
        change = 0.0
        for delta in (1.0, -1.0):  # a large bend: a straight elbow changes the length to second order
            qq = dict(q)
            qq[arm.joints[k]] = qq[arm.joints[k]] + delta
            pose.set(qq)
            change = max(change, abs(np.linalg.norm(pose.anchor(arm.joints[-1]) - pose.anchor(arm.joints[0])) - base))
        if change > best + 1e-9:
            best, best_k = change, k
    pose.set(q)
    return best_k


def _arm_score(pose: Pose, arm: Chain, lateral: np.ndarray) -> float:
    """Mean squared distance (m^2) of the arm's anchors from the straight line out sideways from
    the shoulder (behind the shoulder counts in full)."""
    s = pose.anchor(arm.joints[0])
    points = arm.joints[1:]
    total = 0.0
    for j in points:
        v = pose.anchor(j) - s
        along = float(v @ lateral)
        total += float(np.sum((v - along * lateral) ** 2)) + min(along, 0.0) ** 2
    return total / len(points)


def _grid(model, joint: int) -> list[float]:
    """:data:`GRID` clipped into the hinge's range (so a limited elbow still gets its nearest bend)."""
    if not model.jnt_limited[joint]:
        return list(GRID)
    lo, hi = model.jnt_range[joint]
    out: list[float] = []
    for v in GRID:
        c = round_in_range(model, joint, float(np.clip(v, lo, hi)))
        if c not in out:
            out.append(c)
    return out


def solve_tpose(model, plan: BodyPlan, legs_home: dict[int, float] | None = None) -> dict[int, float]:
    """The T-pose (joint id -> rad) of the plan's driven hinges (see the module docstring); the
    legs at ``legs_home`` (default: neutral)."""
    pose = Pose(model)
    q = {j: neutral(model, j) for j in plan.driven_joints()}
    q.update(legs_home or {})
    for side, arm in plan.arms.items():
        options = [_grid(model, j) for j in arm.joints]
        scored = []
        for combo in itertools.product(*options):
            qq = dict(q)
            qq.update(zip(arm.joints, combo))
            pose.set(qq)
            scored.append((_arm_score(pose, arm, LATERAL[side]), combo))
        pose.set(q)
        length = sum(np.linalg.norm(pose.anchor(b) - pose.anchor(a)) for a, b in zip(arm.joints, arm.joints[1:]))
        good = min(s for s, _ in scored) + (TOLERANCE * length) ** 2
        best = min((c for s, c in scored if s <= good), key=lambda c: (sum(v != 0 for v in c), sum(abs(v) for v in c)))
        q.update(zip(arm.joints, best))
        q.update(_refine_shoulder(pose, arm, q))
    return q


def _refine_shoulder(pose: Pose, arm: Chain, q: dict[int, float]) -> dict[int, float]:
    """The first two arm hinges putting the elbow and the last joint at shoulder height."""
    names = arm.joints[:2]
    elbow = arm.joints[elbow_index(pose, arm, q)]
    x = np.array([q[j] for j in names])
    pose.set(q)
    z_shoulder = pose.anchor(arm.joints[0])[2]
    x_last = pose.anchor(arm.joints[-1])[0]

    def residual(v: np.ndarray) -> np.ndarray:
        qq = dict(q)
        qq.update(zip(names, v))
        pose.set(qq)
        pe, pl = pose.anchor(elbow), pose.anchor(arm.joints[-1])
        return np.array([pe[2] - z_shoulder, pl[2] - z_shoulder, pl[0] - x_last])

    for _ in range(100):  # Levenberg-Marquardt with a numerical Jacobian
        r = residual(x)
        J = np.stack([(residual(x + e) - r) / 1e-7 for e in np.eye(2) * 1e-7], axis=1)
        step = np.linalg.solve(J.T @ J + 1e-9 * np.eye(2), -J.T @ r)
        x = x + step
        if np.linalg.norm(step) < 1e-12:
            break
    out = {}
    for j, v in zip(names, x):
        if pose.m.jnt_limited[j]:
            v = float(np.clip(v, *pose.m.jnt_range[j]))
        out[j] = round_in_range(pose.m, j, v)
    return out


def skeleton_joint_name(robot_joint: str) -> str:
    """``left_shoulder_pitch_joint`` -> ``LeftShoulderPitch``; ``torso/joint_1`` -> ``TorsoJoint1``."""
    words = [w for w in re.split(r"[^0-9A-Za-z]+", robot_joint) if w]
    if len(words) > 1 and words[-1].lower() == "joint":
        words = words[:-1]
    return "".join(w[:1].upper() + w[1:] for w in words) or "Joint"


@dataclass
class GeneratedSkeleton:
    """What :func:`intermediate_skeleton` derives: the robot.yaml block and the frames."""

    block: dict                  # the ``intermediate_skeleton`` mapping of robot.yaml
    frames: dict[str, dict]      # robot.yaml ``frames``: name -> {body, pos}
    notes: list[str]             # what a person should confirm


def _unit_axis_closest(R: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The body axis (+-x, +-y, +-z, in world coordinates) closest to ``direction``."""
    cols = [s * R[:, k] for k in range(3) for s in (1.0, -1.0)]
    return max(cols, key=lambda c: float(c @ direction))


def _fmt(v, nd: int = 4) -> list[float]:
    return [0.0 if abs(x) < 0.5 * 10**-nd else round(float(x), nd) for x in v]


def intermediate_skeleton(model, plan: BodyPlan, tpose: dict[int, float], legs: "LegDraft | None" = None) -> GeneratedSkeleton:
    """The intermediate skeleton block, the named frames and the notes (model at ``tpose``);
    with ``legs``, the leg chains, the foot ends and the leg frames too."""
    import mujoco

    pose = Pose(model)
    pose.set(tpose)
    M = AXES_FROM_ROBOT
    jname = lambda j: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
    bname = lambda b: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
    notes: list[str] = []
    joints: list[dict] = []   # name, parent, p (world m), robot_joint, axis, end_effector
    used_names: set[str] = set()

    def add(name, parent, p, joint=None, end_effector=None):
        base, k = name, 2
        while name in used_names:
            name, k = f"{base}{k}", k + 1
        used_names.add(name)
        axis = None
        if joint is not None:
            a = M @ pose.axis(joint)
            a = np.round(a / np.linalg.norm(a), 6)
            axis = a / np.linalg.norm(a)
        joints.append(dict(name=name, parent=parent, p=np.asarray(p, float), joint=joint, axis=axis, ee=end_effector))
        return name

    def add_chain(chain: Chain, parent: str) -> tuple[str, list[str]]:
        names = []
        for j in chain.joints:
            parent = add(skeleton_joint_name(jname(j)), parent, pose.anchor(j), j)
            names.append(parent)
        return parent, names

    root = add("Root", None, pose.body_pos(plan.base_body))
    parent, waist_names = add_chain(plan.waist, root)
    shoulders = {s: pose.anchor(a.joints[0]) for s, a in plan.arms.items()}
    chest_p = 0.5 * (shoulders["left"] + shoulders["right"])
    half_width = 0.5 * float(np.linalg.norm(shoulders["left"] - shoulders["right"]))
    chest = add("Chest", parent, chest_p)
    # head
    head_last, head_names = add_chain(plan.head, chest)
    if plan.head.joints:
        anchors = [pose.anchor(j) for j in plan.head.joints]
        seg = [np.linalg.norm(b - a) for a, b in zip([chest_p] + anchors[:-1], anchors)]
        length = seg[-1] if seg[-1] > 0.01 else max(seg)
        head_end_p = anchors[-1] + length * np.array([0.0, 0.0, 1.0])
        head_frame_body = plan.head.end_body
    elif plan.head_body is not None:
        head_end_p = pose.body_pos(plan.head_body)
        head_frame_body = plan.chest_body
        notes.append(f"no head joint: the head end is body {bname(plan.head_body)!r}, fixed to the chest")
    else:
        head_end_p = chest_p + np.array([0.0, 0.0, half_width])
        head_frame_body = plan.chest_body
        notes.append("no head joint or head body: the head end is put half a shoulder width above the chest")
    add("HeadEnd", head_last, head_end_p, end_effector="head")
    # arms
    arm_names: dict[str, list[str]] = {}
    hand_p: dict[str, np.ndarray] = {}
    wrist_p: dict[str, np.ndarray] = {}
    elbows: dict[str, int] = {}
    wrists: dict[str, int | None] = {}
    for side, arm in plan.arms.items():
        last, names = add_chain(arm, chest)
        arm_names[side] = names
        anchors = [pose.anchor(j) for j in arm.joints]
        k_elbow = elbow_index(pose, arm, tpose)  # leaves the pose at the T-pose
        k_wrist = _wrist_index(pose, arm, k_elbow)
        elbows[side], wrists[side] = k_elbow, k_wrist
        upper = float(np.linalg.norm(anchors[k_elbow] - anchors[0]))
        direction = anchors[-1] - anchors[0]
        direction /= np.linalg.norm(direction)
        a = _unit_axis_closest(pose.body_rot(arm.end_body), direction)
        if k_wrist is not None:  # one wrist segment beyond the last hinge, at most a quarter of the upper arm
            length = 0.0
            for p in reversed(anchors[:-1]):
                length = float(np.linalg.norm(anchors[-1] - p))
                if length > 0.01:
                    break
            hand_p[side] = anchors[-1] + min(length, 0.25 * upper) * a
            wrist_p[side] = anchors[k_wrist]
        else:  # no wrist hinge: the hand end is the far end of the forearm body
            wrist_p[side] = _far_end(model, pose, arm.end_body, anchors[-1], direction, upper)
            hand_p[side] = wrist_p[side]
            notes.append(f"the {side} arm has no wrist hinge: its hand end is the far end of the forearm body")
        add(f"{side.capitalize()}HandEnd", last, hand_p[side], end_effector=f"{side}_hand")
    leg_names: dict[str, list[str]] = {}
    for side in SIDES if legs is not None else ():
        parts, sole = legs.parts[side], legs.soles[side]
        _, names = add_chain(parts.chain, root)
        leg_names[side] = names
        foot_parent = names[(parts.toe if parts.toe is not None else len(names)) - 1]
        sole_p = pose.body_pos(sole.body) + pose.body_rot(sole.body) @ sole.centre
        add(f"{side.capitalize()}FootEnd", foot_parent, sole_p, end_effector=f"{side}_foot")

    # the block
    pos = {j["name"]: j["p"] for j in joints}
    out_joints = []
    for j in joints:
        off = (M @ j["p"]) * 100.0 if j["parent"] is None else (M @ (j["p"] - pos[j["parent"]])) * 100.0
        item = {"name": j["name"]}
        if j["parent"] is not None:
            item["parent"] = j["parent"]
        item["offset"] = _fmt(off)
        if j["joint"] is not None:
            item.update(robot_joint=jname(j["joint"]), axis=_fmt(j["axis"], 6), sign=1)
        if j["ee"] is not None:
            item["end_effector"] = j["ee"]
        out_joints.append(item)
    roles = {"pelvis": root, "chest": chest}
    if waist_names:
        roles["spine"] = waist_names[0]
    if head_names:
        roles["neck"] = head_names[0]
        roles["head"] = head_names[-1]
    else:
        roles["head"] = "HeadEnd"
    for side, arm in plan.arms.items():
        names = arm_names[side]
        k_elbow, k_wrist = elbows[side], wrists[side]
        roles[f"{side}_shoulder"] = names[0]
        roles[f"{side}_upper_arm"] = names[min(1, k_elbow - 1)] if k_elbow > 1 else names[0]
        roles[f"{side}_forearm"] = names[k_elbow]
        roles[f"{side}_hand"] = names[k_wrist] if k_wrist is not None else f"{side.capitalize()}HandEnd"
    for side, names in leg_names.items():
        parts = legs.parts[side]
        roles[f"{side}_upper_leg"] = names[0]
        roles[f"{side}_lower_leg"] = names[parts.knee]
        roles[f"{side}_foot"] = names[parts.ankle]
        if parts.toe is not None:
            roles[f"{side}_toes"] = names[parts.toe]
    block = {
        "units": "cm",
        "axes_from_robot": AXES_FROM_ROBOT.astype(int).tolist(),
        "tpose": {jname(j): round_in_range(model, j, v) for j, v in tpose.items()},
        "joints": out_joints,
        "roles": roles,
    }
    # frames: bodies plus offsets in the body frame (the pose is still the T-pose)

    def local(body: int, p: np.ndarray) -> list[float]:
        return _fmt(pose.body_rot(body).T @ (p - pose.body_pos(body)), 6)

    frames = {"head": {"body": bname(head_frame_body), "pos": local(head_frame_body, head_end_p)}}
    for side, arm in plan.arms.items():
        frames[f"{side}_hand"] = {"body": bname(arm.end_body), "pos": local(arm.end_body, hand_p[side])}
        if wrists[side] is not None:
            frames[f"{side}_wrist"] = {"body": bname(arm.bodies[wrists[side]])}
        else:
            frames[f"{side}_wrist"] = {"body": bname(arm.end_body), "pos": local(arm.end_body, wrist_p[side])}
        frames[f"{side}_elbow"] = {"body": bname(arm.bodies[elbows[side]])}
        frames[f"{side}_shoulder"] = {"body": bname(arm.bodies[0])}
    frames["torso"] = {"body": bname(plan.chest_body), "pos": local(plan.chest_body, chest_p)}
    frames["waist"] = {"body": bname(plan.waist.bodies[0] if plan.waist.joints else plan.base_body)}
    if legs is not None:
        frames.update(_leg_frames(pose, plan, legs, bname, local))
    for f in frames.values():
        if "pos" in f and not any(f["pos"]):
            del f["pos"]
    return GeneratedSkeleton(block, frames, notes)


def _leg_frames(pose: Pose, plan: BodyPlan, legs: "LegDraft", bname, local) -> dict[str, dict]:
    """``pelvis`` (the base body) and per side the hip, knee and ankle (their hinges' anchors on the
    bodies they move) and the foot (the sole's centre on the foot body)."""
    frames = {"pelvis": {"body": bname(plan.base_body)}}
    for side in SIDES:
        parts, sole = legs.parts[side], legs.soles[side]
        ch = parts.chain
        for name, k in (("hip", 0), ("knee", parts.knee), ("ankle", parts.ankle)):
            frames[f"{side}_{name}"] = {"body": bname(ch.bodies[k]), "pos": local(ch.bodies[k], pose.anchor(ch.joints[k]))}
        frames[f"{side}_foot"] = {"body": bname(sole.body), "pos": _fmt(sole.centre, 6)}
    return frames


def _wrist_index(pose: Pose, arm: Chain, k_elbow: int) -> int | None:
    """The first hinge after the elbow that is not a twist about the forearm (None: none)."""
    forearm = pose.anchor(arm.joints[-1]) - pose.anchor(arm.joints[k_elbow])
    if np.linalg.norm(forearm) < 1e-6:
        return None
    forearm /= np.linalg.norm(forearm)
    for k in range(k_elbow + 1, len(arm.joints)):
        if abs(float(pose.axis(arm.joints[k]) @ forearm)) < 0.7:
            return k
    # only twists after the elbow: the first one at the forearm's far end
    upper = float(np.linalg.norm(pose.anchor(arm.joints[k_elbow]) - pose.anchor(arm.joints[0])))
    for k in range(k_elbow + 1, len(arm.joints)):
        if np.linalg.norm(pose.anchor(arm.joints[k]) - pose.anchor(arm.joints[k_elbow])) > 0.5 * upper:
            return k
    return None


def _far_end(model, pose: Pose, body: int, start: np.ndarray, direction: np.ndarray, upper: float) -> np.ndarray:
    """The point of ``body``'s subtree (body origins, geom centres and capsule ends) farthest along
    ``direction`` from ``start``; without any beyond 1 cm, ``start + upper * direction``."""
    sub = KinematicTree(model).subtree(body)
    pts = [pose.body_pos(b) for b in sub if b != body]
    for g in range(model.ngeom):
        if int(model.geom_bodyid[g]) in sub:
            c, R = pose.d.geom_xpos[g], pose.d.geom_xmat[g].reshape(3, 3)
            pts.append(c.copy())
            if int(model.geom_type[g]) in (int(pose.mj.mjtGeom.mjGEOM_CAPSULE), int(pose.mj.mjtGeom.mjGEOM_CYLINDER)):
                pts += [c + R[:, 2] * model.geom_size[g][1], c - R[:, 2] * model.geom_size[g][1]]
    best = max(pts, key=lambda p: float((p - start) @ direction), default=None)
    if best is None or float((best - start) @ direction) < 0.01:
        return start + upper * direction
    return start + float((best - start) @ direction) * direction


def vertical_extent(model, q: dict[int, float], bodies: list[int] | None = None) -> tuple[float, float]:
    """Lowest and highest point (m) of the geoms (of ``bodies``, default all robot bodies) at ``q``."""
    import mujoco

    pose = Pose(model)
    pose.set(q)
    m, d = model, pose.d
    top, bottom = -np.inf, np.inf
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b == 0 or (bodies is not None and b not in bodies):
            continue
        c, R, s, t = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g], m.geom_type[g]
        if t == mujoco.mjtGeom.mjGEOM_BOX:
            h = np.abs(R[2]) @ s
        elif t == mujoco.mjtGeom.mjGEOM_SPHERE:
            h = s[0]
        elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            h = abs(R[2, 2]) * s[1] + s[0]
        elif t == mujoco.mjtGeom.mjGEOM_CYLINDER:
            h = abs(R[2, 2]) * s[1] + np.sqrt(max(0.0, 1 - R[2, 2] ** 2)) * s[0]
        else:  # meshes, ellipsoids: the bounding sphere
            h = m.geom_rbound[g]
        top, bottom = max(top, float(c[2] + h)), min(bottom, float(c[2] - h))
    return bottom, top
