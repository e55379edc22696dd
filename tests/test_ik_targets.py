"""Issue 10: shoulder-relative arm tasks, the heading filter, hand orientation, metrics from each
retargeter's own targets. Real mink and placo on real clips."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import shared_clip, shared_path

pytest.importorskip("mink")
pytest.importorskip("placo")

from retargetkit.context import BuildContext  # noqa: E402
from retargetkit.retargeting.targets import HEADINGS, HeadingTracker, TargetBuilder  # noqa: E402

WAVE = "bandai2/dataset-2_wave-both-hands_normal_001.bvh"
BACKENDS = ("mink", "placo")


def load(rel: str, seconds: float = 4.0):
    return shared_clip(rel, seconds)


def hands_error_cm(robot, motion, ref, traj) -> float:
    """Both hands' mean limb-relative error (cm) of ``traj`` against the human's world positions ``ref``."""
    from retargetkit.evaluation.limb_error import human_limbs, limb_relative_errors_cm, robot_limbs, robot_positions_m

    e = limb_relative_errors_cm(ref, human_limbs(motion.skeleton), robot_positions_m(robot, traj), robot_limbs(robot))
    return (e["left_hand"] + e["right_hand"]) / 2


def build(name, robot, human, config=None):
    from retargetkit import registry

    return registry.build("retargeter", name, {"type": name, **(config or {})},
                          BuildContext(robot=robot, human=human, key="retargeters[0]"))


@pytest.mark.parametrize("mode", HEADINGS)
def test_heading_tracker_streams_as_a_clip(mode):
    yaw = np.unwrap(np.linspace(0, 9.0, 200) + 0.4 * np.sin(np.linspace(0, 40, 200)))
    wrapped = np.angle(np.exp(1j * yaw))
    whole = HeadingTracker(mode)(wrapped, 30.0)
    t = HeadingTracker(mode)
    parts = np.concatenate([t(wrapped[i:i + 7], 30.0) for i in range(0, 200, 7)])
    np.testing.assert_allclose(parts, whole, atol=1e-12)


def test_low_pass_heading_removes_turning_and_keeps_a_twist():
    fps, n = 30.0, 600
    t = np.arange(n) / fps
    turn = 0.5 * t                      # turning round slowly (0.5 rad/s)
    twist = 0.3 * np.sin(2 * np.pi * 2.0 * t)  # a 2 Hz hip twist
    removed = HeadingTracker("low_pass", tau=1.0)(turn + twist, fps)
    left = (turn + twist - removed)[fps.__int__() * 5:]  # after the filter settles
    # the slow turn leaves a constant lag of tau * rate; the twist stays nearly whole
    assert abs(np.mean(left) - 0.5) < 0.05
    assert np.std(left) > 0.8 * np.std(twist)
    assert np.abs(HeadingTracker("per_frame")(turn + twist, fps) - (turn + twist)).max() < 1e-12


def test_a_frame_without_heading_does_not_stick():
    tr = HeadingTracker("low_pass")
    tr(np.zeros(5), 30.0)
    assert np.isfinite(tr(np.array([np.nan]), 30.0)).all()
    assert np.isfinite(tr(np.array([0.1]), 30.0)).all()


def test_relative_task_jacobian_is_exact_for_a_chest_fixed_target(robot):
    """mink's RelativeSitePositionsTask: its Jacobian is the derivative of R_c^T (p_hand - p_shoulder)
    with the chest-axes target held fixed, which is what placo's relative position task computes."""
    import mink

    from retargetkit.retargeting.ik.model import model_with_frame_sites, shoulder_base_body, site_name
    from retargetkit.retargeting.ik.tasks import RelativeSitePositionsTask

    m = model_with_frame_sites(robot)
    body = shoulder_base_body(m, robot, "left_shoulder")
    task = RelativeSitePositionsTask(m, [site_name("left_hand")], [site_name("left_shoulder")], [body], [1.0])
    task.set_target(0, np.array([0.1, 0.3, -0.2]))
    c = mink.Configuration(m)
    q = m.qpos0 + np.random.default_rng(0).uniform(-0.5, 0.5, m.nq)
    c.update(q)
    J = task.compute_jacobian(c).copy()
    R0 = c.data.xmat[m.body(body).id].reshape(3, 3)
    local = R0.T @ task.target[0]

    def err(qq):
        c.update(qq)
        d = c.data
        R = d.xmat[m.body(body).id].reshape(3, 3)
        return R.T @ (d.site_xpos[m.site(site_name("left_hand")).id] - d.site_xpos[m.site(site_name("left_shoulder")).id]) - local

    e0, h = err(q), 1e-6
    num = np.stack([(err(q + h * np.eye(m.nq)[i]) - e0) / h for i in range(m.nq)], axis=1)
    np.testing.assert_allclose(J, num, atol=1e-5)


@pytest.mark.parametrize("clip", ["bandai2/dataset-2_wave-left-hand_feminine_001.bvh",
                                  "bandai2/dataset-2_raise-up-both-hands_feminine_001.bvh"])
