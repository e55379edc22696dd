"""mink tasks the IK retargeters add to mink's own (the mink solve; both back ends' velocity metric).

* :class:`SitePositionsTask`: world positions of several sites, stacked in one
  task (3 rows per site, one cost per site). mink's FrameTask regulates a
  full pose in the frame's local coordinates; for a position-only target
  its error is coupled to the (unset) orientation through the SE(3)
  logarithm, so plain world-frame point residuals are used, and stacking
  them saves per-task Python overhead in the QP assembly.
* :class:`RelativeSitePositionsTask`: sites relative to base sites, in the
  axes of a base body: ``e_i = R_b^T ((p_i - p_base_i) - v_i)`` with ``R_b``
  the base body's current rotation, so the arm tasks move the arm, not the
  trunk (a trunk rotation turns both the arm and the axes the error is taken
  in); the Jacobian holds ``R_b`` fixed for the iteration, as placo's relative
  position task does with a target re-expressed every iteration.
* :class:`BodyOrientationsTask`: world orientations of several bodies in one
  task, ``e_i = log(R_i R_i*^T)`` (rotation vector, world axes) with the
  bodies' world angular Jacobians: one task instead of one mink FrameTask per
  body (torso, hands), which halves the per-iteration Python cost of the
  orientation tasks.
"""

from __future__ import annotations

from typing import Sequence

import mujoco
import numpy as np
from mink import Configuration, Task


class StackedTask(Task):
    """Several 3-row items (points, vectors, rotations) in one task, one cost per item: one
    task's Python overhead in the QP assembly instead of one per item."""

    def __init__(self, model: mujoco.MjModel, n_items: int, costs: Sequence[float], gain: float = 1.0,
                 lm_damping: float = 0.0):
        if len(costs) != n_items:
            raise ValueError(f"{len(costs)} costs for {n_items} items")
        self.k = 3 * n_items
        super().__init__(cost=np.repeat(np.asarray(costs, dtype=np.float64), 3), gain=gain, lm_damping=lm_damping)
        self._jac = np.zeros((self.k, model.nv))

    def compute_qp_residual(self, configuration: Configuration):
        return self._weighted_residual(self.compute_error(configuration), self.compute_jacobian(configuration))


class SitePositionsTask(StackedTask):
    """Drive sites' world positions to targets: ``e_i = p_site_i - p_target_i`` (rows 3i..3i+2)."""

    def __init__(self, model: mujoco.MjModel, sites: Sequence[str], costs: Sequence[float], gain: float = 1.0,
                 lm_damping: float = 0.0):
        super().__init__(model, len(sites), costs, gain, lm_damping)
        self.sites = tuple(sites)
        self.site_ids = np.array([model.site(s).id for s in sites], dtype=int)
        self.target = np.zeros((len(sites), 3))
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


