"""The Torobo robot bundle (robots/torobo): MJCF, robot.yaml, intermediate skeleton, loader, CLI."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from retargetkit.errors import RobotBundleError
from retargetkit.robots.bundle import load_robot_bundle

REPO = Path(__file__).resolve().parents[1]
BUNDLE_DIR = REPO / "robots" / "torobo" / "retargetkit_robot_torobo"
ROBOT_YAML = BUNDLE_DIR / "robot.yaml"
MODEL = BUNDLE_DIR / "torobo.xml"
SHARED = Path(__file__).resolve().parents[1].parent / "shared"
FIGURES = SHARED / "reference" / "torobo" / "kinematics.yaml"

TOL_M = 1e-3  # 1 mm


@pytest.fixture(scope="module")
def bundle():
    return load_robot_bundle(ROBOT_YAML)


@pytest.fixture(scope="module")
def figures():
    if not FIGURES.is_file():
        pytest.skip(f"reference figures not found at {FIGURES} (the read-only ../shared checkout is absent)")
    return yaml.safe_load(FIGURES.read_text())


def random_q(bundle, n: int, seed: int) -> np.ndarray:
    lo, hi = bundle.joint_ranges[:, 0], bundle.joint_ranges[:, 1]
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, bundle.n_joints))


# -- the MJCF against the figures ------------------------------------------------------
def _quat_matrix(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def figures_fk(figures: dict, q: dict[str, float]) -> dict[str, np.ndarray]:
    """World position of every body of the figures: compose pos, quat and the hinge about local z."""
    frames: dict[str, tuple[np.ndarray, np.ndarray]] = {"world": (np.eye(3), np.zeros(3))}
    out = {}
    for b in figures["bodies"]:  # parents come first in the figures
        R_p, p_p = frames[b["parent"]]
        p = p_p + R_p @ np.asarray(b["pos"], dtype=np.float64)
        R = R_p @ _quat_matrix(b["quat"])
        if b.get("joint"):
            assert b["joint"]["axis"] == [0, 0, 1] and b["joint"]["type"] == "hinge"
            R = R @ _rot_z(q[b["joint"]["name"]])
        frames[b["name"]] = (R, p)
        out[b["name"]] = p
    return out


def test_mjcf_structure_matches_the_figures(bundle, figures):
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(MODEL))
    names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, m.nbody)}
    assert names == {b["name"] for b in figures["bodies"]}
    assert all(m.body_jntnum[b] <= 1 for b in range(m.nbody))
    assert m.opt.timestep == pytest.approx(0.002)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.vis.quality.shadowsize == 0
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "front") >= 0
    for b in figures["bodies"]:
        bid = m.body(b["name"]).id
        assert m.body_parentid[bid] == (0 if b["parent"] == "world" else m.body(b["parent"]).id)
        j = b.get("joint")
        if not j:
            assert m.body_jntnum[bid] == 0
            continue
        jid = m.body_jntadr[bid]
        assert m.joint(jid).name == j["name"]
        assert m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_allclose(m.jnt_axis[jid], [0, 0, 1])
        np.testing.assert_allclose(m.jnt_range[jid], j["range"])
        assert m.dof_armature[m.jnt_dofadr[jid]] == pytest.approx(0.1)
        i = b["inertial"]
        assert m.body_mass[bid] == pytest.approx(i["mass"])
        np.testing.assert_allclose(m.body_ipos[bid], i["pos"], atol=1e-9)
        np.testing.assert_allclose(np.sort(m.body_inertia[bid]), np.sort(i["diaginertia"]), rtol=1e-6)
        # one position actuator per joint, named like it, ctrlrange = joint range
        a = m.actuator(j["name"])
        assert m.actuator_trnid[a.id, 0] == jid
        np.testing.assert_allclose(m.actuator_ctrlrange[a.id], j["range"])
        head = j["name"].startswith("head/")
        kp, kv = (100, 10) if head else (10000, 1000)
        assert m.actuator_gainprm[a.id, 0] == pytest.approx(kp)
        assert m.actuator_biasprm[a.id, 1:3] == pytest.approx([-kp, -kv])
        fr = figures["actuators"]["forcerange"]
        if head:
            limit = figures["actuators"]["head"]["forcerange"]
        elif j["name"] in fr:
            limit = fr[j["name"]]
        else:
            k = int(j["name"][-1])
            limit = fr["arm/joint_1" if k == 1 else "arm/joint_2..4" if k <= 4 else "arm/joint_5..7"]
        np.testing.assert_allclose(m.actuator_forcerange[a.id], limit)
        assert m.actuator_forcelimited[a.id]
    assert m.nu == m.njnt == bundle.n_joints == 20
    excluded = {frozenset((m.body(int(b1)).name, m.body(int(b2)).name))
                for b1, b2 in ((s >> 16, s & 0xFFFF) for s in m.exclude_signature)}
    for pair in [("left_arm/link_5", "left_arm/link_7"), ("right_arm/link_5", "right_arm/link_7"),
                 ("torso/link_1", "torso/link_3"), ("head/link_1", "head/link_3")]:
        assert frozenset(pair) in excluded


def test_mjcf_fk_matches_independent_fk_from_the_figures(bundle, figures):
    qs = random_q(bundle, 100, seed=1)
    kin = bundle.kinematics
    worst = 0.0
    for q in qs:
        mj = kin.body_positions(q)
        ref = figures_fk(figures, dict(zip(bundle.joint_names, q)))
        assert set(ref) <= set(mj)
        worst = max(worst, max(float(np.linalg.norm(mj[n] - p)) for n, p in ref.items()))
    assert worst < TOL_M, f"max body position error {worst * 1000:.4f} mm"


def test_home_and_tpose_are_in_range_and_collision_free(bundle):
    import mujoco

    inter = bundle.intermediate
    tpose = bundle.q_from_mapping(inter.tpose)
    kin = bundle.kinematics
    for q in (bundle.home, tpose):
        assert np.all(q >= bundle.joint_ranges[:, 0]) and np.all(q <= bundle.joint_ranges[:, 1])
        kin.set_q(q)
        mujoco.mj_collision(kin.model, kin.data)
        assert kin.data.ncon == 0
    # the T-pose: arms straight out sideways, elbow and wrist-roll frame near the shoulder height
    pos = kin.body_positions(tpose)
    for side, s in (("left", 1), ("right", -1)):
        shoulder = pos[f"{side}_arm/link_1"]
        for b in ("link_4", "link_7"):
            p = pos[f"{side}_arm/{b}"]
            assert abs(p[2] - shoulder[2]) < 0.015, (side, b, p[2] - shoulder[2])
            assert abs(p[0] - shoulder[0]) < 0.03
        assert s * (pos[f"{side}_arm/link_7"][1] - shoulder[1]) > 0.55


def test_height_is_the_top_of_the_head(bundle):
    kin = bundle.kinematics
    kin.set_q(np.zeros(bundle.n_joints))
    m, d = kin.model, kin.data
    head = [g for g in range(m.ngeom) if kin.body_names[m.geom_bodyid[g]].startswith("head/")]
    tops = [d.geom_xpos[g][2] + m.geom_rbound[g] for g in head]  # bounding spheres: an upper bound
    assert bundle.height <= max(tops) + 1e-9
    assert bundle.height > d.xpos[kin.body_id("head/link_3")][2] + 0.1


# -- the intermediate skeleton --------------------------------------------------------------
def test_intermediate_skeleton_shape(bundle):
    sk = bundle.intermediate.skeleton
    chest = sk.index("Chest")
    assert bundle.intermediate.robot_joint[sk.index("Root")] is None
    assert bundle.intermediate.robot_joint[chest] is None
    assert len(sk.children(chest)) == 3
    driven = [r for r in bundle.intermediate.robot_joint if r is not None]
    assert sorted(driven) == sorted(bundle.joint_names)  # each robot joint exactly once
    assert dict(sk.end_effectors) == {"head": "HeadEnd", "left_hand": "LeftHandEnd", "right_hand": "RightHandEnd"}
    for ee in sk.end_effectors.values():
        assert sk.children(sk.index(ee)) == []
        assert bundle.intermediate.robot_joint[sk.parents[sk.index(ee)]] is not None
    assert sk.units == "cm"
    assert sk.roles["pelvis"] == "Root" and sk.roles["chest"] == "Chest"


def test_torobo_passes_the_bundle_contract(bundle):
    """Skeleton FK vs the MJCF (1 mm over 100 random poses), the model's own axes at the T-pose,
    the q <-> rotation round trip, the T-pose and rest collisions: retargetkit.testing's suite,
    the same a third party's bundle runs (the IK retargeters on it are tested in test_ik.py)."""
    from retargetkit.testing import check_robot_bundle

    report = check_robot_bundle(bundle, retargeters=())
    assert report.numbers["fk_error_mm"] < 0.01


