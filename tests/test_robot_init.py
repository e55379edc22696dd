"""`retargetkit robot init` / `robot check`: bundles drafted from MJCF/URDF, checked by the contract suite.

Torobo's own MJCF must give today's intermediate skeleton (1 mm); the shipped G1 bundles must be
exactly what `robot init` makes of the shared description (`g1`: the whole body on a floating base,
`g1_upper`: `--upper-body`); synthetic humanoids cover arms of 4-7 hinges, no waist / head / legs,
a head on a joint above the arms, opaque names, rotated body frames, a floating base, missing
meshes and a bent zero pose, and legs of 3 or 6 hinges with toes, sole plates, no foot geometry,
a tilted foot and no free joint.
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
G1_DIRS = {"g1": REPO / "robots" / "g1", "g1_upper": REPO / "robots" / "g1_upper"}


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


@pytest.mark.parametrize("name, upper_body", [("g1", False), ("g1_upper", True)])
def test_shipped_g1_bundles_are_what_robot_init_makes(g1_source, tmp_path, name, upper_body):
    """Unedited: regenerating from the shared description gives the shipped files byte for byte
    (g1_upper's pyproject.toml but for the licence line of the trained model, models/ itself)."""
    write_bundle(draft_bundle(g1_source, name, upper_body=upper_body), tmp_path / name)
    pkg = f"retargetkit_robot_{name}"
    for rel in (f"{pkg}/robot.yaml", f"{pkg}/{name}.xml", f"{pkg}/__init__.py", f"{pkg}/LICENSE"):
        assert (tmp_path / name / rel).read_text() == (G1_DIRS[name] / rel).read_text(), rel
    made, shipped = ((d / "pyproject.toml").read_text().splitlines() for d in (tmp_path / name, G1_DIRS[name]))
    if upper_body:
        made, shipped = ([ln for ln in x if not ln.startswith("license = ")] for x in (made, shipped))
    assert made == shipped


def test_g1_upper_bundle_passes_the_contract_suite():
    report = check_robot_bundle("g1_upper", seconds=4.0)
    assert report.ok
    assert report.numbers["fk_error_mm"] < 1.0
    for ik in ("mink", "placo"):
        assert report.numbers[f"{ik}.limb_error_cm.left_hand"] < 10.0


def test_g1_whole_body_passes_the_contract_suite():
    report = check_robot_bundle("g1", seconds=4.0, strict=False)  # both IK back ends, on the floating base
    assert report.ok, "\n".join(report.lines())
    assert report.numbers["fk_error_mm"] < 1.0
    for ik in ("mink", "placo"):
        assert report.numbers[f"{ik}.limb_error_cm.left_hand"] < 10.0


def sole_corners(bundle) -> dict[str, np.ndarray]:
    """World corners ``(4, 3)`` of each sole at the kinematics' last pose."""
    kin = bundle.kinematics
    out = {}
    for side, sole in bundle.feet.items():
        f = bundle.frames[sole.frame]
        b = kin.body_id(f.body)
        out[side] = kin.data.xpos[b] + (np.asarray(f.pos) + sole.corners()) @ kin.data.xmat[b].reshape(3, 3).T
    return out


def test_g1_whole_body_stands_on_its_soles():
    """robots/g1: 29 hinges on a floating base, the soles (0.18 x 0.07 m, from the four sole spheres)
    flat on z = 0 at home with the root at its reference; moving the root moves the soles with it."""
    from retargetkit.robots.bundle import get_robot

    g1 = get_robot("g1")
    assert g1.floating_base and g1.n_joints == 29 and g1.base_body == "pelvis"
    assert {s: (f.length, f.width) for s, f in g1.feet.items()} == {"left": (0.18, 0.07), "right": (0.18, 0.07)}
    assert g1.legs["left"][0] == "left_hip_pitch_joint" and g1.legs["left"][-1] == "left_ankle_roll_joint"
    assert len(g1.legs["right"]) == 6 and not g1.home.any()
    kin = g1.kinematics
    kin.set_q(g1.home)
    for side, c in sole_corners(g1).items():
        assert np.all(np.abs(c[:, 2]) < 1e-3), (side, c)
        assert abs(c[:, 1].mean()) > 0.1 and (c[:, 1].mean() > 0) == (side == "left")
    p0 = kin.model.qpos0[kin.root_adr:kin.root_adr + 3]
    kin.set_q(g1.home, p0 + np.array([1.0, 2.0, 0.5]), np.array([np.cos(0.5), 0.0, 0.0, np.sin(0.5)]))
    assert all(np.allclose(c[:, 2], 0.5, atol=1e-3) for c in sole_corners(g1).values())
    i = g1.joint_index("left_knee_joint")
    assert g1.velocity_limits[i] == 10.0 and g1.velocity_limits[g1.joint_index("left_elbow_joint")] == 3.0


def test_g1_plan(g1_source):
    d = draft_bundle(g1_source, "g1")
    y = d.robot_yaml
    inter = y["intermediate_skeleton"]
    joints = [j["robot_joint"] for j in inter["joints"] if "robot_joint" in j]
    assert len(joints) == 29 and joints[:3] == ["waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint"]
    assert d.whole_body and y["base"] == "floating" and y["base_body"] == "pelvis"
    assert y["frames"]["head"]["body"] == "torso_link"
    assert y["frames"]["pelvis"] == {"body": "pelvis"}
    assert y["frames"]["left_hip"] == {"body": "left_hip_pitch_link"}
    assert y["frames"]["left_knee"] == {"body": "left_knee_link"}
    assert y["frames"]["right_ankle"] == {"body": "right_ankle_pitch_link"}
    assert y["frames"]["left_foot"] == {"body": "left_ankle_roll_link", "pos": [0.035, 0.0, -0.035]}
    assert y["feet"]["right"] == {"frame": "right_foot", "size": [0.18, 0.07]}
    assert y["end_effectors"]["left_foot"] == "left_foot"
    roles = inter["roles"]
    assert (roles["left_upper_leg"], roles["left_lower_leg"], roles["left_foot"]) == ("LeftHipPitch", "LeftKnee", "LeftAnklePitch")
    assert "left_toes" not in roles and roles["left_forearm"] == "LeftElbow" and roles["left_hand"] == "LeftWristPitch"
    ends = {j["end_effector"]: j for j in inter["joints"] if "end_effector" in j}
    assert ends["left_foot"]["parent"] == "LeftAnkleRoll" and ends["left_foot"]["offset"] == [0.0, -3.5, 3.5]
    assert y["license"].startswith("BSD-3-Clause")
    assert 1.2 < y["height"] < 1.4
    assert any("mesh files are missing" in n for n in d.notes) and not any("made fixed" in n for n in d.notes)
    assert any("12 leg hinges 10.0 rad/s" in n for n in d.notes)


def test_g1_upper_plan(g1_source):
    d = draft_bundle(g1_source, "g1_upper", upper_body=True)
    y = d.robot_yaml
    joints = [j["robot_joint"] for j in y["intermediate_skeleton"]["joints"] if "robot_joint" in j]
    assert len(joints) == 17 and not d.whole_body and "base" not in y and "feet" not in y
    assert y["intermediate_skeleton"]["roles"]["left_hand"] == "LeftWristPitch"
    assert any("floating base" in n and "made fixed" in n for n in d.notes)
    assert any("12 joints outside the upper body's hinges frozen" in n for n in d.notes)


@pytest.mark.parametrize("upper_body", [False, True])
def test_g1_from_the_urdf(tmp_path, upper_body):
    """The URDF's root link is fixed to the world: the whole body gets a free joint on it; its feet are
    two cylinders each (a 0.15 x 0.08 m sole); leg velocity limits come from its <limit velocity>."""
    urdf = shared_path("reference", "unitree_g1", "g1_custom_collision_29dof.urdf")
    draft = draft_bundle(urdf, "g1_urdf", upper_body=upper_body)
    write_bundle(draft, tmp_path / "b")
    report = check_robot_bundle(tmp_path / "b", seconds=3.0, strict=False)  # mink and placo
    assert report.ok, "\n".join(report.lines())
    y = yaml.safe_load((tmp_path / "b" / "retargetkit_robot_g1_urdf" / "robot.yaml").read_text())
    assert y["velocity_limits"]["left_elbow_joint"] > 0  # from the URDF's <limit velocity>
    if upper_body:
        assert "base" not in y and len(y["intermediate_skeleton"]["tpose"]) == 17
        return
    assert y["base"] == "floating" and any("added one on the base body pelvis" in n for n in draft.notes)
    assert y["feet"]["left"]["size"] == [0.15, 0.08] and y["frames"]["left_foot"]["pos"] == [0.05, 0.0, -0.04]
    assert y["velocity_limits"]["left_knee_joint"] == 20.0 and len(y["intermediate_skeleton"]["tpose"]) == 29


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
    legs = 2 * robot.leg_dof if robot.legs else 0
    assert len(driven) == robot.waist + robot.neck_above_arms + robot.head + 2 * robot.arm_dof + legs
    assert draft.whole_body == robot.legs and (draft.robot_yaml.get("base") == "floating") == robot.legs
    write_bundle(draft, tmp_path / "bundle")
    report = check_robot_bundle(tmp_path / "bundle", seconds=3.0, strict=False)  # mink and placo
    assert report.ok, "\n".join(report.lines())
    for ik in ("mink", "placo"):
        assert report.numbers[f"{ik}.limb_error_cm.left_hand"] < 0.25 * 100 * robot.scale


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


@pytest.mark.parametrize("upper_body", [False, True])
def test_keyframes_tendons_contact_pairs_and_gear_drives_of_frozen_parts(tmp_path, upper_body):
    """Menagerie-style models (Booster T1, Apollo, ToddlerBot) carry keyframes sized for the floating
    base, tendons and equalities over leg joints, contact pairs naming mesh geoms and gear-drive side
    branches at the shoulder; none of that may stop `robot init`, whole body (the legs kept) or upper
    body (the legs frozen)."""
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
    draft = draft_bundle(tmp_path / "m.xml", "menagerie_like", upper_body=upper_body)
    assert any("keyframes dropped" in n for n in draft.notes)
    driven = [j["robot_joint"] for j in draft.robot_yaml["intermediate_skeleton"]["joints"] if "robot_joint" in j]
    legs = 0 if upper_body else 2 * h.leg_dof
    assert "left_roll_drive_joint" not in driven and len(driven) == h.waist + h.head + 2 * h.arm_dof + legs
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


LEGGED = [
    Humanoid(leg_dof=6),
    Humanoid(leg_dof=6, toe=True, foot_geom="box"),
    Humanoid(foot_geom="none"),
    Humanoid(leg_dof=6, foot_tilt=0.3, floating=False),
    Humanoid(foot_tilt=-0.2, opaque_names=True, rotated_frames=True),
    Humanoid(leg_dof=6, foot_geom="none", scale=0.6, opaque_names=True),
    Humanoid(toe=True, scale=1.3),
]


@pytest.mark.parametrize("robot", LEGGED, ids=lambda h: h.name())
def test_legged_humanoids_draft_a_floating_base_that_passes_the_contract_suite(robot, tmp_path):
    """Legs of 3 or 6 hinges, toes, sole plates, feet without geometry, a tilted foot (levelled by
    its ankle at home), no free joint (one is added): the whole body on a floating base, its soles
    flat on the floor at home, its skeleton FK-consistent with the root moved."""
    src = tmp_path / "model.xml"
    src.write_text(robot.xml())
    draft = draft_bundle(src, "legged")
    y = draft.robot_yaml
    assert draft.whole_body and y["base"] == "floating"
    assert [len(y["legs"][s]) for s in ("left", "right")] == [robot.leg_dof, robot.leg_dof]
    roles = y["intermediate_skeleton"]["roles"]
    assert ("left_toes" in roles) == robot.toe and ("right_toes" in roles) == robot.toe
    driven = {j["robot_joint"] for j in y["intermediate_skeleton"]["joints"] if "robot_joint" in j}
    assert set(y["legs"]["left"]) <= driven and len(driven) == 2 * (robot.leg_dof + robot.toe + robot.arm_dof) + robot.waist + robot.head
    assert any("no free joint" in n for n in draft.notes) == (not robot.floating)
    assert any("no collision geometry: its sole" in n for n in draft.notes) == (robot.foot_geom == "none")
    assert any("tilted" in n for n in draft.notes) == bool(robot.foot_tilt)
    assert bool(y["home"]) == bool(robot.foot_tilt)
    write_bundle(draft, tmp_path / "b")
    report = check_robot_bundle(tmp_path / "b", retargeters=(), strict=False)
    assert report.ok, "\n".join(report.lines())
    assert report.numbers["fk_error_mm"] < 1.0


def test_legged_humanoid_with_upper_body_drafts_todays_fixed_base(tmp_path, capsys):
    """`--upper-body` on a legged model: the legs frozen, the free joint removed, no feet."""
    src = tmp_path / "model.xml"
    src.write_text(Humanoid(leg_dof=6, arm_dof=6).xml())
    out = tmp_path / "pkg"
    assert main(["robot", "init", str(src), "--name", "upper", "--out", str(out), "--upper-body"]) == 0
    said = capsys.readouterr().out
    assert "(fixed)" in said and "left leg" not in said
    y = yaml.safe_load((out / "retargetkit_robot_upper" / "robot.yaml").read_text())
    assert "base" not in y and "feet" not in y and "legs" not in y and "left_foot" not in y["frames"]
    assert len(y["intermediate_skeleton"]["tpose"]) == 3 + 2 + 2 * 6
    assert "--upper-body" in (out / "retargetkit_robot_upper" / "robot.yaml").read_text().splitlines()[1]
    assert main(["robot", "check", str(out), "--no-ik"]) == 0
    assert "feet and legs declared for a floating base: fixed base" in capsys.readouterr().out


@pytest.fixture
def legged_bundle(tmp_path) -> Path:
    src = tmp_path / "model.xml"
    src.write_text(Humanoid(leg_dof=6).xml())
    write_bundle(draft_bundle(src, "legged"), tmp_path / "b")
    return tmp_path / "b" / "retargetkit_robot_legged" / "robot.yaml"


def _edit(path: Path, change) -> None:
    data = yaml.safe_load(path.read_text())
    change(data)
    path.write_text(yaml.safe_dump(data, sort_keys=False))


def _check_lines(path: Path, capsys) -> str:
    assert main(["robot", "check", str(path.parent), "--no-ik"]) == 1
    return capsys.readouterr().out


def test_robot_check_finds_a_sole_off_the_floor(legged_bundle, capsys):
    _edit(legged_bundle, lambda d: d["frames"]["left_foot"]["pos"].__setitem__(2, d["frames"]["left_foot"]["pos"][2] + 0.005))
    out = _check_lines(legged_bundle, capsys)
    assert "FAIL soles flat on the floor at home" in out and "left sole corners at z = 5.0" in out


def test_robot_check_finds_a_leg_skeleton_off_the_model(legged_bundle, capsys):
    def shift_knee(d):
        knee = next(j for j in d["intermediate_skeleton"]["joints"] if j.get("robot_joint") == "left_knee_joint")
        knee["offset"][2] += 0.2  # 2 mm
    _edit(legged_bundle, shift_knee)
    assert "FAIL skeleton FK matches the robot" in _check_lines(legged_bundle, capsys)


def test_robot_check_finds_a_foot_end_off_its_frame(legged_bundle, capsys):
    _edit(legged_bundle, lambda d: d["frames"]["right_foot"]["pos"].__setitem__(0, d["frames"]["right_foot"]["pos"][0] + 0.01))
    out = _check_lines(legged_bundle, capsys)
    assert "FAIL skeleton FK matches the robot" in out and "end joint to end-effector frame" in out


def test_robot_check_wants_legs_and_leg_frames_for_a_floating_base(legged_bundle, capsys):
    def drop(d):
        del d["legs"]
        del d["frames"]["left_knee"]
    _edit(legged_bundle, drop)
    out = _check_lines(legged_bundle, capsys)
    assert "FAIL feet and legs declared for a floating base" in out and "legs.left" in out and "frames.left_knee" in out


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("feet"), "a floating base needs both feet (feet.left and feet.right)"),
    (lambda d: d.update(base="fixed"), "base fixed but the model's body 'pelvis' has a free joint"),
    (lambda d: d["legs"]["left"].append("no_such_joint"), "legs.left[6]: unknown robot joint 'no_such_joint'"),
    (lambda d: d["feet"]["left"].update(frame="left_hand_x"), "feet.left.frame: unknown frame 'left_hand_x'"),
    (lambda d: d["feet"]["left"].update(size=[0.2]), "feet.left.size"),
])
def test_bad_feet_and_legs_are_one_line_with_file_and_key(legged_bundle, capsys, change, message):
    _edit(legged_bundle, change)
    out = _check_lines(legged_bundle, capsys)
    line = next(ln for ln in out.splitlines() if ln.startswith("FAIL loads"))
    assert message in line and str(legged_bundle) in line, line


