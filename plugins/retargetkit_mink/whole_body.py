"""The mink back end's whole body: the pelvis, swinging soles and knees as tasks, planted soles
and the floor as constraints (:mod:`retargetkit.retargeting.ik.ground_rows` as a mink Limit)."""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from retargetkit.retargeting.ik.base import FrameTargets
from retargetkit.retargeting.ik.ground_rows import FloorRows, GroundRows, PlantedSoles, SwingCaps
from retargetkit.retargeting.ik.model import site_name
from retargetkit.retargeting.ik.tasks import SitePositionsTask
from retargetkit.retargeting.whole_body import yaw_matrices


class GroundLimit(mink.Limit):
    """Planted soles (an equality band) and the floor (an inequality) as one mink limit."""

    def __init__(self, ground: GroundRows):
        self.ground = ground

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        del dt
        G, h = self.ground.rows(configuration.data)
        return mink.Constraint() if G is None else mink.Constraint(G=G, h=h)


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
        #: a planted sole's pull towards lying flat (its toe edge is held; the heel may rise)
        self.flat = {s: mink.FrameTask(self.foot_sites[s], "site", position_cost=0.0,
                                       orientation_cost=wb.planted_flat) for s in self.sides}
        knees = [s for s in self.sides if f"{s}_knee" in robot.frames]
        self.knee_sides = tuple(knees)
        self.knees = (SitePositionsTask(model, [site_name(f"{s}_knee") for s in knees], [wb.knee] * len(knees))
                      if knees and wb.knee > 0 else None)
        toes = {s: robot.feet[s].corners()[:2] for s in self.sides}  # the front corners
        self.planted = PlantedSoles(model, self.foot_sites, toes, turn_rate=wb.planted_turn_rate)
        self.swing = SwingCaps(self.planted, wb.swing_cap_speed, wb.planted_turn_rate) if wb.swing_cap_speed > 0 else None
        self.ground = GroundRows(self.planted, FloorRows(model) if wb.floor else None, swing=self.swing)
        self.limit = GroundLimit(self.ground)
        self.site_ids = {s: model.site(n).id for s, n in self.foot_sites.items()}
        self.reset()

    def reset(self) -> None:
        self.planted.held.clear()
        if self.swing is not None:
            self.swing.reset()
        self._softened: list[str] = []
        self._pose: dict[str, mink.SE3] = {}  # a planted sole's pose on planting (for soften)

    def soften(self, position_cost: float = 1000.0, orientation_cost: float = 100.0) -> list:
        """The held soles as stiff tasks at their held poses, released from the constraint (for a
        frame where holding them all is infeasible); :meth:`replant` plants them again."""
        tasks = []
        self._softened = list(self.planted.held)
        for s in self._softened:
            self.planted.release(s)
            task = mink.FrameTask(self.foot_sites[s], "site", position_cost=position_cost,
                                  orientation_cost=orientation_cost)
            task.set_target(self._pose[s])
            tasks.append(task)
        return tasks

    def plant_first(self, targets: FrameTargets, data: mujoco.MjData) -> None:
        """After the first frame's solve: plant the soles whose human foot is in contact."""
        for s in self.sides:
            if targets.feet[s][2] and self.config.plant_feet:
                self._plant_here(s, data)

    def replant(self, data: mujoco.MjData) -> None:
        """Plant the softened soles where they are now (flat, on the floor)."""
        for s in self._softened:
            self._plant_here(s, data)
        self._softened = []

    def _plant_here(self, side: str, data: mujoco.MjData) -> None:
        self.planted.hold_here(side, data)
        sid = self.site_ids[side]
        self._pose[side] = mink.SE3.from_rotation_and_translation(
            mink.SO3.from_matrix(data.site_xmat[sid].reshape(3, 3).copy()), data.site_xpos[sid].copy())

    def set_targets(self, targets: FrameTargets, data: mujoco.MjData, first: bool = False) -> list:
        """Targets of one frame; plants a sole on its landing frame (where its toe edge is, on the
        floor) and releases it at lift-off. Returns the frame's active tasks. On the ``first``
        frame the soles go to their targets as tasks, and :meth:`plant_first` plants the contact
        soles where they end up."""
        for s in self.sides:
            if targets.feet[s][2] and self.config.plant_feet and s not in self.planted.held and not first:
                self._plant_here(s, data)  # the landing frame
        pos, yaw = targets.root
        self.root.set_target(mink.SE3.from_rotation_and_translation(
            mink.SO3.from_matrix(yaw_matrices(np.array([yaw]))[0]), np.asarray(pos)))
        tasks = [self.root]
        for s in self.sides:
            p, foot_yaw, contact = targets.feet[s]
            if contact and self.config.plant_feet and not first:
                if self.config.planted_flat > 0:
                    self.flat[s].set_target(mink.SE3.from_rotation_and_translation(
                        mink.SO3.from_matrix(yaw_matrices(np.array([foot_yaw]))[0]), np.asarray(p)))
                    tasks.append(self.flat[s])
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

