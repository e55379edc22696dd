"""The safety filter: limits, NaN rejection, watchdog, start-up ramp, the braking collision stop."""

from __future__ import annotations

import numpy as np
import pytest

from retargetkit.errors import ConfigError
from retargetkit.live.safety import SafetyConfig, SafetyFilter

DT = 0.04
# both hands deep in the torso (tests/test_teleop_trust.py, benchmarks/safety.py)
HANDS_IN_TORSO = np.array([0.0, 0.0, 0.0, 1.353, -0.022, -1.5, 1.967, 1.553, 0.465, 1.009, 3.542, -0.132, -1.844, 2.253,
                           -0.161, 0.917, 0.594, 0.0, 0.0, 0.0])


def run(f: SafetyFilter, targets, t0=0.0, age=0.0):
    out = []
    for i, q in enumerate(targets):
        out.append(f.step(q, t0 + i * DT, age))
    return np.array(out)


def check_limits(robot, f, qs, dts=None):
    """Within the ranges, the velocity and the acceleration limits (``dts``: the periods, default all ``DT``)."""
    dts = np.full(len(qs) - 1, DT) if dts is None else np.asarray(dts)
    assert np.all(qs >= f.lo - 1e-9) and np.all(qs <= f.hi + 1e-9)
    v = np.diff(qs, axis=0) / dts[:, None]
    assert np.all(np.abs(v) <= robot.velocity_limits + 1e-6)
    a = np.abs(np.diff(v, axis=0)) / dts[1:, None]  # a velocity changes by at most a * dt in the period it is sent
    assert np.all(a <= robot.acceleration_limits + 1e-6), (a / robot.acceleration_limits).max()


def colliding(robot, qs, dt=DT) -> int:
    from retargetkit.evaluation.metrics import self_collisions
    from retargetkit.trajectory import JointTrajectory

    return self_collisions(robot, JointTrajectory(robot.joint_names, np.arange(len(qs)) * dt, qs))["self_collision_frames"]


def test_random_targets_stay_within_limits(robot):
    rng = np.random.default_rng(0)
    f = SafetyFilter(robot, SafetyConfig(self_collision=False))
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    targets = [rng.uniform(lo - 1, hi + 1) for _ in range(300)]
    qs = run(f, targets)
    check_limits(robot, f, qs)
    assert f.stats()["position_clamped"] > 0 and f.stats()["velocity_limited"] > 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_targets_with_the_collision_check(robot, seed):
    """Never in self-collision, within the ranges, velocity and acceleration limits: the stop brakes."""
    rng = np.random.default_rng(seed)
    f = SafetyFilter(robot)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    qs = run(f, [rng.uniform(lo - 1, hi + 1) for _ in range(300)])
    assert f.stats()["collision_blocked"] > 0
    assert colliding(robot, qs) == 0
    check_limits(robot, f, qs)


def test_hands_driven_into_the_torso_brake_before_it(robot):
    """The scripted motion of benchmarks/safety.py: the arms brake to a stop at the margin, within the limits,
    starting before the first command the old one-tick cut blocked."""
    a = np.clip(np.arange(200) / 50.0, 0, 1)[:, None]
    targets = (1 - a) * robot.home + a * HANDS_IN_TORSO
    f = SafetyFilter(robot)
    qs = run(f, targets)
    assert colliding(robot, targets) > 100 and colliding(robot, qs) == 0
    check_limits(robot, f, qs)
    assert f.stats()["collision_blocked"] > 100
    assert np.abs(qs[-1] - robot.home).max() > 0.5  # still moved towards the target, up to the obstacle
    clearance = [f.collision.min_distance(q, 0.1) for q in qs]
    assert min(clearance) >= f.config.collision_margin - 1e-9
    assert clearance[-1] < 0.02  # and stopped near it, not far off
    assert np.allclose(qs[-5:], qs[-1])  # at rest


def test_braking_with_a_jittery_period(robot):
    """Periods that vary by up to 4 % (the live loop's clock): still no colliding command, and within the
    limits of the period each command is sent in (braking plans with ``brake_scale`` of them)."""
    rng = np.random.default_rng(3)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    a = np.clip(np.arange(200) / 50.0, 0, 1)[:, None]
    blocked = 0
    for targets in ((1 - a) * robot.home + a * HANDS_IN_TORSO, [rng.uniform(lo - 1, hi + 1) for _ in range(300)]):
        dts = rng.uniform(0.96 * DT, 1.04 * DT, len(targets) - 1)
        f = SafetyFilter(robot)
        qs = np.array([f.step(q, t) for q, t in zip(targets, np.concatenate([[0.0], np.cumsum(dts)]))])
        assert colliding(robot, qs) == 0
        check_limits(robot, f, qs, dts)
        blocked += f.stats().get("collision_blocked", 0)
    assert blocked > 100


def test_a_pose_in_contact_may_move_but_never_nearer(robot):
    """A robot started in contact moves towards home (out, until another pair would come nearer), within the
    limits, and is never nearer than it started."""
    f = SafetyFilter(robot, q_current=HANDS_IN_TORSO)
    start = f.collision.min_distance(f.q, 0.1)
    assert start < 0  # in contact
    qs = run(f, [robot.home] * 150)
    d = [f.collision.min_distance(q, 0.1) for q in qs]
    assert min(d) >= start - 1e-9 and d[-1] > start + 0.01
    check_limits(robot, f, qs)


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
