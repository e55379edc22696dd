"""`retargetkit robot init` / `robot check`: bundles drafted from MJCF/URDF, checked by the contract suite.

Torobo's own MJCF must give today's intermediate skeleton (1 mm); the shipped G1 bundle must be
exactly what `robot init` makes of the shared description; synthetic humanoids cover arms of 4-7
hinges, no waist / head / legs, a head on a joint above the arms, opaque names, rotated body
frames, a floating base, missing meshes and a bent zero pose.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import shared_path
from synthetic_robots import Humanoid

from retargetkit.kinematics import rotations as rot
from retargetkit.cli.main import main
from retargetkit.kinematics.fk import forward_kinematics
from retargetkit.robots.generator.package import RobotInitError, draft_bundle, write_bundle
from retargetkit.testing import check_robot_bundle

REPO = Path(__file__).resolve().parents[1]
TOROBO_XML = REPO / "robots" / "torobo" / "retargetkit_robot_torobo" / "torobo.xml"
TOROBO_YAML = REPO / "robots" / "torobo" / "retargetkit_robot_torobo" / "robot.yaml"
G1_DIR = REPO / "robots" / "g1"


def rest_positions_cm(block: dict) -> tuple[list[str], np.ndarray]:
    names = [j["name"] for j in block["joints"]]
    parents = [names.index(j["parent"]) if "parent" in j else -1 for j in block["joints"]]
    pos, _ = forward_kinematics(parents, np.array([j["offset"] for j in block["joints"]], float), rot.identity((len(names),)))
    return names, pos


def test_torobo_mjcf_gives_todays_skeleton_within_1mm():
    shipped = yaml.safe_load(TOROBO_YAML.read_text())["intermediate_skeleton"]
    made = draft_bundle(TOROBO_XML, "torobo").robot_yaml["intermediate_skeleton"]
    a_names, a = rest_positions_cm(made)
    b_names, b = rest_positions_cm(shipped)
    assert len(a_names) == len(b_names)
    assert np.max(np.linalg.norm(a - b, axis=1)) <= 0.1  # cm: 1 mm
    for x, y in zip(made["joints"], shipped["joints"]):
        assert x.get("robot_joint") == y.get("robot_joint")
        assert x.get("end_effector") == y.get("end_effector")
        if "axis" in y:
            np.testing.assert_allclose(x["axis"], y["axis"], atol=1e-5)
        parent = lambda j, names, items: items[names.index(j["parent"])].get("robot_joint", names.index(j["parent"])) if "parent" in j else None
        assert parent(x, a_names, made["joints"]) == parent(y, b_names, shipped["joints"])
    for k, v in shipped["tpose"].items():
        assert made["tpose"][k] == pytest.approx(v, abs=1e-4)
    # the roles name the same skeleton joints (by the robot joint they drive)
    by_name = lambda block: {j["name"]: j.get("robot_joint", j["name"]) for j in block["joints"]}
    bm, bs = by_name(made), by_name(shipped)
    assert {r: bm[j] for r, j in made["roles"].items()} == {r: bs[j] for r, j in shipped["roles"].items()}


@pytest.fixture(scope="module")
def g1_source() -> Path:
    return shared_path("reference", "unitree_g1", "g1_mocap_29dof.xml")


def test_shipped_g1_bundle_is_what_robot_init_makes(g1_source, tmp_path):
    """Unedited: regenerating from the shared description gives the shipped files byte for byte
    (pyproject.toml but for the licence line added with the trained model, models/ itself)."""
    write_bundle(draft_bundle(g1_source, "g1"), tmp_path / "g1")
    for rel in ("retargetkit_robot_g1/robot.yaml", "retargetkit_robot_g1/g1.xml",
                "retargetkit_robot_g1/__init__.py", "retargetkit_robot_g1/LICENSE"):
        assert (tmp_path / "g1" / rel).read_text() == (G1_DIR / rel).read_text(), rel
    shipped = [ln for ln in (G1_DIR / "pyproject.toml").read_text().splitlines() if not ln.startswith("license = ")]
    assert (tmp_path / "g1" / "pyproject.toml").read_text().splitlines() == shipped


def test_g1_bundle_passes_the_contract_suite():
    report = check_robot_bundle("g1", seconds=4.0)
    assert report.ok
    assert report.numbers["fk_error_mm"] < 1.0
    for ik in ("mink", "placo"):
        assert report.numbers[f"{ik}.limb_error_cm.left_hand"] < 10.0


def test_g1_plan(g1_source):
    d = draft_bundle(g1_source, "g1")
    y = d.robot_yaml
    joints = [j["robot_joint"] for j in y["intermediate_skeleton"]["joints"] if "robot_joint" in j]
    assert len(joints) == 17 and joints[:3] == ["waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint"]
    assert y["base_body"] == "pelvis" and y["frames"]["head"]["body"] == "torso_link"
    assert y["intermediate_skeleton"]["roles"]["left_forearm"] == "LeftElbow"
    assert y["intermediate_skeleton"]["roles"]["left_hand"] == "LeftWristPitch"
    assert y["license"].startswith("BSD-3-Clause")
    assert 1.2 < y["height"] < 1.4
    assert any("mesh files are missing" in n for n in d.notes) and any("floating base" in n for n in d.notes)


def test_g1_from_the_urdf(tmp_path):
    urdf = shared_path("reference", "unitree_g1", "g1_custom_collision_29dof.urdf")
    write_bundle(draft_bundle(urdf, "g1_urdf"), tmp_path / "b")
    report = check_robot_bundle(tmp_path / "b", retargeters=("mink",), seconds=3.0)
    assert report.ok
    y = yaml.safe_load((tmp_path / "b" / "retargetkit_robot_g1_urdf" / "robot.yaml").read_text())
    assert y["velocity_limits"]["left_elbow_joint"] > 0  # from the URDF's <limit velocity>


VARIANTS = [
    Humanoid(),
    Humanoid(arm_dof=4),
    Humanoid(arm_dof=5, waist=1),
    Humanoid(arm_dof=6, waist=0, head=0, legs=False, floating=False),
    Humanoid(opaque_names=True),
    Humanoid(rotated_frames=True),
    Humanoid(missing_mesh=True, elbow_straight_at_zero=False),
    Humanoid(neck_above_arms=1, head=1, scale=0.6),
    Humanoid(scale=1.4, rotated_frames=True, opaque_names=True, elbow_straight_at_zero=False),
]


@pytest.mark.parametrize("robot", VARIANTS, ids=lambda h: h.name())
def test_synthetic_humanoids_pass_the_contract_suite(robot, tmp_path):
    src = tmp_path / "model.xml"
    src.write_text(robot.xml())
    draft = draft_bundle(src, "synth")
    inter = draft.robot_yaml["intermediate_skeleton"]
    driven = [j["robot_joint"] for j in inter["joints"] if "robot_joint" in j]
    assert len(driven) == robot.waist + robot.neck_above_arms + robot.head + 2 * robot.arm_dof
    write_bundle(draft, tmp_path / "bundle")
    report = check_robot_bundle(tmp_path / "bundle", retargeters=("mink",), seconds=3.0, strict=False)
    assert report.ok, "\n".join(report.lines())
    assert report.numbers["mink.limb_error_cm.left_hand"] < 0.25 * 100 * robot.scale


def test_cli_init_then_check(tmp_path, capsys):
    src = tmp_path / "model.xml"
    src.write_text(Humanoid(arm_dof=6).xml())
    out = tmp_path / "pkg"
    assert main(["robot", "init", str(src), "--name", "mybot", "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "left arm" in said and "T-pose" in said and "next: retargetkit robot check" in said
    assert (out / "pyproject.toml").is_file() and (out / "retargetkit_robot_mybot" / "robot.yaml").is_file()
    assert main(["robot", "init", str(src), "--name", "mybot", "--out", str(out)]) == 2  # not empty
    assert "not empty" in capsys.readouterr().err
    assert main(["robot", "check", str(out), "--no-ik"]) == 0
    assert "checks passed" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--name", "Bad-Name"], "--name"),
    (["--name", "ok", "--model", "missing.xml"], "not found"),
    (["--name", "ok", "--model", "arm.xml"], "no pair of mirrored arm chains"),
])
def test_cli_init_errors_are_one_line(tmp_path, capsys, args, message):
    (tmp_path / "arm.xml").write_text(
        '<mujoco><worldbody><body name="a"><joint name="j1"/><geom size="0.1"/><body name="b" pos="0 0 1">'
        '<joint name="j2"/><geom size="0.1"/><body name="c" pos="0 0 1"><joint name="j3"/><geom size="0.1"/>'
        '</body></body></body></worldbody></mujoco>')
    model = str(tmp_path / "arm.xml")
    if "--model" in args:
        i = args.index("--model")
        model = str(tmp_path / args[i + 1])
        args = args[:i] + args[i + 2:]
    code = main(["robot", "init", model, *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_robot_check_reports_a_broken_bundle(tmp_path, capsys):
    src = tmp_path / "model.xml"
    src.write_text(Humanoid().xml())
    write_bundle(draft_bundle(src, "synth"), tmp_path / "b")
    y = tmp_path / "b" / "retargetkit_robot_synth" / "robot.yaml"
    data = yaml.safe_load(y.read_text())
    elbow = next(j for j in data["intermediate_skeleton"]["joints"] if j.get("robot_joint") == "left_elbow_joint")
    elbow["offset"][1] += 0.2  # a 2 mm error in the skeleton
    y.write_text(yaml.safe_dump(data, sort_keys=False))
    assert main(["robot", "check", str(tmp_path / "b"), "--no-ik"]) == 1
    out = capsys.readouterr().out
    assert "FAIL skeleton FK matches the robot" in out


def test_init_refuses_a_model_without_a_humanoid_tree(tmp_path):
    (tmp_path / "m.xml").write_text('<mujoco><worldbody><geom size="1"/></worldbody></mujoco>')
    with pytest.raises(RobotInitError, match="one robot body tree"):
        draft_bundle(tmp_path / "m.xml", "x")


def test_keyframes_tendons_contact_pairs_and_gear_drives_of_frozen_parts(tmp_path):
    """Menagerie-style models (Booster T1, Apollo, ToddlerBot) carry keyframes sized for the floating
    base, tendons and equalities over leg joints, contact pairs naming mesh geoms and gear-drive side
    branches at the shoulder; none of that may stop `robot init`."""
    h = Humanoid(missing_mesh=True)
    xml = h.xml()
    import mujoco

    n_qpos = mujoco.MjModel.from_xml_string(xml.replace('<geom type="mesh" mesh="pelvis_mesh"/>', "").replace(
        '<asset><mesh name="pelvis_mesh" file="missing_pelvis.stl"/></asset>', "")).nq
    # a gear drive beside the shoulder roll (one hinge, coupled to it by an equality), a mesh geom named
    # by a contact pair, a tendon and an equality over the knees, a keyframe
    xml = xml.replace('<joint name="left_shoulder_roll_joint"',
                      '<body name="left_roll_drive" pos="0 0.02 0"><inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>'
                      '<joint name="left_roll_drive_joint" axis="1 0 0"/></body><joint name="left_shoulder_roll_joint"', 1)
    xml = xml.replace('<geom type="mesh" mesh="pelvis_mesh"/>', '<geom name="pelvis_mesh_geom" type="mesh" mesh="pelvis_mesh"/>')
    extra = (f'<contact><pair geom1="pelvis_mesh_geom" geom2="pelvis_mesh_geom"/></contact>'
             '<tendon><fixed name="knees"><joint joint="left_knee_joint" coef="1"/><joint joint="right_knee_joint" coef="-1"/></fixed></tendon>'
             '<equality><joint joint1="left_roll_drive_joint" joint2="left_shoulder_roll_joint"/><tendon tendon1="knees"/></equality>'
             f'<actuator><motor name="knee_act" tendon="knees"/></actuator>'
             f'<keyframe><key name="stand" qpos="{" ".join(["0"] * (n_qpos + 1))}"/></keyframe></mujoco>')
    xml = xml[: xml.rindex("</mujoco>")] + extra
    (tmp_path / "m.xml").write_text(xml)
    draft = draft_bundle(tmp_path / "m.xml", "menagerie_like")
    assert any("keyframes dropped" in n for n in draft.notes)
    driven = [j["robot_joint"] for j in draft.robot_yaml["intermediate_skeleton"]["joints"] if "robot_joint" in j]
    assert "left_roll_drive_joint" not in driven and len(driven) == h.waist + h.head + 2 * h.arm_dof
    write_bundle(draft, tmp_path / "b")
    assert check_robot_bundle(tmp_path / "b", retargeters=("mink",), seconds=2.0, strict=False).ok


def test_home_and_tpose_stay_inside_limits_that_rounding_would_leave(tmp_path):
    """TALOS: a joint range starting at 0.00872665 rad; 4-decimal rounding gave 0.0087 (outside)."""
    xml = Humanoid(legs=False).xml().replace('name="left_elbow_joint" axis="0.000000 1.000000 0.000000" range="-0.2 2.5"',
                                             'name="left_elbow_joint" axis="0.000000 1.000000 0.000000" range="0.00872665 2.5"')
    assert "0.00872665" in xml
    (tmp_path / "m.xml").write_text(xml)
    write_bundle(draft_bundle(tmp_path / "m.xml", "r"), tmp_path / "b")
    assert check_robot_bundle(tmp_path / "b", retargeters=(), strict=False).ok


def test_meshes_that_exist_are_kept_for_the_viewer(tmp_path):
    """A description with its mesh files: they travel into the bundle's meshes/ and the model loads there."""
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "torso.obj").write_text(
        "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    xml = Humanoid().xml().replace("<worldbody>", '<asset><mesh name="torso_mesh" file="torso.obj"/></asset><worldbody>', 1)
    xml = xml.replace('<compiler angle="radian"/>', '<compiler angle="radian" meshdir="meshes"/>')
    xml = xml.replace('<body name="torso_link"', '<body name="torso_link"', 1)
    i = xml.index('<body name="torso_link"')
    j = xml.index(">", i) + 1
    xml = xml[:j] + '<geom type="mesh" mesh="torso_mesh" contype="0" conaffinity="0" group="1"/>' + xml[j:]
    (tmp_path / "m.xml").write_text(xml)
    draft = draft_bundle(tmp_path / "m.xml", "meshy")
    assert not any("mesh files are missing" in n for n in draft.notes)
    out = write_bundle(draft, tmp_path / "b")
    assert (out / "retargetkit_robot_meshy" / "meshes" / "torso.obj").is_file()
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(out / "retargetkit_robot_meshy" / "meshy.xml"))
    assert m.nmesh == 1
    assert check_robot_bundle(out, retargeters=(), strict=False).ok


def test_cli_init_bad_files_and_out_folders_are_one_line(tmp_path, capsys):
    (tmp_path / "garbled.xml").write_text("not xml at all")
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "m.xml").write_text(Humanoid().xml())
    for args, message in [
        ([str(tmp_path / "garbled.xml"), "--name", "x", "--out", str(tmp_path / "o1")], "cannot read the model: XML parse error"),
        ([str(tmp_path / "m.xml"), "--name", "x", "--out", str(tmp_path / "a_file")], "is a file, expected a folder"),
    ]:
        assert main(["robot", "init", *args]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err
