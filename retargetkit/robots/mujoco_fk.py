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

    def body_id(self, name: str) -> int:
        return self.body_names.index(name)

    def set_q(self, q: np.ndarray) -> None:
        """Set joint values (others at the model's reference) and run FK."""
        self.data.qpos[:] = self.model.qpos0
        self.data.qpos[self.qpos_adr] = q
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

    def trajectory(self, qs: np.ndarray, frames: list[str]) -> np.ndarray:
        """``(T, len(frames), 3)`` world positions of named frames over a joint trajectory."""
        out = np.empty((len(qs), len(frames), 3))
        for t, q in enumerate(qs):
            self.set_q(q)
            for k, f in enumerate(frames):
                out[t, k] = self.frame_position(f)
        return out
