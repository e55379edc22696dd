"""Physics: position servos tracking commands sent at a fixed rate (zero-order hold)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from retargetkit.errors import RetargetkitError
from retargetkit.trajectory import JointTrajectory

from .scene import RobotModel, interpolate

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


def track(rm: RobotModel, traj: JointTrajectory, command_rate: float) -> tuple[dict, np.ndarray, np.ndarray]:
    """Simulate the servos following ``traj`` sampled at ``command_rate`` Hz.

    The simulation starts at rest in the first command's pose and runs at
    the model's timestep; each command is held until the next one. The
    actual joint positions are recorded at every command time (just before
    the new command is applied) and compared with that command, so the
    error includes the servo's lag behind the held commands; the best-fit
    lag and the rms that remains at it are reported too.

    Returns ``(metrics, command_times, actual_positions)``.
    """
    m = rm.model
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
    mujoco.mj_forward(m, d)
    actual = np.empty_like(commands)
    actual[0] = d.qpos[servos.qpos_adr]
    unstable = False
    valid = n_cmd
    wall = time.perf_counter()
    for k in range(1, n_cmd):
        mujoco.mj_step(m, d, nstep=steps)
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
    }
    if unstable:  # the simulation diverged: no figures rather than misleading zeros
        out.update(unstable=True, tracking_rms_rad=None, tracking_max_rad=None, tracking_lag_s=None,
                   tracking_rms_at_lag_rad=None, per_joint_rms_rad={})
    return out, cmd_times[:valid], actual[:valid]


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
    """

    def __init__(self, rm: RobotModel, max_gap: float = 1.0):
        self.rm = rm
        self.data = mujoco.MjData(rm.model)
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

    def command(self, t: float, joint_names, q: np.ndarray) -> None:
        m, d = self.rm.model, self.data
        s = self._servos(joint_names)
        q = np.asarray(q, dtype=np.float64)
        if self.t0 is None:
            self.t0 = float(t)
            mujoco.mj_resetData(m, d)
            d.qpos[s.qpos_adr] = q
            mujoco.mj_forward(m, d)
        else:
            target = float(t) - self.t0
            if target - d.time > self.max_gap:
                d.time = target - self.max_gap
            dt = float(m.opt.timestep)
            n = int(np.floor((target - d.time) / dt + 1e-9))
            if n > 0:
                mujoco.mj_step(m, d, nstep=n)
                self.steps += n
        d.ctrl[s.actuators] = q[s.columns]
        self.commands += 1

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self.servos.qpos_adr].copy() if self.servos is not None else np.zeros(0)
