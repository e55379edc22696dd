"""The safety filter between retargeter and sinks: every robot command passes it.

Per command it (1) rejects non-finite targets, (2) runs a watchdog on input
freshness (hold the last safe command, then ramp slowly to the home pose),
(3) clamps to the joint range minus a margin, (4) ramps from the robot's
current pose to the first command at reduced speed, (5) limits joint
velocity and acceleration (with braking so targets are not overshot), and
(6) keeps the robot out of self-collision by braking predictively: a command
is sent only if braking from it at the acceleration limits (every joint
decelerating to rest, command by command: the stopping distance ``v^2/(2a)``)
keeps every pair of the robot's bodies at least ``collision_margin`` apart
(MuJoCo's signed distances over the IK's body pairs,
:class:`retargetkit.robots.collision_pairs.CollisionGuard`). Otherwise the
command moves less far towards the target, down to braking along the stop
path checked on the previous tick (``collision_blocked``), so the robot
stops before the obstacle within the velocity and acceleration limits.
Every intervention is counted and logged.
"""

from __future__ import annotations

import logging
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from retargetkit.config import Config, bounds
from retargetkit.robots.bundle import RobotBundle

log = logging.getLogger("retargetkit.live.safety")


@dataclass
class SafetyConfig(Config):
    """Safety settings (radians, seconds): a pipeline file's ``safety:`` section; the defaults
    are on and conservative."""

    enabled: bool = True
    margin: float = field(default=0.02, metadata=bounds(0.0, 0.5))  # rad kept away from each joint limit
    velocity_scale: float = field(default=1.0, metadata=bounds(0.01, 1.0))  # of the bundle's velocity limits
    acceleration_scale: float = field(default=1.0, metadata=bounds(0.01, 1.0))  # of the bundle's acceleration limits
    watchdog_s: float = field(default=0.25, metadata=bounds(0.01))  # input older than this: hold
    hold_s: float = field(default=1.0, metadata=bounds(0.0))  # hold this long, then ramp home
    home_speed: float = field(default=0.3, metadata=bounds(0.01))  # rad/s while ramping home
    #: of the velocity limit until the first command is reached
    startup_speed_scale: float = field(default=0.25, metadata=bounds(0.01, 1.0))
    startup_s: float = field(default=5.0, metadata=bounds(0.0))  # the start-up ramp ends after this long at the latest
    self_collision: bool = True  # keep the robot's bodies apart
    #: m kept between bodies (or no nearer than the last safe command was)
    collision_margin: float = field(default=0.005, metadata=bounds(0.0, 0.1))
    #: of the acceleration limits planned for braking (before the joint limits, targets and bodies); the
    #: rest absorbs the command period's jitter
    brake_scale: float = field(default=0.9, metadata=bounds(0.5, 1.0))


