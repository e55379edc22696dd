"""Rigs without an installed profile: roles from names and tree, units and axes from the pose,
profiles by path, ``profile init`` (synthetic rigs of each family, and the shared external files)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from retargetkit.formats.bvh import parse_bvh, read_bvh
from retargetkit.errors import BVHError, ProfileError
from retargetkit.humans.profiles import load_profile, profile_motion
from retargetkit.humans.rigs import detect_axes_and_units, match_rig, split_name, units_for_height

from conftest import run_cli

# a 1.7 m person in the T-pose, facing +Z, Y up, left = +X (metres): role -> (parent role, offset)
BODY = {
    "pelvis": (None, (0, 0.95, 0)), "spine": ("pelvis", (0, 0.1, 0)), "chest": ("spine", (0, 0.25, 0)),
    "neck": ("chest", (0, 0.15, 0)), "head": ("neck", (0, 0.1, 0)),
    "left_shoulder": ("chest", (0.05, 0.1, 0)), "left_upper_arm": ("left_shoulder", (0.13, 0, 0)),
    "left_forearm": ("left_upper_arm", (0.28, 0, 0)), "left_hand": ("left_forearm", (0.25, 0, 0)),
    "right_shoulder": ("chest", (-0.05, 0.1, 0)), "right_upper_arm": ("right_shoulder", (-0.13, 0, 0)),
    "right_forearm": ("right_upper_arm", (-0.28, 0, 0)), "right_hand": ("right_forearm", (-0.25, 0, 0)),
    "left_upper_leg": ("pelvis", (0.1, -0.05, 0)), "left_lower_leg": ("left_upper_leg", (0, -0.42, 0)),
    "left_foot": ("left_lower_leg", (0, -0.4, 0)),
    "right_upper_leg": ("pelvis", (-0.1, -0.05, 0)), "right_lower_leg": ("right_upper_leg", (0, -0.42, 0)),
    "right_foot": ("right_lower_leg", (0, -0.4, 0)),
}
SIDES = ("shoulder", "upper_arm", "forearm", "hand", "upper_leg", "lower_leg", "foot")


def _sided(left: dict, right_of) -> dict:
    out = dict(left)
    for part in SIDES:
        if f"left_{part}" in left:
            out[f"right_{part}"] = right_of(left[f"left_{part}"])
    return out


#: the roles a family below names, in the order of its names
FAMILY_ROLES = ("pelvis", "spine", "chest", "neck", "head", "left_shoulder", "left_upper_arm", "left_forearm", "left_hand",
                "left_upper_leg", "left_lower_leg", "left_foot")


def _family(names: str, right_of=lambda n: n.replace("Left", "Right"), prefix: str = "") -> dict:
    """role -> joint name: ``prefix`` + ``names`` (one per role of FAMILY_ROLES), the right side's
    names ``right_of`` the left's."""
    return _sided(dict(zip(FAMILY_ROLES, (prefix + n for n in names.split()), strict=True)), right_of)


