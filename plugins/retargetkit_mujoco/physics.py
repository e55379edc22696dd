"""Physics: position servos tracking commands sent at a fixed rate (zero-order hold).

A floating base is *driven*, not simulated: a free base under physics would fall, and the figures
are about the joint servos, not about balance (which a tracking policy learns). Before every
physics step the free joint's pose and velocity are set from the trajectory's root
(:class:`DrivenBase`), its acceleration applied through a base made immovable by the joints'
reactions (:meth:`RobotModel.driven_base_model`). The joints then feel gravity and the base's
motion as on a robot carried along the root path; the floor touches nothing. A fixed base is
simulated as it is.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from retargetkit.errors import RetargetkitError
from retargetkit.trajectory import JointTrajectory

from retargetkit.kinematics import rotations as rot

from .scene import BASE_ARMATURE, RobotModel, interpolate, interpolate_pose

_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


@dataclass
class Servos:
    """Which actuators take which trajectory column."""

    actuators: np.ndarray  # actuator ids
    columns: np.ndarray  # trajectory column per actuator
    qpos_adr: np.ndarray  # qpos address per trajectory column

    @classmethod
    def for_joints(cls, rm: RobotModel, joint_names) -> "Servos":
        qpos_adr = rm.addresses(joint_names)
        col = {n: i for i, n in enumerate(joint_names)}
        acts = [a for a, j in sorted(rm.servo_joint.items()) if j in col]
        if not acts:
            raise RetargetkitError(
                f"the MuJoCo model has no position actuators on the trajectory's joints; physics needs "
                f"<position joint=...> actuators (or mode: kinematic)"
            )
        return cls(np.array(acts, dtype=int), np.array([col[rm.servo_joint[a]] for a in acts], dtype=int), qpos_adr)

    def tracked(self) -> np.ndarray:
        """Trajectory columns that some servo drives."""
        return np.unique(self.columns)


class DrivenBase:
    """A floating base moved along poses over time (the trajectory's root), set before each physics step.

    ``times (N,)``, ``pos (N, 3)``, ``quat (N, 4)``: the base's poses. Its velocity is the poses'
    central difference (the free joint's convention: world linear velocity, angular velocity in
    the base's frame) and its acceleration the velocity's.
    """

    def __init__(self, rm: RobotModel, times: np.ndarray, pos: np.ndarray, quat: np.ndarray):
        self.qadr, self.dadr = rm.root_qpos, rm.root_dof
        self.times = np.asarray(times, dtype=np.float64)
        self.pos = np.asarray(pos, dtype=np.float64).reshape(-1, 3)
        self.quat = rot.make_continuous(rot.normalize(np.asarray(quat, dtype=np.float64).reshape(-1, 4)))
        self.vel = _velocities(self.times, self.pos, self.quat)
        self.acc = (np.gradient(self.vel, self.times, axis=0) if len(self.times) > 2
                    else np.zeros_like(self.vel))

    @classmethod
    def for_trajectory(cls, rm: RobotModel, traj: JointTrajectory) -> "DrivenBase":
        """The trajectory's root, or the reference pose at rest when it has none."""
        if traj.has_root:
            return cls(rm, traj.times, traj.root_pos, traj.root_quat)
        ref = rm.reference_root
        return cls(rm, np.array([0.0]), ref[None, :3], ref[None, 3:])

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Poses ``(M, 7)``, velocities ``(M, 6)`` and accelerations ``(M, 6)`` at ``times``."""
        times = np.asarray(times, dtype=np.float64)
        pose = interpolate_pose(self.times, self.pos, self.quat, times)
        if len(self.times) == 1:
            return pose, np.repeat(self.vel, len(times), axis=0), np.repeat(self.acc, len(times), axis=0)
        vel = np.column_stack([np.interp(times, self.times, self.vel[:, k]) for k in range(6)])
        acc = np.column_stack([np.interp(times, self.times, self.acc[:, k]) for k in range(6)])
        return pose, vel, acc

    def set(self, d, pose: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> None:
        """Put the base at ``pose`` with ``vel``, and push it with ``acc`` over the next step."""
        d.qpos[self.qadr:self.qadr + 7] = pose
        d.qvel[self.dadr:self.dadr + 6] = vel
        d.qfrc_applied[self.dadr:self.dadr + 6] = BASE_ARMATURE * acc


def _velocities(times: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """``(N, 6)`` free-joint velocities of poses over time: central differences (one-sided at the ends)."""
    n = len(times)
    if n < 2:
        return np.zeros((n, 6))
    dt = np.maximum(np.diff(times), 1e-12)[:, None]
    lin = np.diff(pos, axis=0) / dt
    rel = rot.multiply(rot.conjugate(quat[:-1]), quat[1:])       # the turn between frames, in the base's frame
    rel = np.where(rel[:, :1] < 0, -rel, rel)
    sin = np.linalg.norm(rel[:, 1:], axis=1, keepdims=True)
    angle = 2.0 * np.arctan2(sin, rel[:, :1])
    ang = np.where(sin > 1e-12, rel[:, 1:] / np.maximum(sin, 1e-12) * angle, 2.0 * rel[:, 1:]) / dt
    mid = np.concatenate([lin, ang], axis=1)                      # at the frames' midpoints
    out = np.empty((n, 6))
    out[0], out[-1] = mid[0], mid[-1]
    out[1:-1] = 0.5 * (mid[:-1] + mid[1:])
    return out


def track(rm: RobotModel, traj: JointTrajectory, command_rate: float):
    """Simulate the servos following ``traj`` sampled at ``command_rate`` Hz.

    The simulation starts at rest in the first command's pose and runs at
    the model's timestep; each command is held until the next one. The
    actual joint positions are recorded at every command time (just before
    the new command is applied) and compared with that command, so the
    error includes the servo's lag behind the held commands; the best-fit
    lag and the rms that remains at it are reported too. A floating base is
    driven along the trajectory's root (the module's docstring; without a
    root it is held at its reference pose): ``base`` says which.

    Returns ``(metrics, command_times, actual_positions, roots)``; ``roots (n, 7)``, the driven
    base's pose at each command time (the trajectory's), is None for a fixed base.
    """
    driven = rm.floating
    m = rm.driven_base_model()
    d = mujoco.MjData(m)
    servos = Servos.for_joints(rm, traj.joint_names)
    dt = float(m.opt.timestep)
    t0, t1 = float(traj.times[0]), float(traj.times[-1])
    period = 1.0 / command_rate
    n_cmd = int(np.floor((t1 - t0) / period + 1e-6)) + 1
    cmd_times = t0 + np.arange(n_cmd) * period
    commands = interpolate(traj, cmd_times)
    steps = max(1, int(round(period / dt)))

    mujoco.mj_resetData(m, d)
    d.qpos[servos.qpos_adr] = commands[0]
    d.qvel[:] = 0.0
    d.ctrl[:] = 0.0
    d.ctrl[servos.actuators] = commands[0, servos.columns]
    base = DrivenBase.for_trajectory(rm, traj) if driven else None
    if base is not None:  # the base's pose at every step's start
        b_pose, b_vel, b_acc = base.sample(t0 + np.arange((n_cmd - 1) * steps + 1) * dt)
        base.set(d, b_pose[0], b_vel[0], b_acc[0])
    mujoco.mj_forward(m, d)
    actual = np.empty_like(commands)
    actual[0] = d.qpos[servos.qpos_adr]
    roots = None
    if driven:
        roots = np.empty((n_cmd, 7))
        roots[0] = d.qpos[rm.root_qpos:rm.root_qpos + 7]
    unstable = False
    valid = n_cmd
    wall = time.perf_counter()
    for k in range(1, n_cmd):
        if base is None:
            mujoco.mj_step(m, d, nstep=steps)
        else:
            for i in range((k - 1) * steps, k * steps):
                base.set(d, b_pose[i], b_vel[i], b_acc[i])
                mujoco.mj_step(m, d)
            roots[k] = b_pose[k * steps]  # where the base is put for the next step: the trajectory's
        actual[k] = d.qpos[servos.qpos_adr]
        d.ctrl[servos.actuators] = commands[k, servos.columns]
        # mujoco resets the data (and warns) when accelerations blow up
        if not np.all(np.isfinite(actual[k])) or d.warning[_BADQACC].number > 0:
            unstable, valid = True, k
            break
    wall = time.perf_counter() - wall
    sim_time = (valid - 1) * steps * dt
    cols = servos.tracked()
    if unstable or n_cmd < 2:
        err = np.zeros((0, len(cols)))
    else:
        err = actual[1:, cols] - commands[1:, cols]
    lag, lag_rms = _best_lag(traj, cmd_times, actual, cols) if err.size else (0.0, 0.0)
    per_joint = {traj.joint_names[c]: float(np.sqrt(np.mean(err[:, i] ** 2))) if len(err) else 0.0
                 for i, c in enumerate(cols)}
    out = {
        "tracking_rms_rad": float(np.sqrt(np.mean(err ** 2))) if err.size else 0.0,
        "tracking_max_rad": float(np.max(np.abs(err))) if err.size else 0.0,
        "per_joint_rms_rad": per_joint,
        "tracking_lag_s": lag,
        "tracking_rms_at_lag_rad": lag_rms,
        "command_rate_hz": float(command_rate),
        "sim_timestep": dt,
        "sim_steps_per_command": steps,
        "sim_time_s": sim_time,
        "realtime_factor": float(sim_time / wall) if wall > 0 else None,
        "untracked_joints": [n for i, n in enumerate(traj.joint_names) if i not in set(cols.tolist())],
        "base": ("driven" if traj.has_root else "held") if driven else "fixed",
    }
    if unstable:  # the simulation diverged: no figures rather than misleading zeros
        out.update(unstable=True, tracking_rms_rad=None, tracking_max_rad=None, tracking_lag_s=None,
                   tracking_rms_at_lag_rad=None, per_joint_rms_rad={})
    return out, cmd_times[:valid], actual[:valid], None if roots is None else roots[:valid]


def _best_lag(traj: JointTrajectory, cmd_times: np.ndarray, actual: np.ndarray, cols: np.ndarray,
              max_lag: float = 0.5, step: float = 0.005) -> tuple[float, float]:
    """The delay (s) that best explains the actual motion as the commanded one, and the rms left at it.

    Position servos lag (about kv / kp for overdamped gains) and the held
    commands add half a period; a small rms at the best lag means the
    robot follows the shape of the motion, only late.
    """
    best = (0.0, float("inf"))
    a = actual[1:, cols]
    for lag in np.arange(0.0, max_lag + 1e-9, step):
        ref = interpolate(traj, cmd_times[1:] - lag)[:, cols]
        rms = float(np.sqrt(np.mean((a - ref) ** 2)))
        if rms < best[1]:
            best = (float(lag), rms)
    return best


class LiveSim:
    """One retargeter's live simulation: commands set the servo targets, time advances with them.

    The first command places the robot (qpos = command, at rest); each later
    command first steps the simulation until its clock reaches the command's
    time (measured from the first command), then sets the new targets.
    Gaps longer than ``max_gap`` seconds are not simulated (the clock jumps).
    A floating base follows the commands' root pose (interpolated from the previous command's over
    the steps up to the new one), or is held at its reference pose when they carry none.
    """

    def __init__(self, rm: RobotModel, max_gap: float = 1.0):
        self.rm = rm
        self.model = rm.driven_base_model()
        self.data = mujoco.MjData(self.model)
        self._hold = None
        if rm.floating:
            ref = rm.reference_root
            self._hold = DrivenBase(rm, np.array([0.0]), ref[None, :3], ref[None, 3:])
        self.max_gap = max_gap
        self.t0: float | None = None
        self.servos: Servos | None = None
        self._names: tuple[str, ...] | None = None
        self.steps = 0
        self.commands = 0

    def _servos(self, names) -> Servos:
        names = tuple(names)
        if names != self._names:
            self.servos = Servos.for_joints(self.rm, names)
            self._names = names
        return self.servos

    def _step(self, n: int) -> None:
        m, d = self.model, self.data
        if self._hold is None:
            mujoco.mj_step(m, d, nstep=n)
            return
        for _ in range(n):
            pose, vel, acc = self._hold.sample(np.array([d.time]))
            self._hold.set(d, pose[0], vel[0], acc[0])
            mujoco.mj_step(m, d)

    def command(self, t: float, joint_names, q: np.ndarray, root_pos: np.ndarray | None = None,
                root_quat: np.ndarray | None = None) -> None:
        """Step to the command's time ``t``, then set its joint targets ``q``; a floating base moves
        to ``root_pos`` / ``root_quat`` (w x y z) over those steps, where given."""
        m, d = self.model, self.data
        s = self._servos(joint_names)
        q = np.asarray(q, dtype=np.float64)
        root = (None if not self.rm.floating or root_pos is None or root_quat is None
                else np.concatenate([np.asarray(root_pos, np.float64), np.asarray(root_quat, np.float64)]))
        if self.t0 is None:
            self.t0 = float(t)
            mujoco.mj_resetData(m, d)
            d.qpos[s.qpos_adr] = q
            if root is not None:
                self._hold = DrivenBase(self.rm, np.array([0.0]), root[None, :3], root[None, 3:])
                self._hold.set(d, *(x[0] for x in self._hold.sample(np.zeros(1))))
            mujoco.mj_forward(m, d)
        else:
            target = float(t) - self.t0
            if target - d.time > self.max_gap:
                d.time = target - self.max_gap
            if root is not None:  # from where the base is now to the command's pose at its time
                now = d.qpos[self.rm.root_qpos:self.rm.root_qpos + 7].copy()
                if target > d.time + 1e-9:
                    self._hold = DrivenBase(self.rm, np.array([d.time, target]), np.stack([now[:3], root[:3]]),
                                            np.stack([now[3:], root[3:]]))
                else:
                    self._hold = DrivenBase(self.rm, np.array([0.0]), root[None, :3], root[None, 3:])
            dt = float(m.opt.timestep)
            n = int(np.floor((target - d.time) / dt + 1e-9))
            if n > 0:
                self._step(n)
                self.steps += n
        d.ctrl[s.actuators] = q[s.columns]
        self.commands += 1

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self.servos.qpos_adr].copy() if self.servos is not None else np.zeros(0)
