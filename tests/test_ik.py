"""The IK retargeters (mink, placo) on the Torobo bundle with real clips: real solvers, no mocks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import shared_clip, shared_path

pytest.importorskip("mink")
pytest.importorskip("placo")

from retargetkit.formats.bvh import read_bvh  # noqa: E402
from retargetkit.context import BuildContext  # noqa: E402
from retargetkit.errors import ConfigError  # noqa: E402
from retargetkit.retargeting.targets import REQUIRED_ROLES  # noqa: E402

EE = ("head", "left_hand", "right_hand")
#: arm-driven Bandai clips (feasible within Torobo's velocity limits), and mocopi chair.bvh (first 10 s)
ARM_CLIPS = (
    "bandai2/dataset-2_raise-up-both-hands_feminine_001.bvh",
    "bandai2/dataset-2_wave-both-hands_normal_001.bvh",
    "bandai2/dataset-2_wave-left-hand_feminine_001.bvh",
)
CHAIR = "mocopi/chair.bvh"
BACKENDS = ("mink", "placo")


def load_clip(rel: str, seconds: float = 10.0):
    return shared_clip(rel, seconds)


def build(name: str, robot, human, config=None, key: str = "retargeters[0]"):
    """Through the registered factory, as a pipeline builds it."""
    from retargetkit import registry

    ctx = BuildContext(robot=robot, human=human, key=key)
    return registry.build("retargeter", name, dict(config or {"type": name}), ctx)


@pytest.fixture(scope="module")
def results(robot):
    """clip -> backend -> (trajectory, targets, frame positions (T, 3, 3) of EE)."""
    out = {}
    for rel in ARM_CLIPS + (CHAIR,):
        motion = load_clip(rel)
        out[rel] = {}
        for name in BACKENDS:
            rt = build(name, robot, motion.skeleton)
            traj = rt.retarget(motion)
            targets = rt.targets(motion)
            pos = robot.kinematics.trajectory(traj.q, [robot.end_effectors[r] for r in EE]
                                              + ["left_shoulder", "right_shoulder"])
            out[rel][name] = (traj, targets, pos, motion)
    return out


def ee_errors(robot, targets, pos) -> dict[str, np.ndarray]:
    """Per role: distance to the target, arms relative to the shoulder (where the targets are)."""
    out = {}
    for k, r in enumerate(EE):
        frame = robot.end_effectors[r]
        got = pos[:, k]
        if frame in targets.arm_bases:
            got = got - pos[:, 3 + ("left", "right").index(r.split("_")[0])]
        out[r] = np.linalg.norm(got - targets.relative(frame), axis=-1)
    return out


@pytest.mark.parametrize("name", BACKENDS)
def test_registered_with_required_roles(robot, name):
    from retargetkit import registry

    assert name in registry.all_registered("retargeter")
    rt = build(name, robot, load_clip(ARM_CLIPS[0], 0.2).skeleton)
    assert rt.required_roles == REQUIRED_ROLES


@pytest.mark.parametrize("rel", ARM_CLIPS + (CHAIR,))
@pytest.mark.parametrize("name", BACKENDS)
def test_limits_finite_and_timed(robot, results, rel, name):
    traj, _, _, motion = results[rel][name]
    q = traj.q
    assert q.shape == (motion.n_frames, robot.n_joints)
    assert traj.joint_names == robot.joint_names
    assert np.all(np.isfinite(q))
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    assert int(((q < lo) | (q > hi)).sum()) == 0
    vel = np.abs(np.diff(q, axis=0)) * motion.fps
    assert np.all(vel <= robot.velocity_limits * 1.001), f"max velocity ratio {np.max(vel / robot.velocity_limits):.4f}"
    assert traj.compute_s is not None and traj.compute_s.shape == (motion.n_frames,)
    assert np.all(traj.compute_s > 0)
    assert traj.info["solver_failures"] == 0


@pytest.mark.parametrize("rel", ARM_CLIPS)
@pytest.mark.parametrize("name", BACKENDS)
def test_follows_the_human_limb_relative(robot, results, rel, name):
    """Hands where the human's are relative to the shoulders at the robot's proportions (the
    limb-relative error): within 9 cm RMS on these arm clips (the old world-point defaults: 9-18 cm;
    the Torobo torso's bulk keeps the hands off the chest where the human brings them close),
    the head within 4 cm, and the head's own target tracked to 1 cm."""
    from retargetkit.evaluation.limb_error import human_limbs, limb_relative_errors_cm, robot_limbs, robot_positions_m
    from retargetkit.retargeting.targets import TargetBuilder

    traj, targets, pos, motion = results[rel][name]
    ref = TargetBuilder(robot, motion.skeleton).human_world(motion)
    err = limb_relative_errors_cm(ref, human_limbs(motion.skeleton), robot_positions_m(robot, traj), robot_limbs(robot))
    assert err["head"] < 4.0 and err["left_hand"] < 9.0 and err["right_hand"] < 9.0, err
    assert ee_errors(robot, targets, pos)["head"].mean() < 0.01


@pytest.mark.parametrize("rel", ARM_CLIPS + (CHAIR,))
def test_mink_and_placo_agree(robot, results, rel):
    """The two back ends solve the same problem: their hands are closer to each other than to the targets."""
    per = results[rel]
    errs = {n: ee_errors(robot, per[n][1], per[n][2]) for n in BACKENDS}
    for k, role in enumerate(EE):
        if role == "head":
            continue
        diff = np.linalg.norm(per["mink"][2][:, k] - per["placo"][2][:, k], axis=-1).mean()
        to_human = min(errs[n][role].mean() for n in BACKENDS)
        assert diff < to_human, f"{role}: mink-placo {diff * 100:.3f} cm, error to human {to_human * 100:.3f} cm"


def test_options_mean_the_same_in_both_backends(robot):
    """Gains, smoothing and hand-orientation tasks: the same config gives the same motion in mink and placo."""
    motion = load_clip(CHAIR, 3.0)  # mocopi: its rest pose is a T-pose, as hand orientation needs
    config = {"gains": {"position": 0.5, "orientation": 0.5, "posture": 0.5}, "iterations": 3,
              "weights": {"velocity": 0.5, "acceleration": 0.5, "hand_orientation": 0.5, "left_wrist": 1.0}}
    q = {n: build(n, robot, motion.skeleton, {"type": n, **config}).retarget(motion).q for n in BACKENDS}
    pos = {n: robot.kinematics.trajectory(q[n], ["left_hand", "right_hand"]) for n in BACKENDS}
    assert np.linalg.norm(pos["mink"] - pos["placo"], axis=-1).mean() < 0.002  # m


@pytest.mark.parametrize("name", BACKENDS)
def test_self_collision_avoidance(robot, results, name):
    """chair.bvh rests the hands on the lap, inside Torobo's bulkier torso: the default config keeps bodies apart."""
    from retargetkit.evaluation.metrics import self_collisions

    traj = results[CHAIR][name][0]
    assert self_collisions(robot, traj)["self_collision_frames"] == 0
    motion = load_clip(CHAIR, 40.0)  # the whole clip: it rests the hands on the lap
    off = build(name, robot, motion.skeleton, {"type": name, "self_collision": False}).retarget(motion)
    assert self_collisions(robot, off)["self_collision_frames"] > 0  # the check above is not vacuous


@pytest.mark.parametrize("name", BACKENDS)
def test_unreachable_targets_stay_finite_and_in_range(robot, name):
    motion = load_clip(ARM_CLIPS[1], 3.0)
    rt = build(name, robot, motion.skeleton, {"type": name, "scale": {"all": 3.0}})
    traj = rt.retarget(motion)
    q = traj.q
    assert np.all(np.isfinite(q))
    assert np.all((q >= robot.joint_ranges[:, 0]) & (q <= robot.joint_ranges[:, 1]))
    assert np.all(np.abs(np.diff(q, axis=0)) * motion.fps <= robot.velocity_limits * 1.001)
    targets = rt.builder.build(motion)
    assert np.linalg.norm(targets.position("left_hand") - targets.position("torso"), axis=-1).max() > 1.5  # really out of reach


@pytest.mark.parametrize("name", BACKENDS)
def test_nonfinite_input_frames_are_held(robot, name):
    """NaN/inf in the human data: finite, in-range output, and one bad frame does not spoil the rest."""
    from dataclasses import replace

    motion = load_clip(ARM_CLIPS[1], 2.0)
    rot, root = motion.rotations.copy(), motion.root_translation.copy()
    rot[0:2] = np.nan
    rot[10:15, 8] = np.nan
    root[30] = np.inf
    bad = replace(motion, rotations=rot, root_translation=root)
    rt = build(name, robot, motion.skeleton)
    with np.errstate(invalid="ignore"):
        traj = rt.retarget(bad)
        rt.reset()
        live = np.stack([rt.step(bad.slice(t, t + 1)) for t in range(bad.n_frames)])
    for q in (traj.q, live):
        assert np.all(np.isfinite(q))
        assert np.all((q >= robot.joint_ranges[:, 0]) & (q <= robot.joint_ranges[:, 1]))
    assert traj.info["nonfinite_input_frames"] == 8
    good = rt.retarget(motion).q
    hands = [robot.kinematics.trajectory(q[-10:], ["left_hand", "right_hand"]) for q in (traj.q, good)]
    assert np.linalg.norm(hands[0] - hands[1], axis=-1).max() < 0.03  # back on track after the bad frames


@pytest.mark.parametrize("heading", ["per_frame", "first_frame", "low_pass"])
@pytest.mark.parametrize("name", BACKENDS)
def test_step_matches_retarget_and_reset(robot, name, heading):
    """Live stepping (targets from the last frame of each call) reproduces the causal offline result."""
    motion = load_clip(ARM_CLIPS[2], 1.0)
    rt = build(name, robot, motion.skeleton, {"type": name, "heading": heading, "offline_velocity": "causal"})
    offline = rt.retarget(motion).q
    rt.reset()
    live = np.stack([rt.step(motion.slice(max(0, t - 4), t + 1)) for t in range(motion.n_frames)])
    np.testing.assert_allclose(live, offline, atol=1e-6)
    # reset(q0) warm-starts from q0 (clamped into range), NaN entries fall back to home
    q0 = robot.joint_ranges[:, 1] + 1.0
    q0[0] = np.nan
    rt.reset(q0)
    q = rt.step(motion.slice(0, 1))
    assert np.all(np.isfinite(q)) and np.all(q <= robot.joint_ranges[:, 1])


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("config, key", [
    ({"weights": {"hed": 1.0}}, "retargeters[0].weights.hed"),
    ({"iteratons": 3}, "retargeters[0].iteratons"),
    ({"gains": {"position": 2.0}}, "retargeters[0].gains.position"),
    ({"scale": {"arm": 1.2}}, "retargeters[0].scale.arm"),
    ({"heading": "sideways"}, "retargeters[0].heading"),
])
def test_config_errors_name_the_key(robot, name, config, key):
    human = load_clip(ARM_CLIPS[0], 0.2).skeleton
    with pytest.raises(ConfigError) as info:
        build(name, robot, human, {"type": name, **config})
    assert info.value.key == key
    assert key in str(info.value)


@pytest.mark.parametrize("name", BACKENDS)
def test_hand_orientation_needs_a_tpose(robot, name, tmp_path):
    """Bandai's rest pose has every bone along local +X: without its profile's tpose table hand
    rotations cannot be calibrated. Asked for explicitly that is an error; by default the task is off."""
    import yaml

    from retargetkit.humans.profiles import profile_motion

    src = Path(__file__).resolve().parents[1] / "plugins" / "retargetkit_humans" / "profiles" / "bandai.yaml"
    data = yaml.safe_load(src.read_text())
    data.pop("tpose")
    data["name"] = "bandai_no_tpose"
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(data))
    motion = profile_motion(read_bvh(shared_path("data", "human", *ARM_CLIPS[0].split("/"))), str(tmp_path / "p.yaml"))
    with pytest.raises(ConfigError, match="T-pose") as info:
        build(name, robot, motion.skeleton, {"type": name, "weights": {"hand_orientation": 1.0}})
    assert info.value.key == "retargeters[0].weights.hand_orientation"
    rt = build(name, robot, motion.skeleton)  # the default: the task is off, and the trajectory says why
    assert "T-pose" in rt.retarget(motion.slice(0, 3)).info["hand_orientation"]