# -- loader validation ---------------------------------------------------------------------------
def _write(tmp_path: Path, data: dict) -> Path:
    data = copy.deepcopy(data)
    data["model"] = str(MODEL)
    p = tmp_path / "robot.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


@pytest.fixture(scope="module")
def raw():
    return yaml.safe_load(ROBOT_YAML.read_text())


def _joint(data: dict, name: str) -> dict:
    return next(j for j in data["intermediate_skeleton"]["joints"] if j["name"] == name)


def _index(data: dict, name: str) -> int:
    return next(i for i, j in enumerate(data["intermediate_skeleton"]["joints"]) if j["name"] == name)


def test_copy_with_absolute_model_path_loads(tmp_path, raw):
    b = load_robot_bundle(_write(tmp_path, raw))
    assert b.name == "torobo" and b.model_path == MODEL.resolve()


def _edit_unknown_robot_joint(d):
    _joint(d, "LeftElbow")["robot_joint"] = "left_arm/joint_9"
    return "unknown robot joint 'left_arm/joint_9'", f"intermediate_skeleton.joints[{_index(d, 'LeftElbow')}].robot_joint"


def _edit_axis_not_unit(d):
    _joint(d, "WaistPitch")["axis"] = [1, 1, 0]
    return "axis must be a unit vector", f"intermediate_skeleton.joints[{_index(d, 'WaistPitch')}].axis"


