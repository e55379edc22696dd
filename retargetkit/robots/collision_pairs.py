"""Which robot body pairs must be kept apart (self-collision), from the MJCF.

Shared by every retargeter that avoids self-collision (the IK back ends, the
GAN's refinement): every pair of bodies with collidable geoms
(``contype``/``conaffinity`` compatible) that can move relative to each other,
minus the pairs MuJoCo itself never collides (same weld, parent-child,
``<exclude>``), minus the pairs already in contact at the robot's home pose or
its T-pose (neighbours that overlap by design), minus the pairs whose bounding
spheres never come near each other over random joint configurations (a
fixed-seed sample of the joint ranges: such pairs cannot collide in practice
and only cost solver time).

:class:`CollisionGuard` checks joint vectors against those pairs with
MuJoCo's exact signed distances; the IK back ends use it as a last guard and
the safety filter on every command.
"""

from __future__ import annotations

import mujoco
import numpy as np

from retargetkit.robots.bundle import RobotBundle


def collidable_geoms(model: mujoco.MjModel) -> dict[int, list[int]]:
    """Body id -> ids of its geoms that take part in collisions (world geoms excluded)."""
    out: dict[int, list[int]] = {}
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if b == 0 or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        out.setdefault(b, []).append(g)
    return out


def _excluded(model: mujoco.MjModel) -> set[tuple[int, int]]:
    out = set()
    for i in range(model.nexclude):
        sig = int(model.exclude_signature[i])
        a, b = sig >> 16, sig & 0xFFFF
        out.add((min(a, b), max(a, b)))
    return out


def _compatible(model: mujoco.MjModel, g1: int, g2: int) -> bool:
    return bool(model.geom_contype[g1] & model.geom_conaffinity[g2] or model.geom_contype[g2] & model.geom_conaffinity[g1])


def collision_body_pairs(model: mujoco.MjModel, bundle: RobotBundle, qadr: np.ndarray,
                         clearance: float = 0.0, samples: int = 2000, near: float = 0.05,
                         seed: int = 0) -> list[tuple[str, str]]:
    """Body-name pairs to keep apart (see the module docstring)."""
    geoms = collidable_geoms(model)
    weld = model.body_weldid
    parent = model.body_parentid
    excluded = _excluded(model)
    dists = []
    for q in (bundle.home, bundle.q_from_mapping(bundle.intermediate.tpose)):
        data = mujoco.MjData(model)
        data.qpos[qadr] = np.clip(q, bundle.joint_ranges[:, 0], bundle.joint_ranges[:, 1])
        mujoco.mj_kinematics(model, data)
        dists.append(data)
    bodies = sorted(geoms)
    fromto = np.zeros(6)
    pairs = []
    for i, a in enumerate(bodies):
        for b in bodies[i + 1:]:
            wa, wb = int(weld[a]), int(weld[b])
            if wa == wb or int(weld[parent[wa]]) == wb or int(weld[parent[wb]]) == wa:
                continue
            if (min(a, b), max(a, b)) in excluded or (min(wa, wb), max(wa, wb)) in excluded:
                continue
            gp = [(g1, g2) for g1 in geoms[a] for g2 in geoms[b] if _compatible(model, g1, g2)]
            if not gp:
                continue
            touching = False
            for d in dists:
                for g1, g2 in gp:
                    if mujoco.mj_geomDistance(model, d, g1, g2, clearance + 0.01, fromto) <= clearance:
                        touching = True
                        break
                if touching:
                    break
            if not touching:
                pairs.append((b, a, gp))
    return [(model.body(b).name, model.body(a).name) for b, a, _ in _ever_near(model, bundle, qadr, pairs, samples, near, seed)]


def _ever_near(model, bundle, qadr, pairs, samples: int, near: float, seed: int):
    """The pairs whose geoms' bounding spheres come within ``near`` in some sampled configuration."""
    if not pairs or samples <= 0:
        return pairs
    g1 = np.array([g for _, _, gp in pairs for g, _ in gp])
    g2 = np.array([g for _, _, gp in pairs for _, g in gp])
    owner = np.array([k for k, (_, _, gp) in enumerate(pairs) for _ in gp])
    reach = model.geom_rbound[g1] + model.geom_rbound[g2] + near
    rng = np.random.default_rng(seed)
    lo, hi = bundle.joint_ranges[:, 0], bundle.joint_ranges[:, 1]
    data = mujoco.MjData(model)
    hit = np.zeros(len(pairs), dtype=bool)
    for _ in range(samples):
        data.qpos[qadr] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(model, data)
        d = np.linalg.norm(data.geom_xpos[g1] - data.geom_xpos[g2], axis=1)
        hit[owner[d <= reach]] = True
        if hit.all():
            break
    return [p for p, h in zip(pairs, hit) if h]