def test_solver_is_validated_for_mink_only(robot):
    human = load_clip(ARM_CLIPS[0], 0.2).skeleton
    with pytest.raises(ConfigError, match=r"retargeters\[0\]\.solver"):
        build("mink", robot, human, {"type": "mink", "solver": "nosuchsolver"})
    with pytest.raises(ConfigError, match=r"retargeters\[0\]\.solver"):
        build("placo", robot, human, {"type": "placo", "solver": "daqp"})


def test_urdf_export_matches_mujoco(robot):
    """placo on the exported URDF puts every bundle frame where MuJoCo does."""
    import placo

    from retargetkit_placo.urdf import bundle_to_urdf

    text, links = bundle_to_urdf(robot)
    wrapper = placo.RobotWrapper("", 0, text)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(robot.joint_ranges[:, 0], robot.joint_ranges[:, 1])
        for n, v in zip(robot.joint_names, q):
            wrapper.set_joint(n, float(v))
        wrapper.update_kinematics()
        expected = robot.kinematics.frame_positions(q)
        for frame, link in links.items():
            np.testing.assert_allclose(wrapper.get_T_world_frame(link)[:3, 3], expected[frame], atol=1e-9)
        for n, (lo, hi) in zip(robot.joint_names, robot.joint_ranges):
            np.testing.assert_allclose(wrapper.get_joint_limits(n), [lo, hi])
    # collision geometry on request: primitives kept, a capsule as a cylinder and two spheres
    import mujoco

    model = robot.kinematics.model
    body = "left_arm/link_4"
    text, _ = bundle_to_urdf(robot, collision_bodies={body})
    wrapper = placo.RobotWrapper("", 0, text)
    shapes = sorted(type(g.geometry).__name__ for g in wrapper.collision_model.geometryObjects)
    b = model.body(body).id
    types = [int(model.geom_type[g]) for g in range(model.ngeom) if model.geom_bodyid[g] == b]
    n_caps = types.count(int(mujoco.mjtGeom.mjGEOM_CAPSULE))
    assert len(shapes) == len(types) + 2 * n_caps and shapes.count("Sphere") >= 2 * n_caps
