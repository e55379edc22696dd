"""Hand orientation in the gan: where each hand's rotation lives in the two domains.

Both domains' rest poses are T-poses (the human upper body is re-expressed on one,
the robot's intermediate skeleton is the robot at ``intermediate.tpose``), so a
joint's world rotation in the edge representation *is* its rotation away from the
T-pose. The human hand's rotation is that of the edge leaving its wrist (the
``*_hand`` role joint); the robot hand's is that of the edge leaving the last
driven joint below its wrist role (``LeftWrist2`` on Torobo: joint 7 turns the
hand body). The target for the robot is the human's, carried into the robot
skeleton's axes, exactly what the IK's orientation task asks for
(:class:`retargetkit.retargeting.targets.HandRotations`: the human hand's rotation
from its T-pose turns the robot hand body from its T-pose).

That holds only where the intermediate skeleton reproduces the robot's chain
(:func:`check_hand_bodies` measures it with MuJoCo at random joint values); a
robot whose skeleton does not gets no orientation term, and says why.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HAND_ROLES = ("left_hand", "right_hand")


@dataclass(frozen=True)
class HandEdges:
    """Per hand (``left_hand``, ``right_hand``): the human edge and the robot edge holding its rotation,
    and ``axes`` (3x3) taking the human domain's coordinates to the robot skeleton's."""

    roles: tuple[str, ...]
    human: tuple[int, ...]
    robot: tuple[int, ...]
    robot_joint: tuple[int, ...]  # the robot skeleton joint whose world rotation the edge holds
    axes: np.ndarray
    #: ``(hands, 4)`` per hand ``d = C q_T^-1`` (file axes): the human domain's rest rotation of the hand
    #: (``HumanUpperBody.rest_rotations``) against the profile's T-pose, so that ``W_h d`` is the hand's
    #: rotation from the *profile's* T-pose, as the IK's targets take it (identity where both agree)
    human_rest: np.ndarray


def _body_role(sk, role: str) -> int:
    """The joint of a body role (the wrist), not the end effector tip beyond it."""
    return sk.index(sk.roles[role]) if role in sk.roles else sk.role_index(role)


def _edge_leaving(edges, joint: int) -> int | None:
    return next((k for k, (a, _) in enumerate(edges) if a == joint), None)


def _hand_rotation_joint(dom_r, inter, role: str) -> int:
    """The deepest driven joint of the single chain below the robot skeleton's ``role`` joint."""
    sk = dom_r.skeleton
    j = _body_role(sk, role)
    children = {}
    for c, p in enumerate(sk.parents):
        children.setdefault(p, []).append(c)
    while len(children.get(j, [])) == 1 and inter.robot_joint[children[j][0]] is not None:
        j = children[j][0]
    return j


def _rest_offsets(upper, source, roles) -> np.ndarray:
    """``(hands, 4)``: :attr:`HandEdges.human_rest` of the upper body built from ``source``."""
    from retargetkit.humans.adapter import tpose_rotations
    from retargetkit.kinematics import rotations as rot

    tq = tpose_rotations(source)
    kept = [s for s in upper.source_index if s >= 0]
    out = []
    for role in roles:
        s = upper.source_index[_body_role(upper.skeleton, role)]
        C = np.asarray(upper.rest_rotations[kept.index(s)], dtype=np.float64)
        out.append(rot.multiply(C, rot.conjugate(tq[s])))
    return np.array(out)


def hand_edges(dom_h, dom_r, inter, upper, source) -> HandEdges | None:
    """The hands both domains have (None if neither hand is in both); ``upper``: the human domain's
    :class:`~.human.HumanUpperBody`, built from the skeleton ``source`` (with its profile)."""
    up, forward = upper.up, upper.forward
    roles, hk, rk, rj = [], [], [], []
    for role in HAND_ROLES:
        if not (dom_h.skeleton.has_role(role) and dom_r.skeleton.has_role(role)):
            continue
        h = _edge_leaving(dom_h.edges, _body_role(dom_h.skeleton, role))
        j = _hand_rotation_joint(dom_r, inter, role)
        r = _edge_leaving(dom_r.edges, j)
        if h is None or r is None:
            continue
        roles.append(role)
        hk.append(h)
        rk.append(r)
        rj.append(j)
    if not roles:
        return None
    up, forward = np.asarray(up, dtype=np.float64), np.asarray(forward, dtype=np.float64)
    robot_from_human = np.stack([forward, np.cross(up, forward), up])  # as targets.human_to_robot_axes
    axes = np.asarray(inter.axes_from_robot, dtype=np.float64) @ robot_from_human
    return HandEdges(tuple(roles), tuple(hk), tuple(rk), tuple(rj), axes, _rest_offsets(upper, source, roles))


