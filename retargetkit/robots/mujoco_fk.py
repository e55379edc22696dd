"""Forward kinematics of a robot bundle's MJCF model through MuJoCo."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from retargetkit.robots.bundle import RobotBundle


class RobotKinematics:
    """MuJoCo model and data of a bundle, with joint-vector helpers.

    Joint vectors are ordered as ``bundle.joint_names``.
    """

    def __init__(self, bundle: "RobotBundle"):
        import mujoco

        self._mj = mujoco
        self.bundle = bundle
        self.model = mujoco.MjModel.from_xml_path(str(bundle.model_path))
        self.data = mujoco.MjData(self.model)
        self.qpos_adr = np.array(
            [self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in bundle.joint_names],
            dtype=int,
        )
        self.dof_adr = np.array(
            [self.model.jnt_dofadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in bundle.joint_names],
            dtype=int,
        )
        self.body_names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(self.model.nbody)]
        #: qpos address of the floating base's free joint (position, then quaternion w x y z), or None
        self.root_adr: int | None = None
        if bundle.floating_base:
            base = self.body_id(bundle.base_body)
            free = [j for j in range(self.model.njnt) if self.model.jnt_bodyid[j] == base
                    and self.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
            self.root_adr = int(self.model.jnt_qposadr[free[0]])

    def body_id(self, name: str) -> int:
        return self.body_names.index(name)

    def set_q(self, q: np.ndarray, root_pos: np.ndarray | None = None, root_quat: np.ndarray | None = None) -> None:
        """Set joint values (others at the model's reference) and, for a floating base, the root
        pose (default: the model's reference); run FK."""
        self.data.qpos[:] = self.model.qpos0
        self.data.qpos[self.qpos_adr] = q
        if self.root_adr is not None:
            if root_pos is not None:
                self.data.qpos[self.root_adr:self.root_adr + 3] = root_pos
            if root_quat is not None:
                self.data.qpos[self.root_adr + 3:self.root_adr + 7] = root_quat
        self._mj.mj_kinematics(self.model, self.data)

    def body_positions(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World position (m) of every body for joint vector ``q``."""
        self.set_q(q)
        return {n: self.data.xpos[i].copy() for i, n in enumerate(self.body_names) if n != "world"}

    def frame_position(self, name: str) -> np.ndarray:
        """World position of a named bundle frame at the last ``set_q``."""
        f = self.bundle.frames[name]
        b = self.body_id(f.body)
        return self.data.xpos[b] + self.data.xmat[b].reshape(3, 3) @ np.asarray(f.pos)

    def frame_positions(self, q: np.ndarray, names: list[str] | None = None) -> dict[str, np.ndarray]:
        self.set_q(q)
        return {n: self.frame_position(n) for n in (names or list(self.bundle.frames))}

    def end_effector_positions(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World position of each end-effector role for ``q``."""
        self.set_q(q)
        return {role: self.frame_position(frame) for role, frame in self.bundle.end_effectors.items()}

    def trajectory(self, qs: np.ndarray, frames: list[str], root_pos: np.ndarray | None = None,
                   root_quat: np.ndarray | None = None) -> np.ndarray:
        """``(T, len(frames), 3)`` world positions of named frames over a joint trajectory (and the
        root poses of a floating base; default the model's reference)."""
        out = np.empty((len(qs), len(frames), 3))
        for t, q in enumerate(qs):
            self.set_q(q, None if root_pos is None else root_pos[t], None if root_quat is None else root_quat[t])
            for k, f in enumerate(frames):
                out[t, k] = self.frame_position(f)
        return out