def test_legs_without_an_ankle_draft_the_upper_body_and_say_why(tmp_path):
    """Legs of hip pitch, hip roll and knee hinges only: no sole to stand on, so the upper body on a
    fixed base, with the reason first among the notes."""
    xml = Humanoid().xml()
    for side in ("left", "right"):
        xml = xml.replace(f'<joint name="{side}_ankle_joint" axis="0 1 0" range="-1 1"/>', "")
        xml = xml.replace(f'<joint name="{side}_hip_pitch_joint" axis="0 1 0" range="-2 2"/>',
                          f'<joint name="{side}_hip_pitch_joint" axis="0 1 0" range="-2 2"/>'
                          f'<joint name="{side}_hip_roll_joint" axis="1 0 0" range="-1 1"/>')
    (tmp_path / "m.xml").write_text(xml)
    draft = draft_bundle(tmp_path / "m.xml", "kneeless")
    assert not draft.whole_body and "base" not in draft.robot_yaml
    assert draft.notes[0].startswith("legs found but not drafted (a leg chain has no hinge below the knee, no ankle)")
    write_bundle(draft, tmp_path / "b")
    assert check_robot_bundle(tmp_path / "b", retargeters=(), strict=False).ok


def test_meshes_in_another_folder_are_copied_and_found(tmp_path):
    """A model whose meshes sit in its own ``meshdir`` (holosoma's G1 keeps them in ``assets/``): the
    package gets copies under ``meshes/`` and its model loads from them."""
    import mujoco

    from synthetic_robots import Humanoid

    xml = Humanoid(missing_mesh=True).xml().replace('file="missing_pelvis.stl"', 'file="pelvis.obj"')
    xml = xml.replace("<asset>", '<compiler meshdir="assets"/><asset>', 1)
    (tmp_path / "src" / "assets").mkdir(parents=True)
    (tmp_path / "src" / "assets" / "pelvis.obj").write_text(
        "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    (tmp_path / "src" / "m.xml").write_text(xml)
    draft = draft_bundle(tmp_path / "src" / "m.xml", "meshy")
    assert not any("missing" in n for n in draft.notes)
    write_bundle(draft, tmp_path / "out")
    pkg = tmp_path / "out" / "retargetkit_robot_meshy"
    assert (pkg / "meshes" / "pelvis.obj").is_file()
    model = mujoco.MjModel.from_xml_path(str(pkg / "meshy.xml"))
    assert model.nmesh == 1