def check_hand_bodies(robot, edges: HandEdges, world_rotations, trials: int = 8,
                      tol_deg: float = 1.0, seed: int = 0) -> str:
    """"ok" if the robot's hand bodies turn as the skeleton's hand joints do (MuJoCo at random joint
    values within the ranges, every hand within ``tol_deg``), else why not.

    ``world_rotations(q)``: the robot skeleton's per-joint world rotations ``(J, 3, 3)`` for joint
    values ``q`` (:meth:`.stream_refine.SkeletonFK.world_rotations`)."""
    kin = robot.kinematics
    A = np.asarray(robot.intermediate.axes_from_robot, dtype=np.float64)
    bodies = {}
    for role in edges.roles:
        frame = robot.end_effectors.get(role)
        if frame is None or frame not in robot.frames:
            return f"robot {robot.name} has no {role} end effector frame"
        bodies[role] = kin.body_id(robot.frames[frame].body)
    q_t = robot.q_from_mapping(robot.intermediate.tpose)
    kin.set_q(q_t)
    rest = {r: kin.data.xmat[b].reshape(3, 3).copy() for r, b in bodies.items()}
    rng = np.random.default_rng(seed)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    worst = 0.0
    for _ in range(trials):
        q = rng.uniform(lo, hi)
        kin.set_q(q)
        G = world_rotations(q)
        for role, j in zip(edges.roles, edges.robot_joint):
            want = A.T @ G[j] @ A @ rest[role]
            got = kin.data.xmat[bodies[role]].reshape(3, 3)
            cos = np.clip((np.trace(want.T @ got) - 1.0) / 2.0, -1.0, 1.0)
            worst = max(worst, float(np.degrees(np.arccos(cos))))
    if worst > tol_deg:
        return (f"robot {robot.name}: its intermediate skeleton does not turn the hand bodies as MuJoCo does "
                f"({worst:.1f} deg apart at random joint values)")
    return "ok"




def hand_terms(setup, robot, source) -> tuple[HandEdges | None, str]:
    """The hands the orientation terms can use, and "ok" or why there are none. ``source``: the
    skeleton (with its profile) the model's human upper body was built from; its profile's T-pose
    anchors the hand orientations, as for the IK (where that T-pose is not one, there is no term)."""
    from retargetkit.retargeting.targets import TargetBuilder

    from .stream_refine import SkeletonFK

    status = TargetBuilder(robot, source).hands.status
    if status != "ok":
        return None, status
    edges = hand_edges(setup.dom_h, setup.dom_r, robot.intermediate, setup.upper, source)
    if edges is None:
        return None, "no hand in both skeletons"
    status = check_hand_bodies(robot, edges, SkeletonFK(robot).world_rotations)
    return (edges if status == "ok" else None), status


class TorchHands:
    """The hand orientation term in torch, for the trainer and the offline refinement.

    ``targets(q_h)``: the human hands' rotations from the profile's T-pose, in the robot skeleton's
    axes, from human edge quaternions ``(B, T, E, 4)``; ``robot(q_r)``: the robot hands' from robot
    edge quaternions; ``cost(a, b)``: ``1 - <a, b>^2`` per frame ``(B, T)``, averaged over the hands
    (``sin^2`` of half the angle: 0 when equal, 1 at 180 degrees)."""

    def __init__(self, setup, edges: HandEdges):
        import torch

        from retargetkit.kinematics import rotations as rot

        dev = setup.device
        self.setup = setup
        c = torch.as_tensor(rot.from_matrix(edges.axes), dtype=torch.float32, device=dev)
        self.c, self.c_inv = c, c * torch.tensor([1.0, -1.0, -1.0, -1.0], device=dev)
        self.rest = torch.as_tensor(edges.human_rest, dtype=torch.float32, device=dev)
        self.human_edge = torch.tensor(edges.human, device=dev)
        self.robot_edge = torch.tensor(edges.robot, device=dev)

    def targets(self, q_h):
        from .domain import _qmul

        w = _qmul(self.setup.kin["h"].fk_world(q_h)[1][:, :, self.human_edge], self.rest.expand(*q_h.shape[:2], -1, -1))
        return _qmul(_qmul(self.c.expand_as(w), w), self.c_inv.expand_as(w))

    def robot(self, q_r):
        return self.setup.kin["r"].fk_world(q_r)[1][:, :, self.robot_edge]

    @staticmethod
    def cost(a, b):
        return (1.0 - (a * b).sum(-1).pow(2)).mean(-1)


__all__ = ["HandEdges", "TorchHands", "hand_edges", "hand_terms", "check_hand_bodies", "HAND_ROLES"]
