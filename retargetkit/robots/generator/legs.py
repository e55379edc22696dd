"""The legs of a whole-body bundle: hip, knee, ankle and toe hinges of each leg chain, and the soles.

* **Knee.** The leg hinge (after the first) whose axis is lateral (within 25 deg of the world y
  axis) and whose anchor sits mid-leg (a third to two thirds of the way from the hip's anchor
  down to the leg's lowest body), the one nearest the middle; where no hinge is both, the hinge
  that changes the hip-to-ankle distance most. A leg without a hinge below its knee is not drafted
  (the upper body is). The **ankle** is the next hinge; a later hinge
  with a lateral axis whose anchor is forward of the ankle by more than 15 % of the leg's length
  is a **toe**.
* **Foot body.** The body of the last ankle hinge (before a toe). Its **sole** is the bounding box,
  in that body's frame, of the collision geometry of the foot (the body and the bodies welded below
  it): centred in x and y, on the box's underside, ``length`` along the body's x, ``width`` along
  its y. A foot without collision geometry gets a sole drafted from the leg's length (35 % of it
  long, 40 % of that wide, a quarter of its length ahead of the ankle, a tenth of the leg below it)
  and a box on it.
* **Flat feet.** Where a foot body is tilted at the legs' neutral pose, the ankle hinges are set so
  that it is level (its z axis vertical); the home and T-pose use those values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retargetkit.robots.generator.skeleton import Pose, elbow_index, neutral, round_in_range
from retargetkit.robots.generator.tree import SIDES, Chain, KinematicTree, ModelTreeError

LATERAL_COS = float(np.cos(np.radians(25.0)))
TOE_REACH = 0.15       # x leg length: a toe hinge's anchor is at least this far ahead of the ankle
NO_GEOM_LENGTH = 0.35  # x leg length: the sole of a foot without collision geometry
NO_GEOM_WIDTH = 0.4    # x sole length
FLAT_DEG = 0.5         # a foot tilted more than this at the neutral pose is levelled by its ankle


@dataclass
class LegParts:
    """Indices into ``chain.joints`` of a leg's knee, first ankle hinge and toe (None: no toe), and
    the body that carries the sole."""

    chain: Chain
    knee: int
    ankle: int
    toe: int | None
    foot_body: int

    @property
    def leg_joints(self) -> list[int]:
        """The hinges from the hip to the ankle (the toe excluded): robot.yaml's ``legs``."""
        return self.chain.joints[:self.toe] if self.toe is not None else list(self.chain.joints)

    @property
    def ankle_joints(self) -> list[int]:
        """The hinges from the ankle to the foot body (the toe excluded)."""
        end = self.toe if self.toe is not None else len(self.chain.joints)
        return self.chain.joints[self.ankle:end]


@dataclass
class SoleDraft:
    """A sole: its centre on the underside, in the foot body's frame (m), and its size (length along
    the body's x, width along its y, m); ``from_geometry``: read from the foot's collision geoms."""

    side: str
    body: int
    centre: np.ndarray
    size: tuple[float, float]
    from_geometry: bool

    def corners(self) -> np.ndarray:
        """``(4, 3)`` corners in the foot body's frame."""
        hl, hw = self.size[0] / 2, self.size[1] / 2
        return self.centre + np.array([[hl, hw, 0.0], [hl, -hw, 0.0], [-hl, hw, 0.0], [-hl, -hw, 0.0]])


def _lateral(pose: Pose, joint: int) -> bool:
    return abs(float(pose.axis(joint)[1])) >= LATERAL_COS


def leg_length(pose: Pose, leg: Chain) -> float:
    """Hip anchor to last leg anchor (m) at the current pose."""
    return float(np.linalg.norm(pose.anchor(leg.joints[-1]) - pose.anchor(leg.joints[0])))


