"""The whole-body gan (issue 21): the legs and floating base in both domains, the root channels, the base
rebuilt from them, the planted feet, and a tiny whole-body training that retargets a real walk offline.

Real MuJoCo and real mink (the robot data of the whole body is mink's); the human clips are the shared
Bandai walks (skipped where ../shared is absent)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import load_robot, shared_clip  # noqa: E402


WALK = "bandai2/dataset-2_walk_active_001.bvh"


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


@pytest.fixture(scope="module")
def walk():
    return shared_clip(WALK, 5.0)


@pytest.fixture(scope="module")
def mink_walk(g1, walk):
    """mink's whole body on the walk: joints and root pose, and the whole-body targets (contacts)."""
    from retargetkit import registry
    from retargetkit.context import BuildContext
    from retargetkit.retargeting.targets import TargetBuilder
    from retargetkit.retargeting.whole_body import WholeBodyTargetBuilder

    mk = registry.build("retargeter", "mink", {}, BuildContext(robot=g1, human=walk.skeleton, fps=walk.fps, key="ik"))
    traj = mk.retarget(walk)
    wb = WholeBodyTargetBuilder(g1, walk.skeleton, TargetBuilder(g1, walk.skeleton, heading="per_frame")).build(walk)
    return traj, wb


def _robot_domain(g1):
    from retargetkit_gan.domain import make_domain

    return make_domain("robot", g1.intermediate.skeleton, axes=g1.intermediate.axis, root_mode="velocity", feet=True)


# -- root channels -----------------------------------------------------------------------
def test_root_channels_integrate_back_to_the_path():
    from retargetkit_gan import root

    up, fwd = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    t = np.arange(120) / 30.0
    yaw = 0.8 * np.sin(t)
    path = np.stack([np.sin(t) * 2.0, 0.9 + 0.05 * np.sin(5 * t), 1.3 * t], 1)
    ch = root.channels(path, yaw, up, fwd, 30.0)
    back, yaw_back = root.integrate(ch, up, fwd, 30.0, start=path[0], yaw0=yaw[0])
    np.testing.assert_allclose(back, path, atol=1e-9)
    np.testing.assert_allclose(yaw_back, yaw, atol=1e-9)
    # heading frame: walking straight ahead along the heading reads as forward speed only
    straight = root.channels(np.stack([np.zeros_like(t), np.zeros_like(t), 1.2 * t], 1), np.zeros_like(t), up, fwd, 30.0)
    np.testing.assert_allclose(straight[:, 0], 1.2, atol=1e-9)
    np.testing.assert_allclose(straight[:, 1:], 0.0, atol=1e-9)


# -- the human's legs ----------------------------------------------------------------------
def test_human_whole_body_keeps_the_legs_at_a_t_pose_rest(walk):
    from retargetkit_gan.domain import make_domain
    from retargetkit_gan.human import build_upper_body

    upper = build_upper_body(walk.skeleton, walk, legs=True)
    sk = upper.skeleton
    for name in ("UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L", "Toes_R_tip"):
        assert name in sk.names
    assert build_upper_body(walk.skeleton, walk).skeleton.n_joints < sk.n_joints  # the upper body has none
    up = upper.up
    knee, foot, toes = (sk.offsets[sk.names.index(n)] for n in ("LowerLeg_L", "Foot_L", "Toes_L"))
    # at rest the shin hangs down and the foot points forward (the robot's T-pose has the soles flat)
    assert knee @ up / np.linalg.norm(knee) < -0.9 and foot @ up / np.linalg.norm(foot) < -0.9
    assert toes @ upper.forward / np.linalg.norm(toes) > 0.7
    dom = make_domain("human", sk, root_mode="velocity", real_joints=upper.real_joints, feet=True)
    assert [e.role for e in dom.end_effectors] == ["head", "left_hand", "right_hand", "left_foot", "right_foot"]
    assert sk.names[dom.end_effectors[3].base] == "UpperLeg_L"