@pytest.mark.parametrize("name", BACKENDS)
def test_shoulder_relative_arms_follow_the_human_better(robot, name, clip):
    """The limb-relative hand error (the human's hands relative to the shoulders at the robot's
    proportions), both hands' mean, is lower with shoulder-relative arm tasks than with world points
    (measured: 6.1 -> 4.2 and 8.6 -> 6.6 cm)."""
    motion = load(clip, 10.0)
    ref = TargetBuilder(robot, motion.skeleton).human_world(motion)
    err = {}
    for arms in ("world", "shoulder"):
        traj = build(name, robot, motion.skeleton, {"arm_tasks": arms}).retarget(motion)
        err[arms] = hands_error_cm(robot, motion, ref, traj)
    assert err["shoulder"] < 0.95 * err["world"], err


def test_mink_and_placo_agree_on_relative_tasks(robot):
    motion = load(WAVE, 3.0)
    pos = {n: robot.kinematics.trajectory(build(n, robot, motion.skeleton).retarget(motion).q,
                                          ["left_wrist", "right_wrist"]) for n in BACKENDS}
    assert np.linalg.norm(pos["mink"] - pos["placo"], axis=-1).mean() < 0.003  # m


@pytest.mark.parametrize("name", BACKENDS)
def test_hand_orientation_task_lowers_orientation_error(robot, name):
    """Bandai's profile has a tpose table, so its hands have orientation targets; the task follows them."""
    from retargetkit.evaluation.metrics import hand_orientation_errors_deg

    motion = load(WAVE, 4.0)
    deg = {}
    for w in (0.0, 1.0):
        rt = build(name, robot, motion.skeleton, {"weights": {"hand_orientation": w}})
        deg[w] = hand_orientation_errors_deg(robot, rt.retarget(motion), rt.targets(motion))
    for hand in ("left_hand", "right_hand"):
        assert deg[1.0][hand]["mean"] < 0.5 * deg[0.0][hand]["mean"], deg
        assert deg[1.0][hand]["mean"] < 20.0, deg


def test_run_writes_metrics_from_the_retargeters_own_targets(robot, tmp_path):
    """metrics.json and targets.csv follow each retargeter's heading and scale, not a default builder's."""
    import subprocess
    import sys

    clip = shared_path("data", "human", *WAVE.split("/"))
    out = tmp_path / "out"
    (tmp_path / "p.yaml").write_text(
        f"source: {{type: bvh, path: '{clip}', stop: 2.0}}\nrobot: torobo\n"
        "retargeters:\n  - {type: mink, name: plain}\n  - {type: mink, name: scaled, scale: {all: 0.8}, heading: keep}\n"
        f"sinks: [{{type: files, dir: '{out}'}}]\n")
    r = subprocess.run([sys.executable, "-m", "retargetkit.cli", "run", str(tmp_path / "p.yaml"), "--quiet"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    plain = json.loads((out / "plain" / "metrics.json").read_text())
    scaled = json.loads((out / "scaled" / "metrics.json").read_text())
    assert scaled["scaling"]["heading"] == "keep" and plain["scaling"]["heading"] == "per_frame"
    ratio = scaled["scaling"]["scales"]["upper_arm"] / plain["scaling"]["scales"]["upper_arm"]
    assert abs(ratio - 0.8) < 1e-9
    assert "hand_orientation_error_deg" in plain and 0.0 < plain["velocity_feasible_share"] <= 1.0
    t_plain = np.loadtxt(out / "plain" / "targets.csv", delimiter=",", skiprows=1)
    t_scaled = np.loadtxt(out / "scaled" / "targets.csv", delimiter=",", skiprows=1)
    assert np.abs(t_plain - t_scaled).max() > 0.01  # the targets differ as the settings do


@pytest.mark.parametrize("name", BACKENDS)
def test_offline_clips_do_not_lag_behind_a_fast_motion(robot, name):
    """On a walk with fast arm swings the causal loop rides its velocity limits a quarter period
    late; offline_velocity: nearest cuts the swing instead: lower limb-relative error, and still no
    velocity, joint-limit or self-collision violations (measured: hands 15.1 / 15.9 -> 9.8 / 10.2 cm)."""
    from retargetkit.evaluation.metrics import limit_violations, self_collisions

    motion = load("bandai2/dataset-2_walk_active_001.bvh", 7.0)
    ref = TargetBuilder(robot, motion.skeleton).human_world(motion)
    err = {}
    for mode in ("causal", "nearest"):
        traj = build(name, robot, motion.skeleton, {"offline_velocity": mode}).retarget(motion)
        err[mode] = hands_error_cm(robot, motion, ref, traj)
        lim = limit_violations(robot, traj)
        assert lim["velocity_limit_violations"] == 0 and lim["joint_limit_violations"] == 0, (mode, lim)
        assert self_collisions(robot, traj)["self_collision_frames"] == 0
    assert err["nearest"] < 0.85 * err["causal"], err
