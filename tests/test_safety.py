"""The safety filter: limits, NaN rejection, watchdog, start-up ramp."""

from __future__ import annotations

import numpy as np
import pytest

from retargetkit.errors import ConfigError
from retargetkit.live.safety import SafetyConfig, SafetyFilter

DT = 0.04


def run(f: SafetyFilter, targets, t0=0.0, age=0.0):
    out = []
    for i, q in enumerate(targets):
        out.append(f.step(q, t0 + i * DT, age))
    return np.array(out)


def check_limits(robot, f, qs):
    assert np.all(qs >= f.lo - 1e-9) and np.all(qs <= f.hi + 1e-9)
    v = np.abs(np.diff(qs, axis=0)) / DT
    assert np.all(v <= robot.velocity_limits + 1e-6)
    a = np.abs(np.diff(qs, n=2, axis=0)) / DT ** 2
    assert np.all(a <= robot.acceleration_limits * 2 + 1e-6)  # two clipped steps


def test_random_targets_stay_within_limits(robot):
    rng = np.random.default_rng(0)
    f = SafetyFilter(robot, SafetyConfig(self_collision=False))
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    targets = [rng.uniform(lo - 1, hi + 1) for _ in range(300)]
    qs = run(f, targets)
    check_limits(robot, f, qs)
    assert f.stats()["position_clamped"] > 0 and f.stats()["velocity_limited"] > 0


def test_random_targets_with_the_collision_check(robot):
    """Never in self-collision; within the ranges and velocity limits. A collision stop may brake
    harder than the acceleration limit, on the blocked ticks only."""
    from retargetkit.evaluation.metrics import self_collisions
    from retargetkit.trajectory import JointTrajectory

    rng = np.random.default_rng(0)
    f = SafetyFilter(robot)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    targets = [rng.uniform(lo - 1, hi + 1) for _ in range(300)]
    qs, blocked = [], []
    for i, q in enumerate(targets):
        before = f.counts.get("collision_blocked", 0)
        qs.append(f.step(q, i * DT))
        blocked.append(f.counts.get("collision_blocked", 0) > before)
    qs = np.array(qs)
    assert sum(blocked) > 0
    assert self_collisions(robot, JointTrajectory(robot.joint_names, np.arange(len(qs)) * DT, qs))["self_collision_frames"] == 0
    assert np.all(qs >= f.lo - 1e-9) and np.all(qs <= f.hi + 1e-9)
    assert np.all(np.abs(np.diff(qs, axis=0)) / DT <= robot.velocity_limits + 1e-6)
    a = np.abs(np.diff(qs, n=2, axis=0)) / DT ** 2
    over = (a > robot.acceleration_limits * 2 + 1e-6).any(axis=1)  # tick i+1 of each second difference
    assert all(blocked[i + 1] or blocked[i + 2] for i in np.flatnonzero(over))


def test_nan_is_rejected_and_last_command_held(robot):
    f = SafetyFilter(robot)
    home = f.q.copy()
    qs = run(f, [home] * 5 + [np.full(robot.n_joints, np.nan)] * 3 + [np.full(robot.n_joints, np.inf)])
    assert np.all(np.isfinite(qs))
    assert np.allclose(qs[-1], home)
    assert f.stats()["nan_rejected"] == 4


def test_startup_ramp_is_slow_then_tracks(robot):
    f = SafetyFilter(robot)
    target = f.home.copy()
    target[robot.joint_index("left_arm/joint_2")] = -1.5
    qs = run(f, [target] * 200)
    i = robot.joint_index("left_arm/joint_2")
    v = np.abs(np.diff(qs[:, i])) / DT
    assert v.max() <= robot.velocity_limits[i] * f.config.startup_speed_scale + 1e-6
    assert abs(qs[-1, i] - target[i]) < 1e-3 and f.started and f.stats()["startup_ramp"] > 10


def test_watchdog_holds_then_homes_then_resumes(robot):
    cfg = SafetyConfig(watchdog_s=0.2, hold_s=0.5, home_speed=0.5)
    f = SafetyFilter(robot, cfg)
    target = f.home.copy()
    j = robot.joint_index("right_arm/joint_4")
    target[j] = 1.5
    run(f, [target] * 150)  # reach it
    reached = f.q.copy()
    assert abs(reached[j] - 1.5) < 1e-3
    t = 150 * DT
    held = [f.step(None, t + k * DT, input_age_s=0.1 + k * DT) for k in range(10)]  # within hold_s
    assert np.allclose(held, reached) and f.state == "hold"
    homing = [f.step(None, t + k * DT, input_age_s=1.0 + k * DT) for k in range(10, 200)]
    assert f.state == "homing"
    assert np.abs(np.diff(np.array(homing)[:, j])).max() / DT <= 0.5 + 1e-6
    assert abs(homing[-1][j] - f.home[j]) < 1e-3
    run(f, [target] * 5, t0=t + 200 * DT)
    assert f.stats()["watchdog_hold"] == 1 and f.stats()["watchdog_home"] == 1 and f.stats()["watchdog_resumed"] == 1


def test_stale_input_counts_as_no_input(robot):
    f = SafetyFilter(robot, SafetyConfig(watchdog_s=0.1))
    target = f.home + 0.3
    qs = [f.step(target, k * DT, input_age_s=5.0) for k in range(20)]
    assert np.allclose(qs[-1], f.home)  # never followed the stale target


def test_config_errors_name_keys():
    with pytest.raises(ConfigError, match="safety.margn: unknown key"):
        SafetyConfig.from_data({"margn": 0.1}, key="safety")
    with pytest.raises(ConfigError, match="safety.velocity_scale"):
        SafetyConfig.from_data({"velocity_scale": 3}, key="safety")