# -- the robot's base through the features and back ------------------------------------------
def test_robot_features_rebuild_mink_base(g1, mink_walk):
    """mink's base through the robot domain's features (tilt, root channels) and back through
    :func:`base_pose` with the human's heading: within a centimetre and 2 degrees all along the walk (mink's
    base follows that heading to within 1.5 degrees)."""
    from retargetkit_gan.data import robot_clip_features
    from retargetkit_gan.whole_body import base_pose

    traj, wb = mink_walk
    dom = _robot_domain(g1)
    f = robot_clip_features(traj.q, g1.joint_names, g1, dom, traj.root_pos, traj.root_quat, traj.fps)
    f = f.reshape(traj.n_frames, dom.n_slots, 4)
    k = [i for i, (a, _) in enumerate(dom.edges) if a == 0]
    assert len(k) == 3  # the waist and both hips leave the root: each carries the base's tilt
    np.testing.assert_allclose(np.abs(np.sum(f[:, k[0]] * f[:, k[1]], -1)), 1.0, atol=1e-9)
    assert 0.5 < float(np.mean(f[:, -1, 0])) < 2.0  # a walk forward: forward speed (m/s)
    pos, quat = base_pose(g1, f[:, k[0]], f[:, -1], wb.root_yaw, traj.root_pos[0], traj.fps)
    assert np.abs(pos - traj.root_pos).max() < 0.01
    angle = 2 * np.degrees(np.arccos(np.clip(np.abs(np.sum(quat * traj.root_quat, -1)), 0, 1)))
    assert angle.max() < 2.0, angle.max()


def test_foot_planter_holds_the_planted_toes(g1, mink_walk):
    """The base rebuilt from the features leaves millimetres of error, which slides every planted sole by
    more than 1 cm/s; the foot refinement holds them all, as the IK does (before its joint limits were
    inside the solve, the double support where a limit undid the step slid 6 % here)."""
    from retargetkit.evaluation.whole_body import whole_body_metrics
    from retargetkit.trajectory import JointTrajectory
    from retargetkit_gan.data import robot_clip_features
    from retargetkit_gan.whole_body import FootPlanter, base_pose

    traj, wb = mink_walk
    dom = _robot_domain(g1)
    f = robot_clip_features(traj.q, g1.joint_names, g1, dom, traj.root_pos, traj.root_quat, traj.fps)
    f = f.reshape(traj.n_frames, dom.n_slots, 4)
    k = [i for i, (a, _) in enumerate(dom.edges) if a == 0][0]
    # a drifting base: the network's velocity is never exact (5 % too fast here)
    ch = f[:, -1].copy()
    ch[:, 0] *= 1.05
    pos, quat = base_pose(g1, f[:, k], ch, wb.root_yaw, traj.root_pos[0], traj.fps)
    score = lambda q, p, r: whole_body_metrics(g1, JointTrajectory(g1.joint_names, traj.times, q, root_pos=p,
                                                                   root_quat=r), wb)
    before = score(traj.q, pos, quat)
    q2, p2, r2, info = FootPlanter(g1).run(traj.q, pos, quat, {s: ft.contact for s, ft in wb.feet.items()})
    after = score(q2, p2, r2)
    assert before["foot_sliding_share"] > 0.3
    assert after["foot_sliding_share"] == 0.0, after["foot_sliding_share"]
    assert after["penetration_share"] == 0.0
    assert info["base_moved_cm_mean"] > 0.0
    # the arms and waist are left as they were
    legs = g1.leg_joint_indices()
    others = np.setdiff1d(np.arange(g1.n_joints), legs)
    np.testing.assert_array_equal(q2[:, others], traj.q[:, others])


