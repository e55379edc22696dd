"""mink's VelocityLimit over a whole frame.

mink's VelocityLimit bounds each QP step by ``v_max * dt``; with several IK
iterations per frame the steps add up, so :class:`FrameVelocityLimit` bounds
the *frame's* total motion instead: ``|q + dq - q_frame_start| <= v_max * frame_dt``.
"""

from __future__ import annotations

from typing import Mapping

import mujoco
import numpy as np
from mink import Configuration, Constraint, VelocityLimit


class FrameVelocityLimit(VelocityLimit):
    """Velocity limit over a whole frame made of several IK iterations."""

    def __init__(self, model: mujoco.MjModel, velocities: Mapping[str, float]):
        super().__init__(model, velocities)
        qadr = []
        for name in velocities:
            j = model.joint(name).id
            qadr.append(model.jnt_qposadr[j])
        self.qpos_indices = np.array(qadr, dtype=int)
        self._start = np.zeros(len(qadr))
        self._budget: np.ndarray | None = None
        self._G = None if self.projection_matrix is None else np.vstack([self.projection_matrix, -self.projection_matrix])

    def start_frame(self, qpos: np.ndarray, frame_dt: float | None, unlimited: np.ndarray | None = None) -> None:
        """Record the frame's starting configuration; ``frame_dt=None`` disables the limit,
        ``unlimited`` (a mask in the limit's joint order) lifts it for some joints."""
        self._start[:] = qpos[self.qpos_indices]
        self._budget = None if frame_dt is None else self.limit * frame_dt
        if self._budget is not None and unlimited is not None:
            self._budget = np.where(unlimited, 1e6, self._budget)

    def compute_qp_inequalities(self, configuration: Configuration, dt: float) -> Constraint:
        del dt  # the budget is per frame, not per QP step
        if self._G is None or self._budget is None:
            return Constraint()
        q = configuration.data.qpos[self.qpos_indices]
        upper = np.maximum(self._start + self._budget - q, 0.0)
        lower = np.maximum(q - (self._start - self._budget), 0.0)
        return Constraint(G=self._G, h=np.concatenate([upper, lower]))
