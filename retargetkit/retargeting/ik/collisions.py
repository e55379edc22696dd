"""mink's self-collision limit and the linearised collision rows of both IK back ends.

Both back ends avoid the same body pairs, chosen by the core's
:mod:`retargetkit.robots.collision_pairs`, whose :class:`CollisionGuard` is their last
guard against penetration.
"""

from __future__ import annotations

import mujoco
import numpy as np

from retargetkit.robots.collision_pairs import collision_body_pairs, geom_pairs
from retargetkit.robots.bundle import RobotBundle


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
            qpos = configuration.data.qpos
            if self._cached is None:
                c = super().compute_qp_inequalities(configuration, dt)
                if c.G is None or not np.isfinite(c.h).any():
                    self._cached = (None, None, None)
                else:
                    active = np.isfinite(c.h)
                    self._cached = (c.G[active], c.h[active], qpos.copy())
            G, h0, q0 = self._cached
            if G is None:
                return mink.Constraint()
            return mink.Constraint(G=G, h=h0 - G @ moved(q0, qpos))

    def moved(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """The dof-space motion from ``q0`` to ``q1`` (qpos and dofs differ for a free joint)."""
        if model.nq == model.nv:
            return q1 - q0
        v = np.zeros(model.nv)
        mujoco.mj_differentiatePos(model, v, 1.0, q0, q1)
        return v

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

        from retargetkit.retargeting.ik.model import joint_addresses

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