class CollisionGuard:
    """Smallest signed distance between the kept-apart body pairs, and steps shortened to respect it.

    :meth:`backtrack` shortens a step ``q_prev -> q`` (halving it up to
    ``halvings`` times, else no step at all) until no pair is nearer than
    ``margin``, or than it already was at ``q_prev`` when that was nearer. A
    shortened step stays inside the joint ranges and any velocity box, since
    both are convex and contain both ends.
    """

    def __init__(self, model: mujoco.MjModel, bundle: RobotBundle, body_pairs: list[tuple[str, str]],
                 qadr: np.ndarray, halvings: int = 5):
        self.model = model
        self.data = mujoco.MjData(model)
        self.qadr = np.asarray(qadr, dtype=int)
        pairs = [(a, b) for ga, gb in geom_pairs(model, body_pairs) for a in ga for b in gb
                 if _compatible(model, a, b)]
        self.g1 = np.array([a for a, _ in pairs], dtype=int)
        self.g2 = np.array([b for _, b in pairs], dtype=int)
        self.reach = model.geom_rbound[self.g1] + model.geom_rbound[self.g2]
        self.halvings = halvings
        self._fromto = np.zeros(6)
        self.backtracks = 0
        self._last: tuple[np.ndarray, float, float] | None = None  # (q, min distance, cap) of the last accepted step

    @classmethod
    def for_robot(cls, bundle: RobotBundle, margin: float = 0.0, halvings: int = 5) -> "CollisionGuard":
        """A guard on its own MuJoCo model of ``bundle``, for the IK's pairs at clearance ``margin``."""
        model = mujoco.MjModel.from_xml_path(str(bundle.model_path))
        qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in bundle.joint_names], dtype=int)
        return cls(model, bundle, collision_body_pairs(model, bundle, qadr, clearance=margin), qadr, halvings)

    @property
    def n_pairs(self) -> int:
        return len(self.g1)

    def min_distance(self, q: np.ndarray, cap: float = 0.0) -> float:
        """Smallest signed distance (m) over the pairs at ``q``, capped at ``cap`` (pairs farther count as ``cap``)."""
        d = self.data
        d.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, d)
        near = np.linalg.norm(d.geom_xpos[self.g1] - d.geom_xpos[self.g2], axis=1) <= self.reach + max(cap, 0.0)
        best = cap
        for a, b in zip(self.g1[near], self.g2[near]):
            best = min(best, mujoco.mj_geomDistance(self.model, d, int(a), int(b), max(cap, 0.0), self._fromto))
        return best

    def backtrack(self, q_prev: np.ndarray, q: np.ndarray, tol: float = 0.0, margin: float = 0.0) -> np.ndarray:
        """``q``, or the longest halved step from ``q_prev`` towards it that keeps the pairs ``margin`` apart."""
        if len(self.g1) == 0:
            return q
        last = self._last
        if last is not None and last[2] == margin and np.array_equal(last[0], q_prev):
            d_prev = last[1]
        else:
            d_prev = self.min_distance(q_prev, margin)
        floor = min(d_prev, margin) - tol
        d = self.min_distance(q, margin)
        if d < floor:
            self.backtracks += 1
            step = q - q_prev
            alpha = 1.0
            q, d = np.array(q_prev, dtype=np.float64), d_prev
            for _ in range(self.halvings):
                alpha *= 0.5
                cand = q_prev + alpha * step
                dc = self.min_distance(cand, margin)
                if dc >= floor:
                    q, d = cand, dc
                    break
        self._last = (np.array(q, dtype=np.float64), d, margin)
        return q


def geom_pairs(model: mujoco.MjModel, body_pairs: list[tuple[str, str]]) -> list[tuple[list[int], list[int]]]:
    """mink collision pairs (geom-id groups) for body pairs."""
    geoms = collidable_geoms(model)
    return [(geoms[model.body(a).id], geoms[model.body(b).id]) for a, b in body_pairs]