FAMILIES = {
    "cmu": _family("Hips LowerBack Spine1 Neck Head LeftShoulder LeftArm LeftForeArm LeftHand LeftUpLeg LeftLeg LeftFoot"),
    "mixamo": _family("Hips Spine Spine2 Neck Head LeftShoulder LeftArm LeftForeArm LeftHand LeftUpLeg LeftLeg LeftFoot",
                      prefix="mixamorig:"),
    "lafan1": _family("Hips Spine Spine2 Neck Head LeftShoulder LeftArm LeftForeArm LeftHand LeftUpLeg LeftLeg LeftFoot"),
    "xsens": _family("Pelvis L5 T8 Neck Head LeftShoulder LeftUpperArm LeftForeArm LeftHand LeftUpperLeg LeftLowerLeg "
                     "LeftFoot"),
    "neuron": _family("Hips Spine Spine3 Neck Head LeftShoulder LeftArm LeftForeArm LeftHand LeftUpLeg LeftLeg LeftFoot"),
    "rokoko": _family("Hips Spine1 Spine4 Neck Head LeftShoulder LeftArm LeftForeArm LeftHand LeftThigh LeftShin "
                      "LeftFoot"),
    "optitrack": _family("Hips Ab Chest Neck Head LShoulder LUArm LFArm LHand LThigh LShin LFoot", lambda n: "R" + n[1:]),
    "mocapbank": _family("Hips Chest Chest2 Neck Head LeftCollar LeftShoulder LeftElbow LeftWrist LeftHip LeftKnee "
                         "LeftAnkle"),
    "prefix_L_": _family("pelvis spine_01 spine_03 neck_01 head L_clavicle L_upperarm L_lowerarm L_hand L_thigh L_calf "
                         "L_foot", lambda n: "R" + n[1:]),
    "suffix_L": _family("pelvis spine_01 spine_02 neck head clavicle_l upperarm_l lowerarm_l hand_l thigh_l calf_l "
                        "foot_l", lambda n: n[:-1] + "r"),
    "dot_L": _family("hips spine chest neck head shoulder.L upper_arm.L forearm.L hand.L thigh.L shin.L foot.L",
                     lambda n: n[:-1] + "R"),
    "daz_l": _family("hip abdomen chest neck head lCollar lShldr lForeArm lHand lThigh lShin lFoot", lambda n: "r" + n[1:]),
}
FAMILIES["mixamo7"] = {k: v.replace("mixamorig:", "mixamorig7:") for k, v in FAMILIES["mixamo"].items()}
# (up axis, a rotation taking the Y-up / +Z-forward body to it)
AXES = {"Y": np.eye(3), "Z": np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]),  # +Y -> +Z, +Z -> -Y
        "-Y": np.diag([1, -1, -1]), "-Z": np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]])}
FORWARD = {"Y": "Z", "Z": "-Y", "-Y": "-Z", "-Z": "Y"}
UNITS = {"m": 1.0, "cm": 100.0, "mm": 1000.0, "in": 1 / 0.0254, "cmu": 0.45 / 0.0254}


def make_bvh(names: dict, units: str = "cm", up: str = "Y", fingers: bool = False, frames: int = 3) -> str:
    """A BVH text of the BODY skeleton under ``names`` (role -> joint name), in ``units``, ``up`` axis up."""
    R, k = AXES[up], UNITS[units]
    kids: dict = {}
    for role, (parent, _) in BODY.items():
        kids.setdefault(parent, []).append(role)
    lines, order = ["HIERARCHY"], []

    def emit(role, depth):
        pad = "  " * depth
        off = R @ np.array(BODY[role][1]) * k
        kw = "ROOT" if depth == 0 else "JOINT"
        lines.append(f"{pad}{kw} {names[role]}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {off[0]:.5f} {off[1]:.5f} {off[2]:.5f}")
        chans = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if depth == 0 else "3 Zrotation Xrotation Yrotation"
        lines.append(f"{pad}  CHANNELS {chans}")
        order.append(role)
        children = kids.get(role, [])
        if fingers and role.endswith("_hand"):
            side = role.split("_")[0]
            for finger in ("Index1", "Thumb1"):
                fo = R @ np.array([0.05 if side == "left" else -0.05, 0, 0.02]) * k
                lines.extend([f"{pad}  JOINT {names[role]}{finger}", pad + "  {", f"{pad}    OFFSET {fo[0]:.5f} {fo[1]:.5f} {fo[2]:.5f}",
                          f"{pad}    CHANNELS 3 Zrotation Xrotation Yrotation", f"{pad}    End Site", pad + "    {",
                              f"{pad}      OFFSET {fo[0]:.5f} {fo[1]:.5f} {fo[2]:.5f}", pad + "    }", pad + "  }"])
                order.append(None)
        for c in children:
            emit(c, depth + 1)
        if not children and not (fingers and role.endswith("_hand")):
            tip = R @ (np.array([0, 0.12, 0]) if role == "head" else np.array(BODY[role][1]) * 0.3) * k
            lines.extend([f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET {tip[0]:.5f} {tip[1]:.5f} {tip[2]:.5f}",
                          pad + "  }"])
        lines.append(pad + "}")

    emit("pelvis", 0)
    n_ch = 6 + 3 * (len(order) - 1)
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.033333"]
    root = R @ np.array(BODY["pelvis"][1]) * k
    for t in range(frames):
        lines.append(" ".join([f"{root[0] + t * 0.01:.5f}", f"{root[1]:.5f}", f"{root[2]:.5f}"] + ["0"] * (n_ch - 3)))
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_each_rig_family_is_matched(family):
    names = FAMILIES[family]
    motion = parse_bvh(make_bvh(names, fingers=family in ("mixamo", "neuron", "cmu")))
    m = match_rig(motion.skeleton)
    assert m.missing == [], (family, m.missing)
    for role in ("pelvis", "chest", "head") + tuple(f"{s}_{p}" for s in ("left", "right") for p in SIDES):
        assert m.roles[role] == names[role], (family, role, m.roles.get(role))
    assert m.confidence >= 0.7