def find_knee(pose: Pose, leg: Chain, q: dict[int, float]) -> int:
    """The knee's index in ``leg.joints`` (see the module docstring); the pose is left at ``q``."""
    pose.set(q)
    z_hip = pose.anchor(leg.joints[0])[2]
    z_end = min(pose.body_pos(b)[2] for b in KinematicTree(pose.m).subtree(leg.bodies[0]))  # the foot's lowest body
    drop = z_hip - z_end
    if drop <= 1e-6:
        raise ModelTreeError("a leg chain does not go down from the hip")
    mid = []
    for k in range(1, len(leg.joints)):
        f = (z_hip - pose.anchor(leg.joints[k])[2]) / drop
        if 1 / 3 <= f <= 2 / 3 and _lateral(pose, leg.joints[k]):
            mid.append((abs(f - 0.5), k))
    if mid:
        return min(mid)[1]
    return elbow_index(pose, leg, q)


def _toe_index(pose: Pose, leg: Chain, ankle: int, length: float) -> int | None:
    a = pose.anchor(leg.joints[ankle])
    for k in range(ankle + 1, len(leg.joints)):
        ahead = pose.anchor(leg.joints[k]) - a
        if _lateral(pose, leg.joints[k]) and float(np.hypot(ahead[0], ahead[1])) > TOE_REACH * length:
            return k
    return None


def leg_parts(pose: Pose, leg: Chain, q: dict[int, float]) -> LegParts:
    """Knee, ankle, toe and foot body of a leg chain (at least three hinges) at the pose ``q``."""
    if len(leg.joints) < 3:
        raise ModelTreeError(f"a leg chain has {len(leg.joints)} hinges (at least 3: hip, knee, ankle)")
    knee = find_knee(pose, leg, q)
    if knee >= len(leg.joints) - 1:
        raise ModelTreeError("a leg chain has no hinge below the knee, no ankle")
    ankle = knee + 1
    pose.set(q)
    toe = _toe_index(pose, leg, ankle, leg_length(pose, leg))
    foot = leg.bodies[(toe if toe is not None else len(leg.joints)) - 1]
    return LegParts(leg, knee, ankle, toe, foot)


def foot_geoms(model, body: int) -> list[int]:
    """Collision geoms of ``body`` and of the bodies welded below it (no joint between)."""
    tree = KinematicTree(model)
    bodies, stack = [], [body]
    while stack:
        b = stack.pop()
        bodies.append(b)
        stack.extend(c for c in tree.children[b] if model.body_jntnum[c] == 0)
    return [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies
            and (model.geom_contype[g] or model.geom_conaffinity[g])]


def _geom_box_in_body(model, pose: Pose, geom: int, body: int) -> np.ndarray:
    """``(8, 3)`` corners of the geom's bounding box in ``body``'s frame."""
    c, h = model.geom_aabb[geom, :3], model.geom_aabb[geom, 3:]
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    local = c + signs * h
    world = pose.d.geom_xpos[geom] + local @ pose.d.geom_xmat[geom].reshape(3, 3).T
    return (world - pose.body_pos(body)) @ pose.body_rot(body)


def draft_sole(model, pose: Pose, side: str, parts: LegParts, q: dict[int, float]) -> SoleDraft:
    """The sole of ``parts.foot_body`` at the pose ``q`` (see the module docstring)."""
    pose.set(q)
    body = parts.foot_body
    geoms = foot_geoms(model, body)
    if geoms:
        pts = np.concatenate([_geom_box_in_body(model, pose, g, body) for g in geoms])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
        return SoleDraft(side, body, centre, (float(hi[0] - lo[0]), float(hi[1] - lo[1])), True)
    leg = leg_length(pose, parts.chain)
    length = NO_GEOM_LENGTH * leg
    world = pose.anchor(parts.chain.joints[parts.ankle]) + np.array([0.25 * length, 0.0, -0.1 * leg])
    centre = pose.body_rot(body).T @ (world - pose.body_pos(body))
    return SoleDraft(side, body, centre, (length, NO_GEOM_WIDTH * length), False)


