"""Tests of the GAN retargeter plugin (retargetkit_gan): topology, f_r, angles, training, checkpoints."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from retargetkit.kinematics import rotations as rot  # noqa: E402
from retargetkit.errors import CheckpointError  # noqa: E402
from retargetkit.kinematics.motion import Motion  # noqa: E402
from retargetkit.kinematics.skeleton import Skeleton  # noqa: E402
from retargetkit_gan import topology as topo  # noqa: E402
from retargetkit_gan.human import build_upper_body  # noqa: E402

BANDAI_ROLES = {
    "pelvis": "Hips", "spine": "Spine", "chest": "Chest", "neck": "Neck", "head": "Head",
    "left_shoulder": "Shoulder_L", "left_upper_arm": "UpperArm_L", "left_forearm": "LowerArm_L", "left_hand": "Hand_L",
    "right_shoulder": "Shoulder_R", "right_upper_arm": "UpperArm_R", "right_forearm": "LowerArm_R", "right_hand": "Hand_R",
    "left_upper_leg": "UpperLeg_L", "right_upper_leg": "UpperLeg_R",
}
BANDAI_EE = {"head": "Head", "left_hand": "Hand_L", "right_hand": "Hand_R"}


def bandai_like() -> Skeleton:
    """A Bandai-layout skeleton (bones along +-X at rest, like those files), own round numbers."""
    j = [
        ("joint_Root", -1, (0, 0, 0)), ("Hips", 0, (0, 90, 0)), ("Spine", 1, (15, 0, 0)), ("Chest", 2, (9, 0, 0)),
        ("Neck", 3, (16, 0, 0)), ("Head", 4, (6, 0, 0)),
        ("Shoulder_L", 3, (13, 0, 5)), ("UpperArm_L", 6, (5, 0, 0)), ("LowerArm_L", 7, (24, 0, 0)), ("Hand_L", 8, (22, 0, 0)),
        ("Shoulder_R", 3, (13, 0, -5)), ("UpperArm_R", 10, (-5, 0, 0)), ("LowerArm_R", 11, (-24, 0, 0)),
        ("Hand_R", 12, (-22, 0, 0)),
        ("UpperLeg_L", 1, (-2, -6, 0)), ("LowerLeg_L", 14, (39, 0, 0)), ("UpperLeg_R", 1, (-2, 6, 0)),
        ("LowerLeg_R", 16, (-39, 0, 0)),
    ]
    return Skeleton(tuple(n for n, _, _ in j), tuple(p for _, p, _ in j), np.array([o for _, _, o in j], float),
                    "cm", BANDAI_ROLES, BANDAI_EE, ("Spine", "Chest"))


# Global rotations of the Bandai joints at a T-pose facing +Z (Y up): trunk frames map local X -> up.
TRUNK = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], float)
HIPS = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float)
RIGHT = np.diag([1.0, -1.0, -1.0])


def tpose_reference(sk: Skeleton, noise: float = 0.1, seed: int = 0) -> Motion:
    """One frame whose global joint rotations are the T-pose ones, slightly perturbed."""
    rng = np.random.default_rng(seed)
    G = {}
    for name in sk.names:
        if name in ("Hips",):
            m = HIPS
        elif name in ("Spine", "Chest", "Neck", "Head"):
            m = TRUNK
        elif name.endswith("_R") and not name.startswith(("UpperLeg", "LowerLeg")):
            m = RIGHT
        else:
            m = np.eye(3)
        G[name] = rot.multiply(rot.from_axis_angle(rng.normal(size=3) / np.sqrt(3), noise * rng.random()), rot.from_matrix(m))
    local = []
    for j, name in enumerate(sk.names):
        p = sk.parents[j]
        local.append(G[name] if p < 0 else rot.multiply(rot.conjugate(G[sk.names[p]]), G[name]))
    return Motion(sk, np.array(local)[None], np.zeros((1, 3)), 30.0)


@pytest.fixture(scope="module")
def upper():
    sk = bandai_like()
    return build_upper_body(sk, tpose_reference(sk))


@pytest.mark.parametrize("yaw_deg", [43.0, -120.0])
def test_upper_body_rest_does_not_depend_on_the_reference_heading(yaw_deg):
    """The rest rotations come from the reference frame with the performer's facing removed: a reference
    turned 43 deg gave a root rest that could not snap to the axes, and its model pointed every hand 43 deg
    off the human's (a fold's first clip); now the same rest as facing forward."""
    sk = bandai_like()
    ref = tpose_reference(sk)
    q = ref.rotations.copy()
    q[:, 0] = rot.multiply(rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.radians(yaw_deg)), q[:, 0])
    turned = Motion(sk, q, ref.root_translation, ref.fps)
    a, b = build_upper_body(sk, ref), build_upper_body(sk, turned)
    same = np.minimum(np.abs(a.rest_rotations - b.rest_rotations).max(-1), np.abs(a.rest_rotations + b.rest_rotations).max(-1))
    assert same.max() < 1e-6, same


# -- topology -------------------------------------------------------------------------
def test_human_upper_body_rest_and_tips(upper):
    sk = upper.skeleton
    assert sk.names == ("Hips", "Spine", "Chest", "Neck", "Head", "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
                        "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R", "Head_tip", "Hand_L_tip", "Hand_R_tip")
    # rest rotations snapped to the exact T-pose frames despite the perturbed reference
    C = rot.to_matrix(upper.rest_rotations)
    np.testing.assert_allclose(C[0], HIPS, atol=1e-9)
    np.testing.assert_allclose(C[2], TRUNK, atol=1e-9)
    np.testing.assert_allclose(C[6], np.eye(3), atol=1e-9)
    np.testing.assert_allclose(C[10], RIGHT, atol=1e-9)
    # T-pose offsets: spine up, arms sideways, tips one parent bone further
    np.testing.assert_allclose(sk.offsets[sk.index("Spine")], [0, 15, 0], atol=1e-9)
    np.testing.assert_allclose(sk.offsets[sk.index("LowerArm_L")], [24, 0, 0], atol=1e-9)
    np.testing.assert_allclose(sk.offsets[sk.index("LowerArm_R")], [-24, 0, 0], atol=1e-9)
    np.testing.assert_allclose(sk.offsets[sk.index("Hand_R_tip")], [-22, 0, 0], atol=1e-9)


def test_human_conversion_keeps_positions(upper):
    sk = bandai_like()
    rng = np.random.default_rng(1)
    q = rot.normalize(rng.normal(size=(5, sk.n_joints, 4)))
    m = Motion(sk, q, rng.normal(size=(5, 3)) * 10, 30.0)
    hm = upper.convert(m, remove_heading=False)
    src = [s for s in upper.source_index if s >= 0]
    np.testing.assert_allclose(hm.positions()[:, : len(src)], m.positions()[:, src], atol=1e-6)
    # heading removal: the root's forward axis has no yaw left
    yaw = upper.heading(upper.convert(m).rotations[:, 0])
    np.testing.assert_allclose(yaw, 0.0, atol=1e-9)


def test_pooling_topology_human_exact(upper):
    h = topo.hierarchy_of(upper.skeleton)
    n = upper.skeleton.names
    edge_names = [[f"{n[a]}>{n[b]}" for a, b in lv.edges] for lv in h.levels]
    assert edge_names[0] == [
        "Hips>Spine", "Spine>Chest", "Chest>Neck", "Neck>Head", "Head>Head_tip",
        "Chest>Shoulder_L", "Shoulder_L>UpperArm_L", "UpperArm_L>LowerArm_L", "LowerArm_L>Hand_L", "Hand_L>Hand_L_tip",
        "Chest>Shoulder_R", "Shoulder_R>UpperArm_R", "UpperArm_R>LowerArm_R", "LowerArm_R>Hand_R", "Hand_R>Hand_R_tip",
    ]
    assert h.pools[0] == ((0, 1), (2,), (3, 4), (5,), (6, 7), (8, 9), (10,), (11, 12), (13, 14), (15,))
    assert edge_names[1] == ["Hips>Chest", "Chest>Neck", "Neck>Head_tip", "Chest>Shoulder_L", "Shoulder_L>LowerArm_L",
                             "LowerArm_L>Hand_L_tip", "Chest>Shoulder_R", "Shoulder_R>LowerArm_R", "LowerArm_R>Hand_R_tip"]
    assert h.pools[1] == ((0,), (1, 2), (3,), (4, 5), (6,), (7, 8), (9,))
    assert edge_names[2] == ["Hips>Chest", "Chest>Head_tip", "Chest>Shoulder_L", "Shoulder_L>Hand_L_tip",
                             "Chest>Shoulder_R", "Shoulder_R>Hand_R_tip"]
    assert h.pools[2] == ((0,), (1,), (2, 3), (4, 5), (6,))
    assert edge_names[3] == ["Hips>Chest", "Chest>Head_tip", "Chest>Hand_L_tip", "Chest>Hand_R_tip"]
    assert h.primal.chain_labels == ("trunk", "head", "left_hand", "right_hand")
    assert h.primal.chain_parents == (-1, 0, 0, 0)


def test_neighbourhoods_distance_two_and_global_slot(upper):
    lv = topo.hierarchy_of(upper.skeleton).base
    E = lv.n_edges
    # Spine>Chest (1): shares Spine with 0, Chest with 2, 5, 10; distance 2: 3, 6, 11
    assert lv.neighbours[1] == (0, 1, 2, 3, 5, 6, 10, 11, E)
    # Hand_L>Hand_L_tip (9): 8 at distance 1, 7 at distance 2; far from the root
    assert lv.neighbours[9] == (7, 8, 9)
    # the global slot sees itself (SAN bug #30 fixed) and the root edge's neighbourhood
    assert lv.neighbours[E] == (0, 1, 2, 5, 10, E)
    for k in (0, 1, 2, 5, 10):
        assert E in lv.neighbours[k]
    assert E not in lv.neighbours[3]


def test_pair_pooling_rule():
    # a single chain of 5 edges: the first stays alone, then pairs
    lv = topo.base_level([-1, 0, 1, 2, 3, 4], list("abcdef"))
    _, groups = topo.pool_level(lv, "pair")
    assert groups == ((0,), (1, 2), (3, 4), (5,))
    lv = topo.base_level([-1, 0, 1, 2, 3], list("abcde"))
    _, groups = topo.pool_level(lv, "pair")
    assert groups == ((0, 1), (2, 3), (4,))
    _, groups = topo.pool_level(lv, "collapse")
    assert groups == ((0, 1, 2, 3), (4,))


def test_robot_pools_to_the_human_primal(upper, robot):
    hr = topo.hierarchy_of(robot.intermediate.skeleton)
    hh = topo.hierarchy_of(upper.skeleton)
    topo.check_common_primal(hh, hr)
    assert [lv.n_edges for lv in hr.levels][-1] == 4
    assert [len(c) for c in hr.levels[-1].chains] == [1, 1, 1, 1]
    # a skeleton with a fourth limb does not share the primal skeleton
    sk = upper.skeleton
    extra = Skeleton(sk.names + ("Tail",), sk.parents + (2,), np.vstack([sk.offsets, [0, 0, -10]]), "cm",
                     sk.roles, sk.end_effectors)
    with pytest.raises(topo.TopologyError):
        topo.check_common_primal(topo.hierarchy_of(extra), hr)


# -- f_r and angles -------------------------------------------------------------------
def test_twist_projection_and_angles_roundtrip(robot):
    from retargetkit_gan.angles import JointMap
    from retargetkit_gan.domain import Kinematics, make_domain

    inter = robot.intermediate
    dom = make_domain("robot", inter.skeleton, axes=inter.axis)
    kin = Kinematics(dom)
    jm = JointMap(robot, dom)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    rng = np.random.default_rng(3)
    q = lo + (hi - lo) * (0.05 + 0.9 * rng.random((20, robot.n_joints)))
    i1 = robot.joint_index("left_arm/joint_1")
    q[0, i1] = 3.5  # beyond pi: needs unwrapping into the range
    rots = inter.rotations_from_q(q, list(robot.joint_names))
    feat = dom.features(np.where(rots[..., :1] < 0, -rots, rots))
    quats = feat.reshape(20, dom.n_slots, 4)[:, : len(dom.edges)]
    # angles out = angles in
    out, beyond = jm.angles(quats)
    np.testing.assert_allclose(out, q, atol=1e-6)
    assert beyond == 0
    # f_r leaves on-axis rotations unchanged ...
    qt = torch.tensor(quats, dtype=torch.float32)[None]
    np.testing.assert_allclose(kin.project(qt).numpy()[0], quats, atol=1e-5)
    # ... and removes an off-axis swing: the twist of (swing * twist) about the axis is the twist
    swing = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.4)
    k = [e for e, (a, _) in enumerate(dom.edges) if a == inter.skeleton.index("LeftElbow")][0]
    axis = inter.axis[inter.skeleton.index("LeftElbow")]
    assert abs(axis @ [0, 0, 1]) < 0.01
    twist = rot.from_axis_angle(axis, 0.7)
    pert = quats.copy()
    pert[:, k] = rot.multiply(twist, swing)  # rotation = twist applied after a perpendicular swing
    proj = kin.project(torch.tensor(pert, dtype=torch.float32)[None]).numpy()[0]
    np.testing.assert_allclose(np.abs(np.sum(proj[:, k] * twist, -1)), 1.0, atol=1e-5)
    # torch angles agree with numpy on the projected quaternions
    ang = jm.torch_angles(torch.tensor(quats, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(ang[1:], q[1:], atol=1e-4)
    # out-of-range values are clamped, and counted
    big = inter.rotations_from_q(np.tile(robot.home, (1, 1)) + 0.0, list(robot.joint_names))
    i4 = robot.joint_index("left_arm/joint_4")
    qq = robot.home.copy()[None]
    qq[0, i4] = hi[i4] + 0.5
    big = inter.rotations_from_q(qq, list(robot.joint_names))
    f = dom.features(big).reshape(1, dom.n_slots, 4)[:, : len(dom.edges)]
    out, beyond = jm.angles(f)
    assert out[0, i4] == pytest.approx(hi[i4]) and beyond == 1


def test_edge_fk_matches_core_fk(robot):
    from retargetkit.kinematics.fk import forward_kinematics
    from retargetkit_gan.domain import Kinematics, make_domain

    sk = robot.intermediate.skeleton
    dom = make_domain("robot", sk, axes=robot.intermediate.axis)
    rng = np.random.default_rng(0)
    rots = rot.normalize(rng.normal(size=(3, sk.n_joints, 4)))
    feat = dom.features(rots)
    x = torch.tensor(feat.T[None], dtype=torch.float32)
    pos = Kinematics(dom)(x).numpy()[0]
    ref, _ = forward_kinematics(sk.parents, sk.offsets * sk.scale_to_m, rots)
    np.testing.assert_allclose(pos, ref - ref[:, :1], atol=1e-5)


# -- training and checkpoints ---------------------------------------------------------
def _tiny_datasets(upper, robot, rng):
    from retargetkit_gan.data import WindowSet, canonical_w
    from retargetkit_gan.domain import make_domain
    from retargetkit_gan.robot_data import random_joint_motion

    dom_h = make_domain("human", upper.skeleton, real_joints=upper.real_joints)
    dom_r = make_domain("robot", robot.intermediate.skeleton, axes=robot.intermediate.axis)
    hclips = []
    for c in range(3):
        # smooth random rotations about random axes per joint, moderate amplitude
        t = np.arange(90)[:, None] / 30.0
        ang = 0.6 * np.sin(2 * np.pi * (0.3 + rng.random(upper.skeleton.n_joints)) * t + rng.random(upper.skeleton.n_joints) * 6)
        ax = rng.normal(size=(upper.skeleton.n_joints, 3))
        ax /= np.linalg.norm(ax, axis=-1, keepdims=True)
        q = rot.from_axis_angle(ax[None], ang)
        q[:, len(upper.real_joints):] = [1, 0, 0, 0]
        hclips.append(dom_h.features(q).astype(np.float32))
    rclips = []
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    for c in range(3):
        qr = random_joint_motion(lo, hi, robot.velocity_limits, robot.home, 90, 30.0, rng)
        r = robot.intermediate.rotations_from_q(qr, list(robot.joint_names))
        rclips.append(dom_r.features(canonical_w(r)).astype(np.float32))
    W = 64
    return {
        "upper": upper,
        "human_train": WindowSet.from_clips(hclips, ["h0", "h1", "h2"], W, dom_h.n_slots, True),
        "robot_train": WindowSet.from_clips(rclips, ["r0", "r1", "r2"], W, dom_r.n_slots, False),
        "val": [("h0", hclips[0])],
    }


def _tiny_config(tmp_path):
    from retargetkit_gan.training.config import TrainConfig

    cfg = TrainConfig.from_data({
        "run_dir": str(tmp_path / "run"),
        "train": {"steps": 12, "batch": 4, "lr": 1e-3, "seed": 0, "history": 4, "threads": 1, "device": "cpu",
                  "ema": 0.9},
        "validate": {"every": 6, "clips": 1},
        "checkpoint": {"every": 6, "keep": 2},
        "log": {"every": 3},
        "loss": {"limits": 100.0, "rec3_on_retargeted": True, "cycle": 2000.0},
    })
    return cfg


@pytest.fixture(scope="module")
def trained(tmp_path_factory, upper, robot):
    from retargetkit_gan.training.trainer import Trainer

    tmp = tmp_path_factory.mktemp("gan")
    cfg = _tiny_config(tmp)
    data = _tiny_datasets(upper, robot, np.random.default_rng(0))
    tr = Trainer(cfg, progress=False, datasets=data)
    steps = [tr.train_step() for _ in range(3)]
    first = [r["total"] for r in steps]
    tr.first_cycle = steps[0]["cycle"]
    tr.run(steps=9)
    last = [tr.train_step()["total"] for _ in range(3)]
    tr.save()
    return tr, cfg, data, first, last


def test_tiny_training_loss_falls(trained):
    tr, _, _, first, last = trained
    assert np.isfinite(first + last).all()
    assert tr.first_cycle > 0 and np.isfinite(tr.first_cycle)  # the h -> r (feasible) -> h term is trained
    assert np.mean(last) < np.mean(first)
    assert (tr.run_dir / "train.csv").is_file() and (tr.run_dir / "val.csv").is_file()
    assert (tr.run_dir / "losses.png").stat().st_size > 1000
    v = tr.validate()
    assert all(np.isfinite(list(v.values())))


def test_checkpoint_roundtrip_and_resume(trained):
    from retargetkit_gan import checkpoint as ckpt
    from retargetkit_gan.training.trainer import Trainer

    tr, cfg, data, _, _ = trained
    last = tr.run_dir / "checkpoints" / "last.safetensors"
    tensors, meta = ckpt.load(last)
    assert meta["robot"] == "torobo" and meta["step"] == tr.step
    assert meta["human_skeleton"]["names"] == list(tr.upper.skeleton.names)
    assert "stats.human.mean" in tensors and not any(k.endswith("pickle") for k in tensors)
    # the model file holds the averaged weights (train.ema), the training checkpoint both
    model, mmeta = ckpt.load(tr.run_dir / "model.safetensors")
    k = next(k for k in tensors if k.startswith("ema.G."))
    assert torch.equal(model[k[4:]], tensors[k]) and not torch.equal(tensors[k], tensors[k[4:]])
    assert mmeta["kind"] == "model" and mmeta["weights"] == "ema 0.9" and not any(k.startswith(("D.", "opt_")) for k in model)
    assert (tr.run_dir / "checkpoints" / "last.json").is_file()
    tr2 = Trainer(cfg, resume=True, progress=False, datasets=data)
    assert tr2.step == tr.step
    for (k, a), (_, b) in zip(tr.G.state_dict().items(), tr2.G.state_dict().items()):
        assert torch.equal(a, b), k
    # the resumed run continues exactly like the original would
    r1 = tr.train_step()
    r2 = tr2.train_step()
    assert r1["total"] == pytest.approx(r2["total"], rel=1e-5)


def test_retargeter_offline_and_streaming(trained, robot):
    from retargetkit import registry
    from retargetkit.context import BuildContext

    tr, _, _, _, _ = trained
    sk = bandai_like()
    rng = np.random.default_rng(5)
    base = tpose_reference(sk, noise=0.0).rotations[0]
    T = 40
    wob = rot.from_axis_angle(np.array([1.0, 0, 0]), 0.3 * np.sin(np.arange(T) / 5.0)[:, None] * np.ones(sk.n_joints))
    m = Motion(sk, rot.multiply(base[None], wob), rng.normal(size=(T, 3)), 30.0)
    g = registry.build("retargeter", "gan", {"checkpoint": str(tr.run_dir / "model.safetensors")},
                       BuildContext(robot=robot, human=sk, fps=30.0))
    traj = g.retarget(m)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    assert traj.q.shape == (T, robot.n_joints) and np.isfinite(traj.q).all()
    assert ((traj.q >= lo - 1e-9) & (traj.q <= hi + 1e-9)).all()
    from retargetkit.evaluation.metrics import limit_violations

    assert limit_violations(robot, traj)["velocity_limit_violations"] == 0
    assert limit_violations(robot, traj)["max_velocity_ratio"] <= 0.95 + 1e-6
    g.reset()
    qs = np.array([g.step(m.slice(max(0, t - 3), t + 1)) for t in range(10)])
    assert qs.shape == (10, robot.n_joints) and np.isfinite(qs).all()
    assert ((qs >= lo - 1e-9) & (qs <= hi + 1e-9)).all()
    assert (np.abs(np.diff(qs, axis=0)) <= 0.95 * robot.velocity_limits / 30.0 + 1e-9).all()


def test_wrong_robot_and_corrupted_checkpoints_refused(trained, robot, tmp_path):
    from retargetkit_gan import checkpoint as ckpt
    from retargetkit_gan.retargeter import GANRetargeter

    tr, _, _, _, _ = trained
    model = tr.run_dir / "model.safetensors"
    tensors, meta = ckpt.load(model)
    other = dict(meta, robot="other_robot")
    ckpt.save(tmp_path / "other.safetensors", tensors, other)
    with pytest.raises(CheckpointError, match="other_robot"):
        GANRetargeter(robot, bandai_like(), tmp_path / "other.safetensors")
    skel = dict(meta, robot_skeleton={"names": [], "hash": "0000"})
    ckpt.save(tmp_path / "skel.safetensors", tensors, skel)
    with pytest.raises(CheckpointError, match="intermediate skeleton"):
        GANRetargeter(robot, bandai_like(), tmp_path / "skel.safetensors")
    data = model.read_bytes()
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError) as e:
        GANRetargeter(robot, bandai_like(), bad)
    assert "\n" not in str(e.value)
    bad.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(CheckpointError):
        GANRetargeter(robot, bandai_like(), bad)
    with pytest.raises(CheckpointError, match="not found"):
        GANRetargeter(robot, bandai_like(), tmp_path / "missing.safetensors")


def test_random_robot_motion_within_limits(robot):
    from retargetkit_gan.robot_data import random_joint_motion

    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    q = random_joint_motion(lo, hi, robot.velocity_limits, robot.home, 300, 30.0, np.random.default_rng(0))
    assert ((q >= lo) & (q <= hi)).all()
    v = np.abs(np.diff(q, axis=0)) * 30.0
    assert (v <= 0.5 * robot.velocity_limits * 1.01).all()


def test_split_is_deterministic():
    from retargetkit_gan.data import make_split, split_of

    names = [f"clip_{i:03d}.bvh" for i in range(200)]
    a, b = make_split(names), make_split(reversed(names))
    assert a == b
    assert set(a["eval"]).isdisjoint(a["human_train"]) and set(a["robot_source"]).isdisjoint(a["human_train"])
    assert sum(a["counts"].values()) == 200
    assert split_of("/some/dir/clip_007.bvh") == split_of("clip_007.bvh")


def test_limit_excess_zero_inside_positive_outside(robot):
    from retargetkit_gan.angles import JointMap
    from retargetkit_gan.domain import make_domain

    inter = robot.intermediate
    dom = make_domain("robot", inter.skeleton, axes=inter.axis)
    jm = JointMap(robot, dom)
    E = len(dom.edges)
    q = robot.home.copy()[None]
    inside = torch.tensor(inter.rotations_from_q(q, list(robot.joint_names))[:, [a for a, _ in dom.edges]], dtype=torch.float32)
    assert float(jm.torch_limit_excess(inside)) == pytest.approx(0.0, abs=1e-10)
    i = robot.joint_index("left_arm/joint_4")
    q[0, i] = robot.joint_ranges[i, 1] + 0.3
    out = torch.tensor(inter.rotations_from_q(q, list(robot.joint_names))[:, [a for a, _ in dom.edges]],
                       dtype=torch.float32, requires_grad=True)
    ex = jm.torch_limit_excess(out)
    assert float(ex.detach()) == pytest.approx(0.09 / robot.n_joints, rel=1e-3)
    ex.backward()
    assert out.grad.abs().sum() > 0 and E == out.shape[1]


def test_limit_velocity_zero_phase_and_bounded():
    from retargetkit_gan.angles import limit_velocity

    t = np.arange(200) / 30.0
    q = np.stack([np.where(t > 3, 1.0, 0.0), 0.3 * np.sin(2 * np.pi * t)], 1)  # a step and a slow sine
    vmax = np.array([2.0, 3.0])
    out = limit_velocity(q, t, vmax)
    v = np.abs(np.diff(out, axis=0)) / np.diff(t)[:, None]
    assert (v <= vmax * (1 + 1e-9)).all()
    assert np.allclose(out[:, 1], q[:, 1])  # within the limit: unchanged
    # the step is smoothed symmetrically about its time (no lag), and stays in [0, 1]
    assert out[:, 0].min() >= 0 and out[:, 0].max() <= 1
    i = np.searchsorted(t, 3.0)
    assert abs(out[i - 1, 0] + out[i, 0] - 1.0) < 0.1


def test_split_is_disjoint_and_test_excludes_validation():
    import json

    from retargetkit_gan.data import validation_subset

    d = json.load(open(Path(__file__).parents[1] / "plugins" / "retargetkit_gan" / "splits" / "bandai2.json"))
    train, robot_src, ev, test = (set(d[k]) for k in ("human_train", "robot_source", "eval", "test"))
    assert not (train & robot_src) and not (train & ev) and not (robot_src & ev)  # unpaired sides, held-out eval
    assert test == ev - set(validation_subset(d["eval"], 20)) and len(test) == d["counts"]["test"]


def test_learning_rate_schedule(trained):
    tr = trained[0]
    tc = tr.cfg.train
    try:
        tr.cfg.train = dataclasses.replace(tc, lr=1e-3, steps=100, lr_decay_start=0.5, lr_final=0.1)
        assert tr.lr_at(0) == tr.lr_at(50) == pytest.approx(1e-3)
        assert tr.lr_at(75) == pytest.approx(0.55e-3) and tr.lr_at(100) == pytest.approx(1e-4)
        tr.cfg.train.lr_decay_start = None
        assert tr.lr_at(100) == pytest.approx(1e-3)
    finally:
        tr.cfg.train = tc


@pytest.mark.parametrize("item, message", [("train.ema=abc", "train.ema: expected a number"),
                                           ("train.ema=1.5", "train.ema: expected a number in"),
                                           ("train.lr_decay_start=fast", "train.lr_decay_start: expected a number"),
                                           ("train.lr_final=-1", "train.lr_final: expected a number in"),
                                           ("train.lr=abc", "train.lr: expected a number"),
                                           ("train.steps=1.5", "train.steps: expected an integer"),
                                           ("train.batch=0", "train.batch: expected an integer >= 1"),
                                           ("train.betas=[0.9]", "train.betas: expected a list of 2"),
                                           ("train.betas=[0.9, 1.0]", "train.betas: expected two numbers in"),
                                           ("train.reverse_p=2", "train.reverse_p: expected a number in")])
def test_training_schedule_keys_checked(item, message):
    from retargetkit.errors import ConfigError
    from retargetkit_gan.training.config import load_config

    cfg = Path(__file__).parents[1] / "examples" / "gan" / "train.yaml"
    with pytest.raises(ConfigError, match=message):
        load_config(cfg, [item])
    assert load_config(cfg, ["train.lr=5e-5"]).train.lr == 5e-5  # a YAML 1.2 float, not a string