@pytest.mark.parametrize("units", sorted(UNITS))
@pytest.mark.parametrize("up", sorted(AXES))
def test_units_and_axes_are_detected(units, up):
    motion = parse_bvh(make_bvh(FAMILIES["lafan1"], units=units, up=up))
    prof_motion = profile_motion(motion)
    sk = prof_motion.skeleton
    assert (sk.units, sk.up, sk.forward) == (units, up, FORWARD[up])
    a = detect_axes_and_units(motion.skeleton, match_rig(motion.skeleton).roles, motion.positions())
    assert 1.6 < a.height_m < 1.9  # 1.74 m from the feet to the head's end site


def test_side_conventions():
    for name, side in [("LeftArm", "left"), ("RightArm", "right"), ("L_Arm", "left"), ("Arm_L", "left"),
                       ("arm.L", "left"), ("lShldr", "left"), ("rForeArm", "right"), ("LHipJoint", "left"),
                       ("ArmLeft", "left"), ("mixamorig7:RightHand", "right"), ("LowerBack", None), ("L5", None),
                       ("ROOT", None), ("Hips", None)]:
        assert split_name(name)[0] == side, name
    assert split_name("mixamorig:LeftForeArm") == ("left", "forearm")
    assert split_name("LeftHandThumb1") == ("left", "finger")
    assert split_name("HeadTop_End")[1] == "ignore"


def test_units_for_height():
    assert units_for_height(1.75) == "m" and units_for_height(175) == "cm" and units_for_height(1750) == "mm"
    assert units_for_height(66) == "in" and units_for_height(29) == "cmu"


def test_unnamed_hands_are_found_by_the_tree():
    names = dict(FAMILIES["cmu"], left_hand="J17", right_hand="J23", left_forearm="J16", right_forearm="J22")
    m = match_rig(parse_bvh(make_bvh(names)).skeleton)
    assert m.missing == [] and (m.roles["left_hand"], m.roles["right_forearm"]) == ("J17", "J22")
    assert {"left_hand", "left_forearm", "right_hand", "right_forearm"} <= set(m.by_tree)
    assert m.confidence < 0.9  # placed by position, so less sure