class RelativeSitePositionsTask(StackedTask):
    """Drive ``site_i - base_i`` (world) to ``v_i``, the error taken in each base body's axes.

    Jacobian: ``R^T (J_site - J_base + [r]x J_rot)``, ``r = p_site - p_base`` (world), with the
    body's axes ``R`` turning and the target fixed in them."""

    def __init__(self, model: mujoco.MjModel, sites: Sequence[str], bases: Sequence[str], base_bodies: Sequence[str],
                 costs: Sequence[float], gain: float = 1.0, lm_damping: float = 0.0):
        if not len(sites) == len(bases) == len(base_bodies):
            raise ValueError("one base site and base body per site")
        super().__init__(model, len(sites), costs, gain, lm_damping)
        self.site_ids = np.array([model.site(s).id for s in sites], dtype=int)
        self.base_ids = np.array([model.site(s).id for s in bases], dtype=int)
        self.body_ids = np.array([model.body(b).id for b in base_bodies], dtype=int)
        self.target = np.zeros((len(sites), 3))
        self._sites = sorted(set(self.site_ids.tolist()) | set(self.base_ids.tolist()))
        self._bodies = sorted(set(self.body_ids.tolist()))
        self._site_jac = np.zeros((len(self._sites), 3, model.nv))
        self._body_jac = np.zeros((len(self._bodies), 3, model.nv))
        self._site_k = np.array([self._sites.index(s) for s in self.site_ids.tolist()])
        self._base_k = np.array([self._sites.index(s) for s in self.base_ids.tolist()])
        self._body_k = np.array([self._bodies.index(b) for b in self.body_ids.tolist()])

    def set_target(self, i: int, vector: np.ndarray) -> None:
        """World-axes vector from base ``i`` to site ``i``."""
        self.target[i] = vector

    def _rel(self, data) -> np.ndarray:
        return data.site_xpos[self.site_ids] - data.site_xpos[self.base_ids]

    def compute_error(self, configuration: Configuration) -> np.ndarray:
        d = configuration.data
        err = self._rel(d) - self.target
        R = d.xmat[self.body_ids].reshape(-1, 3, 3)
        return np.einsum("kji,kj->ki", R, err).reshape(-1)

    def compute_jacobian(self, configuration: Configuration) -> np.ndarray:
        m, d = configuration.model, configuration.data
        for k, sid in enumerate(self._sites):  # each site and base body once (the bases and chests are shared)
            mujoco.mj_jacSite(m, d, self._site_jac[k], None, sid)
        for k, bid in enumerate(self._bodies):
            mujoco.mj_jacBody(m, d, None, self._body_jac[k], bid)
        r = self._rel(d)  # (K, 3)
        cross = np.zeros((len(r), 3, 3))  # [r]x per row block
        cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
        cross[:, 1, 0], cross[:, 2, 0], cross[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
        inner = (self._site_jac[self._site_k] - self._site_jac[self._base_k]
                 + np.einsum("kij,kjn->kin", cross, self._body_jac[self._body_k]))
        R = d.xmat[self.body_ids].reshape(-1, 3, 3)
        self._jac[:] = np.einsum("kji,kjn->kin", R, inner).reshape(self.k, -1)  # R^T (...)
        return self._jac


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, angle in [0, pi]) of a rotation matrix (MuJoCo's conversions)."""
    q, v = np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


class BodyOrientationsTask(StackedTask):
    """Drive bodies' world rotations to targets: ``e_i = log(R_i R_i*^T)`` (rows 3i..3i+2)."""

    def __init__(self, model: mujoco.MjModel, bodies: Sequence[str], costs: Sequence[float], gain: float = 1.0,
                 lm_damping: float = 0.0):
        super().__init__(model, len(bodies), costs, gain, lm_damping)
        self.body_ids = np.array([model.body(b).id for b in bodies], dtype=int)
        self.target = np.repeat(np.eye(3)[None], len(bodies), axis=0)
        self.active = np.ones(len(bodies), dtype=bool)

    def set_target(self, i: int, rotation: np.ndarray | None) -> None:
        """World rotation target of body ``i``; None leaves the body free (zero rows)."""
        self.active[i] = rotation is not None
        if rotation is not None:
            self.target[i] = rotation

    def compute_error(self, configuration: Configuration) -> np.ndarray:
        d = configuration.data
        e = np.zeros((len(self.body_ids), 3))
        for i, b in enumerate(self.body_ids):
            if self.active[i]:
                e[i] = rotation_log(d.xmat[b].reshape(3, 3) @ self.target[i].T)
        return e.reshape(-1)

    def compute_jacobian(self, configuration: Configuration) -> np.ndarray:
        m, d = configuration.model, configuration.data
        for i, b in enumerate(self.body_ids):
            rows = self._jac[3 * i:3 * i + 3]
            if self.active[i]:
                mujoco.mj_jacBody(m, d, None, rows, b)
            else:
                rows[:] = 0.0
        return self._jac
