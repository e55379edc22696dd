"""The mink back end's whole body: the pelvis, swinging soles and knees as tasks, planted soles
and the floor as constraints (:mod:`retargetkit.retargeting.ik.ground_rows` as a mink Limit)."""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from retargetkit.retargeting.ik.base import FrameTargets
from retargetkit.retargeting.ik.ground_rows import FloorRows, PlantedSoles
from retargetkit.retargeting.ik.model import site_name
from retargetkit.retargeting.ik.tasks import SitePositionsTask
from retargetkit.retargeting.whole_body import yaw_matrices


class GroundLimit(mink.Limit):
    """Planted soles (an equality band) and the floor (an inequality) as one mink limit."""

    def __init__(self, planted: PlantedSoles, floor: FloorRows | None):
        self.planted, self.floor = planted, floor

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        del dt
        rows = [self.planted.rows(configuration.data)]
        if self.floor is not None:
            rows.append(self.floor.rows(configuration.data, self.planted.held_bodies()))
        rows = [(G, h) for G, h in rows if G is not None]
        if not rows:
            return mink.Constraint()
        return mink.Constraint(G=np.vstack([G for G, _ in rows]), h=np.concatenate([h for _, h in rows]))


def _yaw(R: np.ndarray) -> float:
    return float(np.arctan2(R[1, 0], R[0, 0]))


class WholeBodyTasks:
    """The whole body's tasks and ground limit on a model with frame sites."""

    def __init__(self, model: mujoco.MjModel, robot, config):
        wb = config.whole_body
        self.model, self.config = model, wb
        self.root = mink.FrameTask(robot.base_body, "body", position_cost=wb.pelvis,
                                   orientation_cost=wb.pelvis_orientation)
        self.sides = tuple(robot.feet)
        self.foot_sites = {s: site_name(robot.feet[s].frame) for s in self.sides}
        self.feet = {s: mink.FrameTask(self.foot_sites[s], "site", position_cost=wb.foot,
                                       orientation_cost=wb.foot_orientation) for s in self.sides}
        knees = [s for s in self.sides if f"{s}_knee" in robot.frames]
        self.knee_sides = tuple(knees)
        self.knees = (SitePositionsTask(model, [site_name(f"{s}_knee") for s in knees], [wb.knee] * len(knees))
                      if knees and wb.knee > 0 else None)
        self.planted = PlantedSoles(model, self.foot_sites)
        self.limit = GroundLimit(self.planted, FloorRows(model) if wb.floor else None)
        self.site_ids = {s: model.site(n).id for s, n in self.foot_sites.items()}

    def reset(self) -> None:
        self.planted.held.clear()

    def set_targets(self, targets: FrameTargets, data: mujoco.MjData) -> list:
        """Targets of one frame; plants a sole on its landing frame (where it is, flat on the floor)
        and releases it at lift-off. Returns the frame's active tasks."""
        pos, yaw = targets.root
        self.root.set_target(mink.SE3.from_rotation_and_translation(
            mink.SO3.from_matrix(yaw_matrices(np.array([yaw]))[0]), np.asarray(pos)))
        tasks = [self.root]
        for s in self.sides:
            p, foot_yaw, contact = targets.feet[s]
            if contact and self.config.plant_feet:
                if s not in self.planted.held:
                    sid = self.site_ids[s]
                    here = data.site_xpos[sid]
                    R = yaw_matrices(np.array([_yaw(data.site_xmat[sid].reshape(3, 3))]))[0]
                    self.planted.hold(s, np.array([here[0], here[1], 0.0]), R)
                continue
            self.planted.release(s)
            self.feet[s].set_target(mink.SE3.from_rotation_and_translation(
                mink.SO3.from_matrix(yaw_matrices(np.array([foot_yaw]))[0]), np.asarray(p)))
            tasks.append(self.feet[s])
        if self.knees is not None:
            for i, s in enumerate(self.knee_sides):
                self.knees.set_target(i, targets.knees[s])
            tasks.append(self.knees)
        return tasks