def test_a_rig_without_sides_gets_a_clear_error_and_a_draft(tmp_path):
    arms = {f"{s}_{p}": f"Arm{'AB'[k]}{i}" for k, s in enumerate(("left", "right"))
            for i, p in enumerate(("shoulder", "upper_arm", "forearm", "hand"))}
    names = dict(FAMILIES["cmu"], **arms)
    path = tmp_path / "odd.bvh"
    path.write_text(make_bvh(names))
    motion = read_bvh(path)
    m = match_rig(motion.skeleton)
    assert set(m.missing) == {"left_upper_arm", "left_forearm", "left_hand", "right_upper_arm", "right_forearm",
                              "right_hand"}
    with pytest.raises(ProfileError, match="could not find left_upper_arm, .*right_hand; .*retargetkit profile init"):
        profile_motion(motion)
    r = run_cli("profile", "init", str(path), "--out", str(tmp_path / "odd.yaml"))
    assert r.returncode == 0, r.stderr
    assert "missing: left_upper_arm, left_forearm, left_hand, right_upper_arm, right_forearm, right_hand" in r.stdout
    draft = (tmp_path / "odd.yaml").read_text()
    # naming only the roles it could not find makes it work
    for role in m.missing:
        todo = f"  # {role}: TODO (not found; needed for retargeting)"
        assert todo in draft, role
        draft = draft.replace(todo, f"  {role}: {names[role]}")
    (tmp_path / "odd.yaml").write_text(draft)
    prof = load_profile(tmp_path / "odd.yaml")
    assert prof.roles["left_hand"] == "ArmA3" and prof.units == "cm" and prof.up == "Y"
    info = run_cli("info", str(path), "--profile", str(tmp_path / "odd.yaml"), "--json")
    assert info.returncode == 0, info.stderr
    out = json.loads(info.stdout)
    assert out["profile"] == "odd" and out["profile_from"] == "file" and out["roles"]["right_hand"] == "ArmB3"
    p = tmp_path / "p.yaml"
    p.write_text(f"source: {{type: bvh, path: odd.bvh, profile: odd.yaml}}\nrobot: torobo\nretargeters: [mink]\n")
    assert run_cli("run", str(p), cwd=tmp_path).returncode == 0


