"""Reading a humanoid's kinematic tree: which hinges are the waist, the head and the arms.

Works on a compiled MuJoCo model at ``q = 0`` and assumes MuJoCo's humanoid convention
(z up, the robot faces +x, its left is +y). Names are not needed: the arms are the highest
pair of mirrored sibling chains (at least three hinges each), the legs the next pair below them
(outside the arms),
the waist the hinges on the path from the base to the arms' common body (the chest body),
the head the hinges of the chest body's other chains. Names only break ties and pick a
fixed head body when the head has no joint.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SIDES = ("left", "right")


@dataclass
class Chain:
    """Hinges in kinematic order (MuJoCo joint ids) and the body each one moves."""

    joints: list[int]
    bodies: list[int]

    @property
    def end_body(self) -> int:
        return self.bodies[-1]


@dataclass
class BodyPlan:
    """The body plan of a humanoid model.

    ``frozen`` are the joints the bundle fixes (fingers, grippers, ball joints, and the legs
    unless they are kept: anything not a waist, head, arm or kept leg hinge). ``keep_legs``: the
    leg hinges are driven (a whole-body bundle on a floating base).
    """

    base_body: int
    chest_body: int
    waist: Chain
    head: Chain
    head_body: int | None      # the body the head end sits on when the head has no hinge
    arms: dict[str, Chain]
    legs: dict[str, Chain] = field(default_factory=dict)
    frozen: list[int] = field(default_factory=list)
    keep_legs: bool = False

    def upper_joints(self) -> list[int]:
        return self.waist.joints + self.head.joints + self.arms["left"].joints + self.arms["right"].joints

    def leg_joints(self) -> list[int]:
        """The kept leg hinges (none unless ``keep_legs``)."""
        return [j for side in SIDES for j in self.legs[side].joints] if self.keep_legs and self.legs else []

    def driven_joints(self) -> list[int]:
        """Every hinge the bundle drives: the upper body's, then the kept legs'."""
        return self.upper_joints() + self.leg_joints()


class ModelTreeError(ValueError):
    """The model's tree does not look like a humanoid upper body."""


class KinematicTree:
    """Parent/child structure, hinges and rest positions of a compiled MuJoCo model."""

    def __init__(self, model):
        import mujoco

        self.m = model
        self.mj = mujoco
        self.data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, self.data)
        self.children: dict[int, list[int]] = {b: [] for b in range(model.nbody)}
        for b in range(1, model.nbody):
            self.children[int(model.body_parentid[b])].append(b)
        self._depth: dict[int, int] = {}
        hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
        self.hinges: dict[int, list[int]] = {b: [] for b in range(model.nbody)}
        for j in range(model.njnt):
            if int(model.jnt_type[j]) == hinge:
                self.hinges[int(model.jnt_bodyid[j])].append(j)

    def name(self, body: int) -> str:
        return self.m.body(body).name

    def joint_name(self, joint: int) -> str:
        return self.m.joint(joint).name

    def pos(self, body: int) -> np.ndarray:
        return self.data.xpos[body].copy()

    def subtree(self, body: int) -> list[int]:
        """``body`` and every body below it."""
        out, stack = [], [body]
        while stack:
            b = stack.pop()
            out.append(b)
            stack.extend(self.children[b])
        return out

    def subtree_hinges(self, body: int) -> int:
        return sum(len(self.hinges[b]) for b in self.subtree(body))

    def subtree_mass(self, body: int) -> float:
        return float(sum(self.m.body_mass[b] for b in self.subtree(body)))

    def depth_hinges(self, body: int) -> int:
        """Most hinges on one path from ``body`` down (without recursion: trees may be deeper than Python's stack)."""
        if body not in self._depth:
            for b in reversed(self.subtree(body)):  # every body after its children
                if b not in self._depth:
                    below = [self._depth[c] for c in self.children[b]]
                    self._depth[b] = len(self.hinges[b]) + (max(below) if below else 0)
        return self._depth[body]

    def path_to_root(self, body: int) -> list[int]:
        out = [body]
        while out[-1] != 0:
            out.append(int(self.m.body_parentid[out[-1]]))
        return out

    def follow_chain(self, body: int) -> Chain:
        """Hinges from ``body`` down, through the one child that carries a chain of hinges. Side
        branches of a single hinge (a gear drive, a one-joint gripper) are left for freezing; it
        stops where several children carry chains (a hand with fingers) or none does."""
        joints, bodies = [], []
        b = body
        while True:
            for j in self.hinges[b]:
                joints.append(j)
                bodies.append(b)
            moving = [c for c in self.children[b] if self.subtree_hinges(c) > 0]
            chains = [c for c in moving if self.depth_hinges(c) >= 2]
            if len(moving) == 1:
                b = moving[0]
            elif len(chains) == 1:
                b = chains[0]
            else:
                return Chain(joints, bodies)