def test_foot_planter_keeps_the_legs_apart(g1):
    """Knees crossed 6 cm into each other (both hips rolled inward), no foot planted: one frame of the
    foot refinement parts them to about the margin; the arms and waist are not its to move."""
    from retargetkit_gan.whole_body import FootPlanter

    planter = FootPlanter(g1)
    names = list(g1.joint_names)
    q = np.array(g1.home, dtype=np.float64)
    q[names.index("left_hip_roll_joint")], q[names.index("right_hip_roll_joint")] = -0.3, 0.3
    assert planter.legs_apart.contact_rows(q, 0.0)[1].min() < -0.05
    kin = g1.kinematics
    q0 = kin.model.qpos0
    out, _, _ = planter.step(q, q0[kin.root_adr:kin.root_adr + 3] + [0.0, 0.0, 0.1],
                             q0[kin.root_adr + 3:kin.root_adr + 7], {"left": False, "right": False})
    _, dist = planter.legs_apart.contact_rows(out, 0.0)
    assert len(dist) == 0, dist  # no pair in contact
    others = np.setdiff1d(np.arange(g1.n_joints), planter.leg_joints)
    np.testing.assert_array_equal(out[others], q[others])


# -- a tiny whole-body training, then the retargeter on the walk ------------------------------
@pytest.fixture(scope="module")
def tiny_whole(tmp_path_factory, g1, walk, mink_walk):
    from retargetkit_gan.data import WindowSet, human_features, robot_clip_features
    from retargetkit_gan.domain import make_domain
    from retargetkit_gan.human import build_upper_body
    from retargetkit_gan.training.config import TrainConfig
    from retargetkit_gan.training.trainer import Trainer

    tmp = tmp_path_factory.mktemp("gan_whole")
    upper = build_upper_body(walk.skeleton, walk, legs=True)
    dom_h = make_domain("human", upper.skeleton, root_mode="velocity", real_joints=upper.real_joints, feet=True)
    hf = human_features(walk, upper, dom_h, 30.0).astype(np.float32)
    traj, _ = mink_walk
    rf = robot_clip_features(traj.q, g1.joint_names, g1, _robot_domain(g1), traj.root_pos, traj.root_quat,
                             traj.fps).astype(np.float32)
    W = 64
    data = {"upper": upper, "source": walk.skeleton,
            "human_train": WindowSet.from_clips([hf], ["walk"], W, dom_h.n_slots, True, True),
            "robot_train": WindowSet.from_clips([rf], ["walk_mink"], W, _robot_domain(g1).n_slots, False, True),
            "val": [("walk", hf)]}
    cfg = TrainConfig.from_data({
        "run_dir": str(tmp / "run"), "robot": "g1",
        "model": {"body": "whole", "root": "velocity"},
        "train": {"steps": 4, "batch": 4, "lr": 1e-3, "seed": 0, "history": 4, "threads": 1, "device": "cpu"},
        "validate": {"every": 4, "clips": 1}, "checkpoint": {"every": 4, "keep": 1}, "log": {"every": 2},
        "loss": {"cycle": 2000.0, "root": 20.0, "orient": 20.0, "limits": 100.0},
    })
    tr = Trainer(cfg, progress=False, datasets=data)
    first = tr.train_step()
    tr.run(steps=3)
    tr.save()
    return tr, first


def test_whole_body_training_has_the_root_term(tiny_whole):
    tr, first = tiny_whole
    assert first["root"] > 0 and np.isfinite(first["total"])
    assert tr.setup.leg_length("r") < tr.setup.leg_length("h")  # G1's legs are shorter than the human's


def test_whole_body_gan_retargets_a_walk_with_its_base(g1, walk, tiny_whole):
    from retargetkit.evaluation.whole_body import whole_body_metrics
    from retargetkit_gan.retargeter import GANRetargeter

    tr, _ = tiny_whole
    gan = GANRetargeter(g1, walk.skeleton, tr.run_dir / "model.safetensors")
    out = gan.retarget(walk)
    assert out.has_root and out.n_frames == walk.n_frames
    assert np.isfinite(out.q).all() and np.isfinite(out.root_pos).all()
    np.testing.assert_allclose(np.linalg.norm(out.root_quat, axis=1), 1.0, atol=1e-6)
    targets = gan.targets(walk).whole_body
    w = whole_body_metrics(g1, out, targets)
    assert "gan_feet" in out.info
    gan.planter = None  # the network's own base, no planted feet
    raw = whole_body_metrics(g1, gan.retarget(walk), targets)
    # whatever the (barely trained) network says, the refinement holds the planted toes and the floor
    assert w["foot_sliding_share"] == 0.0 < raw["foot_sliding_share"], (w["foot_sliding_share"], raw["foot_sliding_share"])
    assert w["penetration_share"] < raw["penetration_share"] or raw["penetration_share"] == 0.0