def test_profile_by_path_in_a_pipeline(tmp_path):
    """``profile:`` takes a YAML path, relative to the pipeline file."""
    bvh = tmp_path / "rig.bvh"
    bvh.write_text(make_bvh(FAMILIES["optitrack"], units="m", up="Z", frames=20))
    (tmp_path / "profiles").mkdir()
    r = run_cli("profile", "init", str(bvh), "--out", str(tmp_path / "profiles" / "rig.yaml"))
    assert r.returncode == 0, r.stderr
    p = tmp_path / "p.yaml"
    p.write_text(f"source: {{type: bvh, path: rig.bvh, profile: profiles/rig.yaml}}\nrobot: torobo\n"
                 f"retargeters: [{{type: mink}}]\nsinks: [{{type: files, dir: out}}]\n")
    run = run_cli("run", str(p), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text(p.read_text().replace("profiles/rig.yaml", "profiles/none.yaml"))
    r = run_cli("run", str(bad), cwd=tmp_path)
    assert r.returncode == 2 and "source.profile" in r.stderr and "no such profile file" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_a_profile_that_does_not_fit_is_an_error(shared_dir):
    """``info --profile bandai`` on a CMU file used to exit 0 with empty roles."""
    cmu = shared_dir / "data" / "human" / "external" / "pybvh" / "cmu_12_01_walk.bvh"
    r = run_cli("info", str(cmu), "--profile", "bandai")
    assert r.returncode == 2
    assert r.stderr.startswith("error:") and len(r.stderr.strip().splitlines()) == 1
    assert "cmu_12_01_walk.bvh" in r.stderr and "profile 'bandai'" in r.stderr and "Traceback" not in r.stderr


# -- the shared external files -------------------------------------------------------------
EXPECTED = {  # file: (family, units, up)
    "pybvh/cmu_12_01_walk.bvh": ("cmu", "cmu", "Y"),
    "bvh-python/test_freebvh.bvh": ("mixamo", "cm", "Y"),
    "bvh-python/test_mocapbank.bvh": ("mocapbank", "cm", "Y"),
    "pybvh/bvh_example.bvh": ("lafan1", "in", "Z"),
    "pybvh/bvh_test3.bvh": ("mixamo-like", "in", "Z"),
    "fairmotion/pfnn_hierarchy.bvh": ("cmu", "m", "Y"),
    "video2bvh/cxk.bvh": ("cmu", "mm", "Z"),
    "pymo/AV_8Walk_Meredith_HVHA_Rep1.bvh": ("mixamo-like", "in", "Y"),
}


def _external(shared_dir) -> Path:
    d = shared_dir / "data" / "human" / "external"
    if not d.is_dir():
        pytest.skip(f"{d} is absent (the shared data)")
    return d


def test_every_humanoid_external_file_is_profiled(shared_dir):
    d = _external(shared_dir)
    humanoids = 0
    for f in sorted(d.rglob("*.bvh")):
        try:
            motion = read_bvh(f)
        except BVHError:
            continue  # the malformed ones are tested by test_bvh
        names = " ".join(motion.skeleton.names).lower()
        if not ("hand" in names or "wrist" in names):
            continue  # a toy tree (2-4 joints), not a person
        humanoids += 1
        info = json.loads(run_cli("info", str(f), "--json").stdout)
        assert info["profile"].startswith("auto:"), f
        for role in ("pelvis", "head", "left_upper_arm", "left_forearm", "left_hand", "right_upper_arm",
                     "right_forearm", "right_hand"):
            assert role in info["roles"], (f, role)
        assert 1.3 <= info["height_m"] <= 2.0, (f, info["height_m"])
        rel = str(f.relative_to(d))
        if rel in EXPECTED:
            family, units, up = EXPECTED[rel]
            assert (info["profile"], info["units"], info["up"]) == ("auto:" + family, units, up), rel
    assert humanoids >= 12


def test_toy_files_are_not_profiled_and_say_why(shared_dir):
    d = _external(shared_dir)
    r = run_cli("info", str(d / "pybvh-synthetic" / "dot_lr.bvh"), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["profile"] is None and "left_hand" in out["match"]["missing"]
    assert out["up"] == "Y"
    for name, up in (("neg_y_up", "-Y"), ("pos_z_up", "Z"), ("neg_z_up", "-Z")):
        assert json.loads(run_cli("info", str(d / "pybvh-synthetic" / f"{name}.bvh"), "--json").stdout)["up"] == up


def test_mink_runs_on_an_external_rig(shared_dir, tmp_path):
    d = _external(shared_dir)
    p = tmp_path / "p.yaml"
    p.write_text(f"source: {{type: bvh, path: {d / 'video2bvh' / 'cxk.bvh'}, stop: 4}}\nrobot: torobo\n"
                 f"retargeters: [{{type: mink}}]\nsinks: [{{type: files, dir: {tmp_path / 'out'}}}]\n")
    r = run_cli("run", str(p))
    assert r.returncode == 0, r.stderr
    metrics = json.loads((tmp_path / "out" / "mink" / "metrics.json").read_text())
    assert metrics["frames"] >= 100 and metrics["joint_limit_violations"] == 0


def test_a_profile_from_a_path_reaches_the_adapter(tmp_path, shared_dir):
    """The skeleton adapter (GAN input) finds a path profile's ``tpose`` and ``forearm_twist`` by the skeleton's name."""
    from retargetkit.humans.adapter import forearm_twist_joint, tpose_rotations
    clips = sorted((shared_dir / "data" / "human" / "bandai2").glob("*.bvh"))
    if not clips:
        pytest.skip("no bandai2 clips in the shared data")
    src = Path(__file__).resolve().parents[1] / "plugins" / "retargetkit_humans" / "profiles" / "bandai.yaml"
    text = src.read_text().replace("name: bandai", "name: my_bandai")
    assert "forearm_twist" not in text
    (tmp_path / "my_bandai.yaml").write_text(text + "forearm_twist: hand\n")
    motion = profile_motion(read_bvh(clips[0]), str(tmp_path / "my_bandai.yaml"))
    sk = motion.skeleton
    assert sk.profile == "my_bandai"
    installed = profile_motion(read_bvh(clips[0]), "bandai").skeleton
    assert np.allclose(tpose_rotations(sk), tpose_rotations(installed)) and not np.allclose(tpose_rotations(sk)[:, 0], 1)
    assert forearm_twist_joint(sk) == "hand" and forearm_twist_joint(installed) == "forearm"