def _edit_parent_declared_later(d):
    joints = d["intermediate_skeleton"]["joints"]
    i = _index(d, "TorsoPitch")
    joints[i - 1], joints[i] = joints[i], joints[i - 1]  # TorsoPitch now comes before its parent WaistPitch
    return "parent 'WaistPitch' must be declared before 'TorsoPitch'", f"intermediate_skeleton.joints[{i - 1}].parent"


def _edit_cycle(d):
    _joint(d, "WaistPitch")["parent"] = "TorsoPitch"  # TorsoPitch's parent is WaistPitch
    return "cycle in parents: WaistPitch -> TorsoPitch -> WaistPitch", f"intermediate_skeleton.joints[{_index(d, 'WaistPitch')}].parent"


def _edit_unknown_key(d):
    d["colour"] = "blue"
    return "unknown key", "colour"


def _edit_unknown_nested_key(d):
    d["frames"]["head"]["offset"] = [0, 0, 0]
    return "unknown key", "frames.head.offset"


def _edit_unknown_body(d):
    d["frames"]["left_hand"]["body"] = "left_arm/link_8"
    return "unknown body 'left_arm/link_8'", "frames.left_hand.body"


def _edit_home_outside_range(d):
    d["home"]["left_arm/joint_2"] = 0.5  # range [-1.91986, 0]
    return "outside the joint range", "home.left_arm/joint_2"


def _edit_misspelt_frame(d):
    d["frames"]["left_wirst"] = d["frames"].pop("left_wrist")  # would drop the IK's wrist task silently
    return "unknown frame name 'left_wirst'", "frames.left_wirst"


def _edit_unowned_plugin_section(d):
    d["plugins"] = {"nobody": {"x": 1}}
    return "no installed plugin owns section 'nobody'", "plugins.nobody"


def _edit_bad_gan_section(d):
    d["plugins"] = {"gan": {"checkpoint": "models/gan.safetensors", "model": "x"}}  # checked by the gan plugin
    return "unknown key", "plugins.gan.model"


def _edit_old_top_level_gan_key(d):
    d["gan"] = {"checkpoint": "models/gan.safetensors"}  # belongs under plugins:
    return "unknown key", "gan"


@pytest.mark.parametrize("edit", [
    _edit_unknown_robot_joint, _edit_axis_not_unit, _edit_parent_declared_later, _edit_cycle,
    _edit_unknown_key, _edit_unknown_nested_key, _edit_unknown_body, _edit_home_outside_range,
    _edit_misspelt_frame, _edit_unowned_plugin_section, _edit_bad_gan_section, _edit_old_top_level_gan_key,
], ids=lambda f: f.__name__[len("_edit_"):])
def test_loader_rejects(tmp_path, raw, edit):
    data = copy.deepcopy(raw)
    message, key = edit(data)
    path = _write(tmp_path, data)
    with pytest.raises(RobotBundleError) as info:
        load_robot_bundle(path)
    e = info.value
    text = str(e)
    assert message in text
    assert e.path == str(path) and str(path) in text
    assert e.key == key and f": {key}: " in text
    assert "\n" not in text


# -- CLI ---------------------------------------------------------------------------------------------
def _installed():
    from retargetkit import registry

    return "torobo" in registry.all_registered("robot")