def add_sole_box(spec, model, sole: SoleDraft, height: float, rgba=(0.7, 0.7, 0.75, 1.0)) -> None:
    """A box on the sole's body: the sole's footprint, ``height`` (m) up from its underside."""
    import mujoco

    g = spec.body(model.body(sole.body).name).add_geom()
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = [sole.size[0] / 2, sole.size[1] / 2, height / 2]
    g.pos = (sole.centre + np.array([0.0, 0.0, height / 2])).tolist()
    g.rgba = rgba


def sole_corners_world(pose: Pose, sole: SoleDraft) -> np.ndarray:
    """``(4, 3)`` world corners of the sole at the pose last set."""
    return pose.body_pos(sole.body) + sole.corners() @ pose.body_rot(sole.body).T


def tilt_deg(pose: Pose, body: int) -> float:
    """Angle (deg) between ``body``'s z axis and the world's at the pose last set."""
    return float(np.degrees(np.arccos(np.clip(pose.body_rot(body)[2, 2], -1.0, 1.0))))


def level_foot(pose: Pose, parts: LegParts, q: dict[int, float]) -> dict[int, float]:
    """Ankle hinge values (joint id -> rad, in range) that level the foot body, from ``q``."""
    joints = parts.ankle_joints
    m = pose.m
    x = np.array([q.get(j, 0.0) for j in joints])

    def residual(v: np.ndarray) -> np.ndarray:
        qq = dict(q)
        qq.update(zip(joints, v))
        pose.set(qq)
        return pose.body_rot(parts.foot_body)[2, :2].copy()  # world z in the body frame: (0, 0, 1) when level

    for _ in range(50):
        r = residual(x)
        J = np.stack([(residual(x + e) - r) / 1e-7 for e in np.eye(len(joints)) * 1e-7], axis=1)
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        x = x + step
        for i, j in enumerate(joints):
            if m.jnt_limited[j]:
                x[i] = float(np.clip(x[i], *m.jnt_range[j]))
        if np.linalg.norm(step) < 1e-10:
            break
    return {j: round_in_range(m, j, v, 6) for j, v in zip(joints, x)}


@dataclass
class LegDraft:
    """The legs of a whole-body draft: parts and sole per side, the legs' home values (joint id ->
    rad: neutral, ankles levelling tilted feet) and what to confirm."""

    parts: dict[str, LegParts]
    soles: dict[str, SoleDraft]
    home: dict[int, float]
    notes: list[str]


def draft_legs(model, legs: dict[str, Chain]) -> LegDraft:
    """Parts, home values and soles of both legs (the model's reference pose elsewhere)."""
    pose = Pose(model)
    home = {j: neutral(model, j) for side in SIDES for j in legs[side].joints}
    parts = {side: leg_parts(pose, legs[side], home) for side in SIDES}
    notes: list[str] = []
    for side, p in parts.items():
        pose.set(home)
        tilt = tilt_deg(pose, p.foot_body)
        if tilt > FLAT_DEG:
            home.update(level_foot(pose, p, home))
            pose.set(home)
            notes.append(f"the {side} foot is tilted {tilt:.1f} deg at the legs' neutral pose: its ankle levels it at home "
                         f"({tilt_deg(pose, p.foot_body):.2f} deg left)")
    soles = {side: draft_sole(model, pose, side, parts[side], home) for side in SIDES}
    for side, s in soles.items():
        if not s.from_geometry:
            notes.append(f"the {side} foot has no collision geometry: its sole ({s.size[0]:.3f} x {s.size[1]:.3f} m) "
                         "is drafted from the leg's length, with a box on it (confirm the sole)")
    return LegDraft(parts, soles, home, notes)


def sole_box_height(model, parts: LegParts, sole: SoleDraft, q: dict[int, float]) -> float:
    """Half the ankle's height above the sole at ``q`` (at least 1 cm): the box of a foot without geometry."""
    pose = Pose(model)
    pose.set(q)
    ankle_z = float(pose.anchor(parts.chain.joints[parts.ankle])[2])
    return max(0.01, 0.5 * (ankle_z - float(sole_corners_world(pose, sole)[:, 2].mean())))