class SafetyFilter:
    """Turns retargeter outputs into safe robot commands, one call per command period."""

    def __init__(self, robot: RobotBundle, config: SafetyConfig | None = None, q_current: np.ndarray | None = None):
        self.robot = robot
        self.config = config or SafetyConfig()
        c = self.config
        lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
        margin = np.minimum(c.margin, (hi - lo) / 4)
        self.lo, self.hi = lo + margin, hi - margin
        self.vmax = robot.velocity_limits * c.velocity_scale
        self.amax = robot.acceleration_limits * c.acceleration_scale
        self.abrake = self.amax * c.brake_scale
        self.home = np.clip(robot.home, self.lo, self.hi)
        self.collision = None
        self.collision_halvings = 3  # blends between the command and braking tried before braking
        if c.enabled and c.self_collision:
            from retargetkit.robots.collision_pairs import CollisionGuard

            self.collision = CollisionGuard.for_robot(robot, c.collision_margin)
        self.counts: Counter[str] = Counter()
        self.events: deque[tuple[float, str]] = deque(maxlen=1000)
        self.reset(q_current)

    def reset(self, q_current: np.ndarray | None = None) -> None:
        """Start from the robot's current pose (default: home)."""
        q = self.home.copy() if q_current is None else np.asarray(q_current, dtype=np.float64).copy()
        if not np.all(np.isfinite(q)):
            q = self.home.copy()
        self.q = np.clip(q, self.lo, self.hi)
        self.v = np.zeros_like(self.q)
        self.target = self.q.copy()
        self.started = False  # first command reached?
        self.have_target = False
        self.stale_since: float | None = None
        self.state = "startup"
        self.startup_since: float | None = None
        self.last_t: float | None = None
        # the stop path from (q, v) checked last: its configurations and their distances (capped at the margin)
        self._stop_path: list[np.ndarray] = []
        self._stop_d: list[float] = []
        self._stop_dt = 0.0

    def _event(self, t: float, kind: str) -> None:
        self.counts[kind] += 1
        if not self.events or self.events[-1][1] != kind:
            self.events.append((t, kind))
            log.info("safety %s at t=%.3f", kind, t)

    def step(self, q_target: np.ndarray | None, t: float, input_age_s: float = 0.0) -> np.ndarray:
        """The safe command at time ``t`` (s) for the retargeter's ``q_target``.

        ``q_target`` None means no new output this period; ``input_age_s`` is
        how old the freshest human input is.
        """
        c = self.config
        dt = 0.04 if self.last_t is None else max(1e-4, t - self.last_t)
        self.last_t = t
        if not c.enabled:
            if q_target is not None and np.all(np.isfinite(q_target)):
                self.q = np.asarray(q_target, dtype=np.float64).copy()
            return self.q.copy()
        self.counts["commands"] += 1
        fresh = q_target is not None
        if q_target is not None and not np.all(np.isfinite(q_target)):
            self._event(t, "nan_rejected")
            fresh = False
        if fresh and input_age_s > c.watchdog_s:
            fresh = False
        speed_limit = self.vmax.copy()
        if fresh:
            if self.state in ("hold", "homing"):
                self._event(t, "watchdog_resumed")
                self.started = False  # ramp gently back to the operator
                self.startup_since = t
            self.state = "tracking" if self.started else "startup"
            if self.state == "startup" and self.startup_since is None:
                self.startup_since = t
            self.stale_since = None
            target = np.asarray(q_target, dtype=np.float64)
            clamped = np.clip(target, self.lo, self.hi)
            if np.any(clamped != target):
                self._event(t, "position_clamped")
            self.target = clamped
            self.have_target = True
        else:
            if self.stale_since is None:
                self.stale_since = t
            stale = t - self.stale_since
            if self.have_target and stale < c.hold_s and self.state != "homing":
                if self.state != "hold":
                    self._event(t, "watchdog_hold")
                self.state = "hold"
                self.target = self.q.copy()  # hold the last safe command
            else:
                if self.state != "homing":
                    self._event(t, "watchdog_home")
                self.state = "homing"
                self.target = self.home
                speed_limit = np.minimum(speed_limit, c.home_speed)
        if self.state == "startup":
            speed_limit = speed_limit * c.startup_speed_scale
        q_new, v_new, limited = self._limit(self.target, dt, speed_limit)
        if self.collision is not None:
            q_new, v_new, blocked = self._collision_step(q_new, v_new, dt)
            if blocked:
                self._event(t, "collision_blocked")
        if limited and self.state == "tracking":
            self._event(t, "velocity_limited")
        elif self.state == "startup":
            self.counts["startup_ramp"] += 1
            close = np.max(np.abs(self.target - q_new)) < 0.02
            if close or (self.startup_since is not None and t - self.startup_since >= c.startup_s):
                self.started = True
                self.state = "tracking"
        self.q, self.v = q_new, v_new
        return self.q.copy()

    def _limit(self, target: np.ndarray, dt: float, vmax: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        err = target - self.q
        # braking: never faster than what can stop within the remaining distance (to the target and to the limits)
        a = self.abrake

        def v_stop(d: np.ndarray) -> np.ndarray:
            """Fastest speed for this step that still stops within ``d``: the steps after it slow down by
            ``a * dt`` each (the last by less), so the distance is piecewise linear in the speed."""
            d = np.maximum(d, 0.0)
            n = np.floor((np.sqrt(1.0 + 8.0 * d / (a * dt * dt)) - 1.0) / 2.0)  # whole braking steps after this one
            return (d + a * dt * dt * n * (n + 1) / 2) / (dt * (n + 1))

        v_cap = np.minimum(vmax, v_stop(np.abs(err)) + a * dt)
        v_up = np.minimum(v_cap, v_stop(self.hi - self.q))
        v_down = np.minimum(v_cap, v_stop(self.q - self.lo))
        v_des = np.clip(err / dt, -v_down, v_up)
        v_new = np.clip(v_des, self.v - self.amax * dt, self.v + self.amax * dt)
        limited = bool(np.any(np.abs(v_new - err / dt) * dt > 1e-9))
        q_new = np.clip(self.q + v_new * dt, self.lo, self.hi)
        return q_new, (q_new - self.q) / dt, limited

    @staticmethod
    def _slower(v: np.ndarray, dv: np.ndarray) -> np.ndarray:
        """``v`` with every speed ``dv`` nearer zero (or zero)."""
        return np.sign(v) * np.maximum(np.abs(v) - dv, 0.0)

    def _stop_path_from(self, q: np.ndarray, v: np.ndarray, dt: float) -> list[np.ndarray]:
        """The commands from ``q`` (first) to rest when every joint brakes from ``v`` at its braking deceleration."""
        path = [q]
        while True:
            v = self._slower(v, self.abrake * dt)
            if not np.any(v):
                return path
            q = np.clip(q + v * dt, self.lo, self.hi)
            path.append(q)

    def _stop_distances(self, path: list[np.ndarray], floor: float) -> list[float] | None:
        """Distances (capped at the margin) along ``path``, or None once one is below ``floor``."""
        m = self.config.collision_margin
        d = [0.0] * len(path)
        for i in range(len(path) - 1, -1, -1):  # the stop first: that is where a blocked motion fails
            d[i] = self.collision.min_distance(path[i], m)
            if d[i] < floor:
                return None
        return d

    def _collision_step(self, q_new: np.ndarray, v_new: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, bool]:
        """The command (and its velocity) nearest ``q_new`` whose stop path keeps the bodies apart, and
        whether it is not ``q_new``.

        Tried in turn: ``q_new``, blends of it with braking (within the same limits), braking. The stop path
        from the last command was checked, so braking along it is always safe: re-planned for this period when
        it differs from the last (at the full acceleration limit if need be), else as planned. A pose already
        nearer than the margin may move, but never nearer.
        """
        m = self.config.collision_margin
        if not self._stop_path or not np.array_equal(self._stop_path[0], self.q):
            self._stop_path, self._stop_d, self._stop_dt = [self.q.copy()], [self.collision.min_distance(self.q, m)], dt
        floor = min(min(self._stop_d), m)
        v_brake = self._slower(self.v, self.abrake * dt)
        tries = [(1.0, v_new)] + [(0.5 ** k, v_brake + 0.5 ** k * (v_new - v_brake))
                                  for k in range(1, self.collision_halvings + 1)]
        if dt != self._stop_dt:
            tries += [(0.0, v_brake), (0.0, self._slower(self.v, self.amax * dt))]
        for alpha, v in tries:
            if alpha != 1.0:
                q = np.clip(self.q + v * dt, self.lo, self.hi)
                v = (q - self.q) / dt
            else:
                q = q_new
            path = self._stop_path_from(q, v, dt)
            d = self._stop_distances(path, floor)
            if d is not None:
                self._stop_path, self._stop_d, self._stop_dt = path, d, dt
                return q, v, alpha != 1.0
        # brake along the path checked last
        if len(self._stop_path) > 1:
            self._stop_path, self._stop_d = self._stop_path[1:], self._stop_d[1:]
        self._stop_dt = dt
        q = self._stop_path[0].copy()
        return q, (q - self.q) / dt, True

    def stats(self) -> dict[str, int]:
        return dict(self.counts)