needs_install = pytest.mark.skipif("not _installed()", reason="retargetkit-robot-torobo is not installed (pip install -e robots/torobo)")


@needs_install
def test_cli_robot_fk_json(capsys, bundle):
    import mujoco

    from retargetkit.cli.main import main

    rc = main(["robot", "fk", "torobo", "--q", '{"left_arm/joint_2": -1.5708}', "--json"])
    out = capsys.readouterr().out
    assert rc == 0
    doc = json.loads(out)  # exactly one JSON document
    assert {"bodies", "end_effectors"} <= set(doc)
    assert doc["q"]["left_arm/joint_2"] == pytest.approx(-1.5708)

    m = mujoco.MjModel.from_xml_path(str(MODEL))
    d = mujoco.MjData(m)
    d.qpos[m.jnt_qposadr[m.joint("left_arm/joint_2").id]] = -1.5708
    mujoco.mj_kinematics(m, d)
    assert set(doc["bodies"]) == {m.body(b).name for b in range(1, m.nbody)}
    for name, p in doc["bodies"].items():
        np.testing.assert_allclose(p, d.xpos[m.body(name).id], atol=1e-9)
    assert set(doc["end_effectors"]) == {"head", "left_hand", "right_hand"}
    for role, p in doc["end_effectors"].items():
        f = bundle.frames[bundle.end_effectors[role]]
        b = m.body(f.body).id
        np.testing.assert_allclose(p, d.xpos[b] + d.xmat[b].reshape(3, 3) @ np.asarray(f.pos), atol=1e-9)
    # metres: the left hand is about 0.95 m out to the side at shoulder height
    assert 0.85 < doc["end_effectors"]["left_hand"][1] < 1.05
    assert 1.15 < doc["end_effectors"]["left_hand"][2] < 1.35


@needs_install
def test_cli_robot_fk_unknown_joint(capsys):
    from retargetkit.cli.main import main

    rc = main(["robot", "fk", "torobo", "--q", '{"left_arm/joint_8": 0.1}', "--json"])
    captured = capsys.readouterr()
    assert rc == 2
    assert captured.out == ""
    lines = [line for line in captured.err.splitlines() if not line.startswith("warning:")]
    assert len(lines) == 1 and lines[0].startswith("error:") and "left_arm/joint_8" in lines[0]


@needs_install
def test_listed_by_robots_and_plugins(capsys):
    from retargetkit.cli.main import main

    assert main(["robots", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["robots"]}
    assert rows["torobo"]["distribution"] == "retargetkit-robot-torobo" and rows["torobo"]["error"] is None
    assert main(["plugins", "--json"]) == 0
    robots = json.loads(capsys.readouterr().out)["registered"]["robot"]
    assert any(r["name"] == "torobo" and r["distribution"] == "retargetkit-robot-torobo" for r in robots)


# -- pytorch_kinematics ----------------------------------------------------------------------------
def test_pytorch_kinematics_fk_matches_mujoco(monkeypatch, bundle):
    torch = pytest.importorskip("torch")
    pk = pytest.importorskip("pytorch_kinematics")
    import pytorch_kinematics.mjcf as pk_mjcf

    # pytorch_kinematics 0.10 keys this dict by mujoco enums, which mujoco >= 4 no longer hashes like numpy ints
    monkeypatch.setattr(pk_mjcf, "JOINT_TYPE_MAP", {int(k): v for k, v in pk_mjcf.JOINT_TYPE_MAP.items()})
    chain = pk.build_chain_from_mjcf(MODEL.read_text()).to(dtype=torch.float64)
    order = chain.get_joint_parameter_names()
    assert sorted(order) == sorted(bundle.joint_names)
    qs = random_q(bundle, 5, seed=4)
    idx = [bundle.joint_names.index(n) for n in order]
    tf = chain.forward_kinematics(torch.as_tensor(qs[:, idx]))
    kin = bundle.kinematics
    for t, q in enumerate(qs):
        mj = kin.body_positions(q)
        for name, p in mj.items():
            got = tf[name].get_matrix()[t, :3, 3].numpy()
            assert np.linalg.norm(got - p) < TOL_M, name


def test_intermediate_skeleton_block_is_what_the_tool_generates(raw):
    import subprocess
    import sys

    tool = REPO / "robots" / "torobo" / "tools" / "make_intermediate_skeleton.py"
    out = subprocess.run([sys.executable, str(tool)], check=True, capture_output=True, text=True).stdout
    assert yaml.safe_load(out)["intermediate_skeleton"] == raw["intermediate_skeleton"]
