"""The gan's refinement at inference, its self-collision term, training augmentations and model choice."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from retargetkit.kinematics import rotations as rot  # noqa: E402
from retargetkit.errors import ConfigError  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "retargetkit" / "data" / "demo.bvh"


@pytest.fixture(scope="module")
def demo():
    from retargetkit_gan.data import read_human_clip

    return read_human_clip(DEMO, "mocopi")


def _gan(robot, human, **cfg):
    from retargetkit import registry
    from retargetkit.context import BuildContext

    from retargetkit_gan.retargeter import default_checkpoint

    if default_checkpoint(robot, human) is None:
        pytest.skip("the torobo bundle ships no GAN model")
    return registry.build("retargeter", "gan", cfg, BuildContext(robot=robot, human=human, fps=30.0, key="retargeters[0]"))


# -- augmentations ------------------------------------------------------------------------------
def test_mirror_reflects_positions_and_is_an_involution(demo):
    from retargetkit_gan.data import mirror_motion, mirror_pairs
    from retargetkit_gan.human import build_upper_body

    ub = build_upper_body(demo.skeleton)
    hm = ub.convert(demo)
    pairs = mirror_pairs(hm.skeleton)
    names = hm.skeleton.names
    assert names[pairs[names.index("l_hand")]] == "r_hand" and pairs[0] == 0  # sides swap, the midline stays
    left = np.cross(ub.up, ub.forward)
    M = np.eye(3) - 2 * np.outer(left, left)
    asym = np.abs(hm.skeleton.offsets[pairs] @ M.T - hm.skeleton.offsets).max()
    mm = mirror_motion(hm, pairs, left)
    p0, _ = hm.world()
    p1, _ = mm.world()
    # every joint lands where its partner's reflection is (up to the rig's own asymmetry)
    assert np.abs(p1 - p0[:, pairs] @ M.T).max() <= 10 * asym + 1e-6
    back = mirror_motion(mm, pairs, left)
    assert np.allclose(np.abs(np.sum(back.rotations * hm.rotations, -1)), 1.0, atol=1e-9)


def test_time_scale_and_global_yaw(demo):
    from retargetkit.kinematics.motion import Motion

    from retargetkit_gan.data import human_features, time_scaled
    from retargetkit_gan.domain import make_domain
    from retargetkit_gan.human import build_upper_body

    fast = time_scaled(demo, 2.0, 30.0)
    assert fast.fps == 30.0 and abs(fast.duration - demo.duration / 2) < 0.05
    ub = build_upper_body(demo.skeleton)
    dom = make_domain("human", ub.skeleton)
    # a global yaw of the whole capture leaves the features unchanged: the heading is removed per frame
    # (so yaw augmentation is a no-op for this model by construction)
    qy = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.array(1.1))
    r = demo.rotations.copy()
    r[:, 0] = rot.multiply(qy[None], r[:, 0])
    turned = Motion(demo.skeleton, r, rot.rotate(qy, demo.root_translation), demo.fps)
    a = human_features(demo, ub, dom, 30.0)
    b = human_features(turned, ub, dom, 30.0)
    edges = (a.shape[1] // 4 - 1) * 4
    assert np.allclose(np.abs(np.sum((a[:, :edges] * b[:, :edges]).reshape(len(a), -1, 4), -1)), 1.0, atol=1e-6)


def test_training_reads_folders_augments_and_adapts(tmp_path):
    """human.dir as a list, mirror + time-scale variants, and a model human skeleton of another profile."""
    import yaml

    from test_gan_ddp import _write_tiny_files

    from retargetkit_gan.training.config import load_config
    from retargetkit_gan.training.trainer import Trainer

    cfg_path = _write_tiny_files(tmp_path)
    base = load_config(cfg_path)
    plain = Trainer(base, progress=False)
    n0 = len(plain.human_train)
    data = yaml.safe_load(cfg_path.read_text())
    (tmp_path / "empty").mkdir()
    data["human"].update(dir=[str(tmp_path / "empty"), data["human"]["dir"]],
                         augment={"mirror": True, "time_scale": [0.5]})
    data["run_dir"] = str(tmp_path / "run2")
    p2 = tmp_path / "aug.yaml"
    p2.write_text(yaml.safe_dump(data))
    aug = Trainer(load_config(p2), progress=False)
    # original + mirrored (same windows) + half speed (about twice the frames: each clip 80 -> ~159 frames)
    extra = len(aug.human_train) - 2 * n0
    assert extra % 3 == 0 and 157 - 63 <= extra // 3 <= 160 - 63, extra
    data["human"]["augment"] = {}
    data["human"]["skeleton"] = {"path": str(DEMO), "profile": "mocopi"}
    data["run_dir"] = str(tmp_path / "run3")
    p3 = tmp_path / "mocopi.yaml"
    p3.write_text(yaml.safe_dump(data))
    moc = Trainer(load_config(p3), progress=False)
    assert moc.upper.skeleton.profile == "mocopi" and "l_hand" in moc.upper.skeleton.names
    assert len(moc.human_train) == n0
    data["human"]["extra"] = [{"path": str(tmp_path / "nope.bvh")}]
    p3.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"human.extra\[0\].path"):
        Trainer(load_config(p3), progress=False)


def test_training_with_the_collision_term(tmp_path):
    from test_gan_ddp import _write_tiny_files

    from retargetkit_gan.training.config import load_config
    from retargetkit_gan.training.trainer import Trainer

    cfg = load_config(_write_tiny_files(tmp_path), ["loss.collision=2000", "train.steps=2"])
    tr = Trainer(cfg, progress=False)
    row = tr.train_step()
    assert "collision" in row and np.isfinite(row["collision"]) and row["collision"] >= 0
    assert np.isfinite(row["total"])


def test_training_with_the_hand_orientation_term(tmp_path):
    """``loss.orient``: a positive, finite term whose gradient reaches the generator, zero for equal hands."""
    from test_gan_ddp import _write_tiny_files

    from retargetkit_gan.hands import TorchHands
    from retargetkit_gan.training.config import load_config
    from retargetkit_gan.training.trainer import Trainer

    cfg = load_config(_write_tiny_files(tmp_path), ["loss.orient=10", "train.steps=2"])
    tr = Trainer(cfg, progress=False)
    assert tr.source_skeleton is not None
    row = tr.train_step()
    assert np.isfinite(row["orient"]) and 0.0 < row["orient"] <= 2.0  # two terms, each at most 1
    th = tr._hands
    assert isinstance(th, TorchHands)
    q = torch.nn.functional.normalize(torch.randn(2, 5, tr.setup.kin["r"].E, 4), dim=-1)
    hands = th.robot(q)
    assert float(th.cost(hands, hands).abs().max()) < 1e-5 and float(th.cost(hands, -hands).abs().max()) < 1e-5  # float32
    x = {"h": tr._batch(tr.human_train, "h", 2), "r": tr._batch(tr.robot_train, "r", 2)}
    s = tr.setup
    out = tr.G(x["h"], x["r"], s.offsets["h"].expand(2, -1), s.offsets["r"].expand(2, -1), None)
    tr.G.zero_grad(set_to_none=True)
    tr._orient_term(x, out).backward()
    assert any(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in tr.G.parameters())
    # without a source skeleton (data built in memory) the term cannot be anchored: one line, not a guess
    tr.source_skeleton, tr._hands = None, None
    with pytest.raises(ConfigError, match="loss.orient"):
        tr._orient_term(x, out)


# -- self-collision term ---------------------------------------------------------------------------
def test_collision_rows_are_the_distance_derivative(robot):
    from retargetkit_gan.collision import SelfCollision

    sc = SelfCollision(robot, robot.joint_names, margin=0.01)
    rng = np.random.default_rng(1)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    checked = 0
    for _ in range(2000):
        q = rng.uniform(lo, hi)
        R, d = sc.contact_rows(q, 0.03)
        if not len(d):
            continue
        dq = rng.normal(size=len(q)) * 1e-4
        before, after = sc.near_contacts(q[None], 0.03), sc.near_contacts((q + dq)[None], 0.2)
        count = lambda cs, k: sum(1 for c in cs if c[1:3] == k)
        for (t, a, b, *_), row, d0 in zip(before, R, d):
            if count(before, (a, b)) == 1 and count(after, (a, b)) == 1:  # one geom pair: the same one
                d1 = next(c[6] for c in after if c[1:3] == (a, b))
                assert abs(d1 - (d0 + row @ dq)) < 2e-6
                checked += 1
        if checked >= 10:
            break
    assert checked >= 10
    # the torch cost is zero far from contact and positive in contact, with a gradient that separates
    home = torch.tensor(robot.home, dtype=torch.float32)[None]
    assert float(sc.cost(home)) == 0.0


def test_streaming_jacobians(robot, demo):
    from retargetkit.kinematics import rotations as rot

    g = _gan(robot, demo.skeleton)
    fr = g._frame_refiner
    assert g.refiner.hands_status == "ok" and fr.hands is not None
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.joint_ranges[:, 0], robot.joint_ranges[:, 1])
    eq = g.setup.jmap.torch_edge_quats(torch.tensor(q, dtype=torch.float32)[None, None], g.setup.kin["r"].E)
    pos, G = fr.fk.fk(q)
    vec = (pos[fr.ee_joint] - pos[fr.ee_base]) / fr.ee_len[:, None]
    assert np.abs(vec - g.refiner.robot_limb(eq)[0, 0].numpy()).max() < 1e-5
    world = g.refiner.torch_hands.robot(eq)[0, 0].numpy()
    assert np.abs(rot.to_matrix(world) - G[fr.hand_joint]).max() < 1e-5  # torch and numpy FK agree
    f = g._features(demo)[100]
    limb_h, hands_h = fr.human_targets(f)
    # the orientation rows are exact near the target (a Gauss-Newton step's linearisation)
    near = [tuple(v) for v in rot.multiply(rot.from_matrix(G[fr.hand_joint]),
                                           rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array([0.01, -0.01])))]
    r, J = fr.residuals(q, limb_h, near)
    eps = 1e-6
    Jn = np.stack([-(fr.residuals(q + eps * np.eye(len(q))[i], limb_h, near)[0] - r) / eps for i in range(len(q))], 1)
    assert np.abs(Jn - J).max() < 5e-3 and np.abs(J).max() > 0.1
    x = torch.as_tensor(f, dtype=torch.float32)[None, :, None]
    ref = g.setup.ee["h"].limb_relative(g.setup.kin["h"](x))[0, 0].numpy()
    assert np.abs(limb_h - ref).max() < 1e-5
    ref_hands = g.refiner.human_hands(g.setup.normalise("h", x))[0, 0].numpy()
    assert np.abs(rot.to_matrix(ref_hands) - rot.to_matrix(np.array(hands_h))).max() < 1e-5
    # the fast path (MuJoCo's kinematics) is the intermediate skeleton's own, rows and residuals alike
    assert fr.bodies is not None
    r2, J2 = fr._skeleton_residuals(q, limb_h, near)
    assert np.abs(r - r2).max() < 1e-5 and np.abs(J - J2).max() < 1e-5
    # ... and a skeleton that does not reproduce the robot's chains is caught (it then keeps its own FK)
    import copy

    from retargetkit_gan.stream_refine import BodySkeleton

    off = copy.copy(fr.fk)
    off.offsets = fr.fk.offsets * 1.1
    points = np.concatenate([fr.ee_joint, fr.ee_base])
    assert BodySkeleton(robot, fr.fk, points, fr.hand_joint).matches(fr.fk, robot)
    assert not BodySkeleton(robot, off, points, fr.hand_joint).matches(off, robot)


@pytest.mark.parametrize("clip", ["demo", "bandai"])
def test_hand_targets_are_the_ik_orientation_targets(robot, demo, clip):
    """The gan's hand target (the human domain's hand rotation from the profile's T-pose) turns the robot
    hand body as the IK's orientation target does (TargetBuilder.hand_rotations), on the mocopi demo
    (mocopi model) and a Bandai clip (Bandai model, whose upper-body rest differs from the profile's
    T-pose at the left hand by about 55 deg: measured 0.05 deg apart after the correction, 54 before)."""
    from retargetkit.retargeting.targets import TargetBuilder

    if clip == "bandai":
        from conftest import shared_path
        from retargetkit.formats.bvh import read_bvh
        from retargetkit.humans.profiles import with_profile

        path = shared_path("data", "human", "bandai2", "dataset-2_wave-both-hands_normal_001.bvh")
        motion = read_bvh(path)
        motion = motion.with_skeleton(with_profile(motion.skeleton))
    else:
        motion = demo
    g = _gan(robot, motion.skeleton)
    fr = g._frame_refiner
    feats = g._features(motion)
    tg = TargetBuilder(robot, motion.skeleton).build(motion)
    kin = robot.kinematics
    A = robot.intermediate.axes_from_robot
    kin.set_q(robot.q_from_mapping(robot.intermediate.tpose))
    worst = 0.0
    for hand, role in enumerate(fr.hands.roles):
        frame = robot.end_effectors[role]
        rest = kin.data.xmat[kin.body_id(robot.frames[frame].body)].reshape(3, 3).copy()
        for t in range(0, len(feats), 10):
            want = A.T @ rot.to_matrix(np.array(fr.human_targets(feats[t])[1][hand])) @ A @ rest
            cos = (np.trace(want.T @ tg.hand_rotations[frame][t]) - 1) / 2
            worst = max(worst, float(np.degrees(np.arccos(np.clip(cos, -1, 1)))))
    assert worst < 1.0, worst


def test_streamed_output_does_not_flip_flop(robot):
    """With a head target Torobo cannot reach exactly, a barely damped streaming step (stream_previous
    0.01) flipped the neck's yaw between two values a velocity limit apart on every frame of this clip
    (measured: 80 such frames on one joint of 110); the default damping has none (0)."""
    from conftest import shared_path
    from retargetkit.evaluation.runner import stream_trajectory
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import with_profile

    motion = read_bvh(shared_path("data", "human", "bandai2", "dataset-2_wave-right-hand_youthful_003.bvh"))
    motion = motion.with_skeleton(with_profile(motion.skeleton))
    motion = motion.slice(90, 200)

    def flips(**refine) -> int:
        q = stream_trajectory(_gan(robot, motion.skeleton, refine=refine), motion).q
        v = np.diff(q, axis=0)
        lim = 0.9 * 0.95 * robot.velocity_limits / motion.fps  # at (nearly) the limit, both ways in a row
        return int(np.max(np.sum((np.abs(v[1:]) > lim) & (np.abs(v[:-1]) > lim) & (v[1:] * v[:-1] < 0), axis=0)))

    assert flips() <= 2
    assert flips(stream_previous=0.01) >= 20  # the failure this guards against is still reproducible


# -- refinement ----------------------------------------------------------------------------------
def test_refinement_follows_the_human_better_within_limits(robot, demo):
    from retargetkit.evaluation.limb_error import human_limbs, limb_relative_errors_cm, robot_limbs, robot_positions_m
    from retargetkit.evaluation.metrics import limit_violations, self_collisions
    from retargetkit.retargeting.targets import TargetBuilder

    clip = demo.slice(0, 400)
    human = TargetBuilder(robot, clip.skeleton).human_world(clip)
    out = {}
    for label, cfg in (("pure", {"refine": False}), ("refined", {})):
        g = _gan(robot, clip.skeleton, **cfg)
        traj = g.retarget(clip)
        ee = limb_relative_errors_cm(human, human_limbs(clip.skeleton), robot_positions_m(robot, traj), robot_limbs(robot))
        lim = limit_violations(robot, traj)
        assert lim["joint_limit_violations"] == 0 and lim["velocity_limit_violations"] == 0, label
        out[label] = (np.mean([ee["left_hand"], ee["right_hand"]]), self_collisions(robot, traj)["self_collision_frames"],
                      g.cycle_error_mm(clip, traj))
    assert out["refined"][0] < 0.8 * out["pure"][0], out  # the hands follow the human's
    assert out["refined"][1] <= out["pure"][1], out
    assert out["refined"][2] < out["pure"][2], out  # and the executed cycle closes better


def test_head_weight_of_the_limb_term_moves_the_head(robot, demo):
    """refine.limb_head weights the head's share of the limb term, offline and streaming: a larger
    weight brings the head nearer the human's (limb-relative)."""
    from retargetkit.evaluation.limb_error import human_limbs, limb_relative_errors_cm, robot_limbs, robot_positions_m
    from retargetkit.retargeting.targets import TargetBuilder

    clip = demo.slice(0, 200)
    human = TargetBuilder(robot, clip.skeleton).human_world(clip)
    head = {}
    for w in (1.0, 8.0):  # (the default is 6)
        g = _gan(robot, clip.skeleton, refine={"limb_head": w})
        ee = limb_relative_errors_cm(human, human_limbs(clip.skeleton), robot_positions_m(robot, g.retarget(clip)),
                                     robot_limbs(robot))
        g.reset()
        live = np.stack([g.step(clip.slice(max(0, t - 63), t + 1)) for t in range(0, 60)])
        head[w] = (ee["head"], live)
    assert head[8.0][0] < head[1.0][0], head
    assert np.abs(head[8.0][1] - head[1.0][1]).max() > 1e-4  # the streaming step weighs it too