def test_whole_body_gan_streams_with_its_base(g1, walk, tiny_whole):
    """Live, frame by frame (what teleop sends): causal contacts and heading, the base integrated step by
    step, the feet held; the first root pose is the standing one."""
    from retargetkit.evaluation.whole_body import whole_body_metrics
    from retargetkit_gan.retargeter import GANRetargeter

    tr, _ = tiny_whole
    gan = GANRetargeter(g1, walk.skeleton, tr.run_dir / "model.safetensors")
    gan.reset()
    standing = gan.root_pose()
    np.testing.assert_allclose(standing[0], g1.kinematics.model.qpos0[:3])
    live = gan.retarget_live(walk)
    assert live.has_root and np.isfinite(live.root_pos).all() and np.isfinite(live.q).all()
    # a standing pelvis all along (the barely trained network does not stride: its held feet keep it in place)
    assert 0.5 < live.root_pos[:, 2].min() and live.root_pos[:, 2].max() < 0.95
    w = whole_body_metrics(g1, live, gan.targets(walk).whole_body)
    assert w["foot_sliding_share"] < 0.15, w["foot_sliding_share"]
    assert w["penetration_share"] < 0.05, w["penetration_share"]


def test_whole_body_live_refinement_holds_the_legs(g1, walk, tiny_whole):
    """Live, the upper body is refined on the newest frame (hands, orientation, self-contact) while the legs
    stay the network's: the feet's refinement places them after."""
    from retargetkit_gan.refine import RefineConfig
    from retargetkit_gan.retargeter import GANRetargeter

    tr, _ = tiny_whole
    gan = GANRetargeter(g1, walk.skeleton, tr.run_dir / "model.safetensors", refine=RefineConfig())
    assert gan.stream_refine
    fr = gan._frame_refiner
    assert sorted(fr.frozen) == sorted(gan.planter.leg_joints)
    q_net = np.array(g1.home, dtype=np.float64)
    f = gan._whole_frame_features(walk.slice(0, 1))
    q = fr(q_net, fr.human_targets(f), q_net + 0.05)
    np.testing.assert_array_equal(q[fr.frozen], q_net[fr.frozen])
    assert np.abs(np.delete(q - q_net, fr.frozen)).max() > 1e-3  # the rest moved
    live = gan.retarget_live(walk)
    assert live.has_root and np.isfinite(live.q).all()


def test_whole_body_model_config_pairs_body_and_root():
    from retargetkit.errors import ConfigError
    from retargetkit_gan.model import ModelConfig

    with pytest.raises(ConfigError, match="root"):
        ModelConfig.from_data({"body": "whole", "root": "none"})
    with pytest.raises(ConfigError, match="root"):
        ModelConfig.from_data({"body": "upper", "root": "velocity"})
    assert ModelConfig.from_data({"body": "whole", "root": "velocity"}).whole


def test_whole_body_model_refuses_a_fixed_base(robot):
    from retargetkit.errors import CheckpointError
    from retargetkit_gan.human import build_upper_body
    from retargetkit_gan.model import GANSetup, ModelConfig

    walk = shared_clip(WALK, 1.0)
    upper = build_upper_body(walk.skeleton, walk, legs=True)
    with pytest.raises(CheckpointError, match="floating-base"):
        GANSetup(robot, upper, ModelConfig.from_data({"body": "whole", "root": "velocity"}), with_discriminators=False)