def _mirrored_pairs(tree: KinematicTree) -> list[tuple[int, int, int]]:
    """(parent, left child, right child) for sibling chains of >= 3 hinges mirrored in y."""
    pairs = []
    for b, kids in tree.children.items():
        cands = [c for c in kids if tree.depth_hinges(c) >= 3]
        for i, a in enumerate(cands):
            for c in cands[i + 1:]:
                pa, pc = tree.pos(a) - tree.pos(b), tree.pos(c) - tree.pos(b)
                half = max(abs(pa[1]), abs(pc[1]))
                if half < 1e-3 or pa[1] * pc[1] >= 0:
                    continue
                mirror = np.array([pa[0] - pc[0], pa[1] + pc[1], pa[2] - pc[2]])
                if np.linalg.norm(mirror) > 0.1 * np.linalg.norm(pa) + 1e-3:
                    continue
                if tree.depth_hinges(a) != tree.depth_hinges(c):
                    continue
                left, right = (a, c) if pa[1] > 0 else (c, a)
                pairs.append((b, left, right))
    return pairs


def plan_upper_body(model, keep_legs: bool = False) -> BodyPlan:
    """Find the waist, head, arm and leg chains of a humanoid model (see the module docstring);
    ``keep_legs``: the leg hinges are driven, not frozen (where legs are found)."""
    tree = KinematicTree(model)
    roots = tree.children[0]
    bases = [b for b in roots if tree.subtree_hinges(b) > 0]
    if len(bases) != 1:
        raise ModelTreeError(f"expected one robot body tree under the world, found {len(bases)} with joints")
    base = bases[0]
    pairs = _mirrored_pairs(tree)
    if not pairs:
        raise ModelTreeError("no pair of mirrored arm chains (>= 3 hinges each, left = +y) found")

    def attach_z(p):
        return float(tree.pos(p[1])[2] + tree.pos(p[2])[2]) / 2

    def named(p, words):
        names = (tree.name(p[1]) + tree.name(p[2])).lower()
        return any(w in names for w in words)

    # the arms: prefer arm-like names, then the highest attachment
    pairs.sort(key=lambda p: (named(p, ("arm", "shoulder")) and not named(p, ("leg", "hip")), attach_z(p)), reverse=True)
    chest, left, right = pairs[0]
    arms = {"left": tree.follow_chain(left), "right": tree.follow_chain(right)}
    for side, ch in arms.items():
        if not 3 <= len(ch.joints) <= 8:
            raise ModelTreeError(f"the {side} arm chain has {len(ch.joints)} hinges (supported: 3-8)")
    legs = {}
    for b, l, r in pairs[1:]:
        if attach_z((b, l, r)) < attach_z(pairs[0]) and b not in tree.subtree(left) + tree.subtree(right):
            legs = {"left": tree.follow_chain(l), "right": tree.follow_chain(r)}
            break
    # the waist: hinges on the path from the base down to the chest body (inclusive)
    path = list(reversed(tree.path_to_root(chest)))[1:]  # base ... chest
    if path[0] != base:
        raise ModelTreeError("the arms are not below the robot's base body")
    waist = Chain([j for b in path for j in tree.hinges[b]], [b for b in path for _ in tree.hinges[b]])
    # the head: the chest body's other children that go up (a waist below the arms' body, towards
    # the legs, as where the tree is rooted at the torso, is frozen with the legs)
    z_chest = float(tree.pos(chest)[2])
    reach = float(np.linalg.norm(tree.pos(arms["left"].end_body) - tree.pos(arms["left"].bodies[0])))
    up = lambda c: max(float(tree.pos(b)[2]) for b in tree.subtree(c)) > z_chest + 0.1 * reach
    others = [c for c in tree.children[chest] if c not in (left, right) and up(c)]
    moving = sorted((c for c in others if tree.subtree_hinges(c) > 0), key=lambda c: (-tree.depth_hinges(c), -tree.pos(c)[2]))
    head = tree.follow_chain(moving[0]) if moving else Chain([], [])
    head_body = None
    if not head.joints:
        cand = [b for c in others for b in tree.subtree(c) if "head" in tree.name(b).lower()]
        if cand:
            head_body = max(cand, key=lambda b: tree.pos(b)[2])
    plan = BodyPlan(base_body=base, chest_body=chest, waist=waist, head=head, head_body=head_body,
                    arms=arms, legs=legs, keep_legs=keep_legs and bool(legs))
    used = set(plan.driven_joints())
    free = int(tree.mj.mjtJoint.mjJNT_FREE)
    plan.frozen = sorted(j for j in range(model.njnt) if j not in used and int(model.jnt_type[j]) != free)  # fingers, slides, balls
    return plan
