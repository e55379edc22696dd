"""mink's self-collision limit and the per-frame collision guard of both IK back ends.

Both back ends avoid the same body pairs, chosen by the core's
:mod:`retargetkit.collisions` (re-exported here).
"""

from __future__ import annotations

import mujoco
import numpy as np

from retargetkit.collisions import _compatible, collidable_geoms, collision_body_pairs, geom_pairs  # noqa: F401
from retargetkit.robot import RobotBundle


def collision_limit(model: mujoco.MjModel, body_pairs: list[tuple[str, str]], margin: float, distance: float,
                    gain: float = 0.85):
    """mink's CollisionAvoidanceLimit for body pairs: ``n^T J dq <= gain (d - margin)`` for pairs nearer than ``distance``.

    Two changes to mink's limit: only the rows of near pairs are handed to
    the QP (mink returns one row per geom pair, far ones with an infinite
    bound), and the rows are linearised once per frame: call
    ``start_frame()`` before a frame's first iteration; later iterations
    reuse the rows, shifted by how far the joints have moved since
    (``G (q + dq - q0) <= h0``), which saves most of the distance queries.
    """
    import mink

    class FrameCollisionLimit(mink.CollisionAvoidanceLimit):
        _cached = None

        def start_frame(self) -> None:
            self._cached = None

        def compute_qp_inequalities(self, configuration, dt):
            dofs = configuration.data.qpos  # hinge/slide models: qpos and dofs coincide (nq == nv)
            if self._cached is None:
                c = super().compute_qp_inequalities(configuration, dt)
                if c.G is None or not np.isfinite(c.h).any():
                    self._cached = (None, None, None)
                else:
                    active = np.isfinite(c.h)
                    self._cached = (c.G[active], c.h[active], dofs.copy())
            G, h0, q0 = self._cached
            if G is None:
                return mink.Constraint()
            return mink.Constraint(G=G, h=h0 - G @ (dofs - q0))

    if model.nq != model.nv:
        raise ValueError("self-collision avoidance needs a model of hinge and slide joints only (nq == nv)")
    return FrameCollisionLimit(model, geom_pairs(model, body_pairs), gain=gain,
                               minimum_distance_from_collisions=margin,
                               collision_detection_distance=distance)


class CollisionRows:
    """Linearised self-collision rows ``G dq <= h`` (bundle joint columns) at a joint vector, from MuJoCo.

    Used by back ends that are not MuJoCo-based (placo), so that both avoid
    the same pairs with the same distances.
    """

    def __init__(self, model: mujoco.MjModel, bundle: RobotBundle, config):
        import mink

        from .model import joint_addresses

        self.model = model
        self.qadr, self.dofadr = joint_addresses(model, bundle)
        self.pairs = collision_body_pairs(model, bundle, self.qadr, clearance=config.collision_margin)
        self.configuration = mink.Configuration(model)
        self.limit = collision_limit(model, self.pairs, config.collision_margin, config.collision_distance) if self.pairs else None
        self._qpos = model.qpos0.copy()

    def rows(self, q: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``(G, h)`` of the active pairs (None, None when no pair is near)."""
        if self.limit is None:
            return None, None
        self._qpos[self.qadr] = q
        self.configuration.update(self._qpos)
        self.limit.start_frame()
        c = self.limit.compute_qp_inequalities(self.configuration, 1.0)
        if c.G is None:
            return None, None
        return c.G[:, self.dofadr], c.h


class CollisionGuard:
    """Last guard against penetration the linearised constraint missed (box corners turning into contact).

    :meth:`backtrack` shortens a frame's step ``q_prev -> q`` (halving it up to
    ``halvings`` times) until no pair penetrates deeper than it did at
    ``q_prev``; a shortened step stays inside the joint ranges and the
    velocity box, since both are convex and contain both ends.
    """

    def __init__(self, model: mujoco.MjModel, bundle: RobotBundle, body_pairs: list[tuple[str, str]],
                 halvings: int = 5):
        from .model import joint_addresses

        self.model = model
        self.data = mujoco.MjData(model)
        self.qadr, _ = joint_addresses(model, bundle)
        pairs = [(a, b) for ga, gb in geom_pairs(model, body_pairs) for a in ga for b in gb
                 if _compatible(model, a, b)]
        self.g1 = np.array([a for a, _ in pairs], dtype=int)
        self.g2 = np.array([b for _, b in pairs], dtype=int)
        self.reach = model.geom_rbound[self.g1] + model.geom_rbound[self.g2]
        self.halvings = halvings
        self._fromto = np.zeros(6)
        self.backtracks = 0
        self._last: tuple[np.ndarray, float] | None = None  # (q, min distance) of the last accepted step

    def min_distance(self, q: np.ndarray) -> float:
        """Smallest signed distance over the pairs (0.0 when none is in contact range)."""
        d = self.data
        d.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, d)
        near = np.linalg.norm(d.geom_xpos[self.g1] - d.geom_xpos[self.g2], axis=1) <= self.reach
        best = 0.0
        for a, b in zip(self.g1[near], self.g2[near]):
            best = min(best, mujoco.mj_geomDistance(self.model, d, int(a), int(b), 0.0, self._fromto))
        return best

    def backtrack(self, q_prev: np.ndarray, q: np.ndarray, tol: float = 0.0) -> np.ndarray:
        if len(self.g1) == 0:
            return q
        last = self._last
        d_prev = last[1] if last is not None and np.array_equal(last[0], q_prev) else self.min_distance(q_prev)
        floor = min(d_prev, 0.0) - tol
        d = self.min_distance(q)
        if d < floor:
            self.backtracks += 1
            step = q - q_prev
            alpha = 1.0
            q, d = q_prev.copy(), d_prev
            for _ in range(self.halvings):
                alpha *= 0.5
                cand = q_prev + alpha * step
                dc = self.min_distance(cand)
                if dc >= floor:
                    q, d = cand, dc
                    break
        self._last = (q.copy(), d)
        return q
