"""mink tasks and limits the retargeter adds to mink's own.

* :class:`SitePositionsTask`: world positions of several sites, stacked in one
  task (3 rows per site, one cost per site). mink's FrameTask regulates a
  full pose in the frame's local coordinates; for a position-only target
  its error is coupled to the (unset) orientation through the SE(3)
  logarithm, so plain world-frame point residuals are used, and stacking
  them saves per-task Python overhead in the QP assembly.
* :class:`FrameVelocityLimit`: mink's VelocityLimit bounds each QP step by
  ``v_max * dt``; with several IK iterations per frame the steps add up, so
  this subclass bounds the *frame's* total motion instead:
  ``|q + dq - q_frame_start| <= v_max * frame_dt``.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import mujoco
import numpy as np
from mink import Configuration, Constraint, Task, VelocityLimit


class SitePositionsTask(Task):
    """Drive sites' world positions to targets: ``e_i = p_site_i - p_target_i`` (rows 3i..3i+2)."""

    def __init__(self, model: mujoco.MjModel, sites: Sequence[str], costs: Sequence[float], gain: float = 1.0,
                 lm_damping: float = 0.0):
        if len(sites) != len(costs):
            raise ValueError("one cost per site")
        self.k = 3 * len(sites)
        super().__init__(cost=np.repeat(np.asarray(costs, dtype=np.float64), 3), gain=gain, lm_damping=lm_damping)
        self.sites = tuple(sites)
        self.site_ids = np.array([model.site(s).id for s in sites], dtype=int)
        self.target = np.zeros((len(sites), 3))
        self._jac = np.zeros((self.k, model.nv))
        self._rows = [self._jac[3 * i:3 * i + 3] for i in range(len(sites))]

    def set_target(self, i: int, position: np.ndarray) -> None:
        self.target[i] = position

    def compute_error(self, configuration: Configuration) -> np.ndarray:
        return (configuration.data.site_xpos[self.site_ids] - self.target).reshape(-1)

    def compute_jacobian(self, configuration: Configuration) -> np.ndarray:
        m, d = configuration.model, configuration.data
        for sid, rows in zip(self.site_ids, self._rows):
            mujoco.mj_jacSite(m, d, rows, None, sid)
        return self._jac

    def compute_qp_residual(self, configuration: Configuration):
        return self._weighted_residual(self.compute_error(configuration), self.compute_jacobian(configuration))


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

    def start_frame(self, qpos: np.ndarray, frame_dt: float | None) -> None:
        """Record the frame's starting configuration; ``frame_dt=None`` disables the limit."""
        self._start[:] = qpos[self.qpos_indices]
        self._budget = None if frame_dt is None else self.limit * frame_dt

    def compute_qp_inequalities(self, configuration: Configuration, dt: float) -> Constraint:
        del dt  # the budget is per frame, not per QP step
        if self._G is None or self._budget is None:
            return Constraint()
        q = configuration.data.qpos[self.qpos_indices]
        upper = np.maximum(self._start + self._budget - q, 0.0)
        lower = np.maximum(q - (self._start - self._budget), 0.0)
        return Constraint(G=self._G, h=np.concatenate([upper, lower]))