def test_refine_config_errors(robot, demo):
    from retargetkit_gan.refine import RefineConfig

    assert RefineConfig.from_mapping(False) is None and RefineConfig.from_mapping(None) == RefineConfig()
    assert RefineConfig.from_mapping({"steps": 3}).steps == 3
    with pytest.raises(ConfigError, match=r"retargeters\[0\].refine.steps: expected an integer >= 0, got -1"):
        _gan(robot, demo.skeleton, refine={"steps": -1})
    with pytest.raises(ConfigError, match=r"retargeters\[0\].refine.stepz: unknown key \(allowed: steps, lr"):
        _gan(robot, demo.skeleton, refine={"stepz": 3})


def test_refine_and_stride_are_read_by_the_reader_without_torch():
    """GANConfig (with RefineConfig, in the light .config) reads refine: true/null (the defaults), false (none)
    or a mapping, with one wording for anything else, and imports no torch."""
    import subprocess
    import sys

    from retargetkit_gan.config import GANConfig
    from retargetkit_gan.refine import RefineConfig

    assert RefineConfig is __import__("retargetkit_gan.config", fromlist=["RefineConfig"]).RefineConfig
    for given, want in ((True, RefineConfig()), (None, RefineConfig()), (False, None), ({"steps": 3}, RefineConfig(steps=3))):
        assert GANConfig.from_data({"refine": given}).refine == want
    assert GANConfig.from_data({}).refine == RefineConfig() and GANConfig.from_data({"stride": 16}).stride == 16
    with pytest.raises(ConfigError, match=r"^g.yaml: refine: expected bool or dict, got 'yes please'$"):
        GANConfig.from_data({"refine": "yes please"}, "g.yaml")
    with pytest.raises(ConfigError, match=r"^g.yaml: refine: expected bool or dict, got 3$"):
        RefineConfig.from_mapping(3, "refine", "g.yaml")
    with pytest.raises(ConfigError, match=r"stride: expected an integer, got 2.5"):
        GANConfig.from_data({"stride": 2.5})
    code = ("import sys; from retargetkit_gan.config import GANConfig; GANConfig.from_data({'refine': {'steps': 3}}); "
            "assert 'torch' not in sys.modules, 'torch imported'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


# -- model by profile ------------------------------------------------------------------------------
def test_shipped_model_chosen_by_input_profile(tmp_path, caplog):
    from retargetkit_gan.retargeter import default_checkpoint, shipped_models

    (tmp_path / "models").mkdir()
    for name, profile in (("gan", "bandai"), ("gan_mocopi", "mocopi")):
        (tmp_path / "models" / f"{name}.safetensors").write_bytes(b"x")
        (tmp_path / "models" / f"{name}.json").write_text(json.dumps({"human_skeleton": {"profile": profile}}))
    bundle = SimpleNamespace(root=tmp_path, plugin_section=lambda name: {})
    assert shipped_models(bundle) == {"bandai": tmp_path / "models" / "gan.safetensors",
                                      "mocopi": tmp_path / "models" / "gan_mocopi.safetensors"}
    assert default_checkpoint(bundle, SimpleNamespace(profile="mocopi")).name == "gan_mocopi.safetensors"
    assert default_checkpoint(bundle, SimpleNamespace(profile="cmu")).name == "gan.safetensors"
    assert default_checkpoint(bundle).name == "gan.safetensors"
    (tmp_path / "models" / "gan_broken.safetensors").write_bytes(b"x")
    (tmp_path / "models" / "gan_broken.json").write_text("{not json")
    with caplog.at_level("WARNING", logger="retargetkit.gan"):
        assert "broken" not in str(shipped_models(bundle))
    assert "gan_broken.safetensors has no readable metadata" in caplog.text


@pytest.mark.parametrize("human, message", [
    ("{dir: 5}", "human.dir: expected str or list, got 5"),
    ("{dir: []}", "human.dir: expected a non-empty list, got []"),
    ("{dir: [a, 3]}", "human.dir[1]: expected str, got 3"),
    ("{augment: {time_scale: [0]}}", "human.augment.time_scale[0]: expected a number in [0.1, 10], got 0"),
    ("{augment: {mirorr: true}}", "human.augment.mirorr: unknown key"),
    ("{extra: [{pth: a.bvh}]}", "human.extra[0].pth: unknown key (allowed: path, profile)"),
    ("{skeleton: {profile: mocopi}}", "human.skeleton.path: missing required key"),
])
def test_bad_human_data_keys_give_one_line(tmp_path, human, message):
    from conftest import run_cli

    cfg = tmp_path / "t.yaml"
    cfg.write_text(f"name: t\nhuman: {human}\n")
    r = run_cli("train", str(cfg))
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
