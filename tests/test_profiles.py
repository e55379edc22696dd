"""Human profiles: detection from real files, missing role joints, profile YAML validation."""

from __future__ import annotations

import numpy as np
import pytest

from retargetkit.formats.bvh import read_bvh
from retargetkit.errors import ConfigError, ProfileError
from retargetkit.humans.profiles import available_profiles, detect_profile, get_profile, load_profile, with_profile
from retargetkit.kinematics.skeleton import BODY_ROLES, Skeleton

from conftest import sample_evenly


def test_builtin_profiles_registered():
    profiles = available_profiles()
    assert {"mocopi", "bandai"} <= set(profiles)
    mocopi = profiles["mocopi"]
    assert len(mocopi.joints) == 27 and mocopi.units == "cm" and mocopi.up == "Y"
    assert set(mocopi.roles) == set(BODY_ROLES)
    assert len(profiles["bandai"].joints) == 22


def test_detects_mocopi(mocopi_files):
    for path in mocopi_files:
        sk = read_bvh(path).skeleton
        assert detect_profile(sk).name == "mocopi"
        with_roles = with_profile(sk)
        assert with_roles.profile == "mocopi"
        assert with_roles.roles["pelvis"] == "root" and with_roles.end_effectors["left_hand"] == "l_hand"
        assert with_roles.spine_chain[0] == "torso_1"
        assert with_roles.role_index("head") == sk.index("head")


def test_detects_bandai(bandai_files):
    for path in sample_evenly(bandai_files, 5):
        sk = read_bvh(path).skeleton
        assert detect_profile(sk).name == "bandai"
        assert with_profile(sk).roles["pelvis"] == "Hips"


def test_no_profile_for_unknown_skeleton():
    sk = Skeleton(("a", "b"), (-1, 0), np.zeros((2, 3)))
    assert detect_profile(sk) is None
    with pytest.raises(ProfileError) as info:
        with_profile(sk)
    assert "bandai" in str(info.value) and "mocopi" in str(info.value)


def test_unknown_profile_name():
    sk = Skeleton(("a",), (-1,), np.zeros((1, 3)))
    with pytest.raises(ProfileError) as info:
        with_profile(sk, "kinect")
    assert "kinect" in str(info.value) and "mocopi" in str(info.value)


def test_missing_role_joint_names_the_joints(chair_bvh):
    sk = read_bvh(chair_bvh).skeleton
    # rename two role joints: the skeleton no longer fits the profile
    names = tuple({"l_hand": "left_hand_x", "head": "skull"}.get(n, n) for n in sk.names)
    broken = Skeleton(names, sk.parents, sk.offsets)
    assert detect_profile(broken) is None  # not all joints present
    with pytest.raises(ProfileError) as info:
        with_profile(broken, "mocopi")
    msg = str(info.value)
    assert "mocopi" in msg and "head" in msg and "l_hand" in msg
    with pytest.raises(ProfileError):
        get_profile("mocopi").apply(broken)


def test_detection_prefers_the_largest_full_match(tmp_path):
    from retargetkit.humans.profiles import HumanProfile

    small = HumanProfile("small", ("a",), {"pelvis": "a"}, {})
    big = HumanProfile("big", ("a", "b"), {"pelvis": "a", "head": "b"}, {})
    sk = Skeleton(("a", "b", "c"), (-1, 0, 1), np.zeros((3, 3)))
    assert detect_profile(sk, {"small": small, "big": big}).name == "big"
    assert big.match_score(Skeleton(("a",), (-1,), np.zeros((1, 3)))) == 0.5


GOOD_YAML = """name: tiny
units: cm
up: Y
forward: Z
joints: [hips, spine, head, hand_l]
spine_chain: [spine]
roles:
  pelvis: hips
  spine: spine
  head: head
end_effectors: {head: head, left_hand: hand_l}
"""


def _write(tmp_path, text, name="profile.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_load_profile_good(tmp_path):
    prof = load_profile(_write(tmp_path, GOOD_YAML))
    assert prof.name == "tiny" and prof.joints == ("hips", "spine", "head", "hand_l")
    assert prof.end_effectors == {"head": "head", "left_hand": "hand_l"}
    sk = Skeleton(prof.joints, (-1, 0, 1, 1), np.zeros((4, 3)))
    assert prof.apply(sk).roles["head"] == "head"


@pytest.mark.parametrize(
    "replace, key, words",
    [
        (("  head: head\n", "  hed: head\n"), "roles.hed", "unknown role"),
        (("{head: head, left_hand", "{noggin: head, left_hand"), "end_effectors.noggin", "unknown end-effector role"),
        (("  spine: spine\n", "  spine: backbone\n"), "roles.spine", "'backbone' is not in 'joints'"),
        (("spine_chain: [spine]", "spine_chain: [spine, tail]"), "spine_chain[1]", "'tail'"),
        (("units: cm", "units: inch"), "units", "expected one of"),
        (("up: Y", "up: W"), "up", "expected one of"),
        (("name: tiny\n", "name: tiny\ncolour: red\n"), "colour", "unknown key"),
        (("name: tiny\n", ""), "name", "missing required key"),
        (("joints: [hips, spine, head, hand_l]", "joints: hips"), "joints", "expected a list"),
        (("joints: [hips, spine, head, hand_l]", "joints: [hips, spine, head, hand_l, hips]"), "joints", "duplicate"),
    ],
)
def test_load_profile_errors_name_file_and_key(tmp_path, replace, key, words):
    path = _write(tmp_path, GOOD_YAML.replace(*replace))
    with pytest.raises(ConfigError) as info:
        load_profile(path)
    err = info.value
    assert err.path == str(path) and err.key == key, str(err)
    assert str(err).startswith(f"{path}: {key}: ")
    assert words in str(err)


def test_load_profile_bad_files(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_profile(tmp_path / "nope.yaml")
    assert "nope.yaml" in str(info.value) and "not found" in str(info.value)
    path = _write(tmp_path, "name: [unclosed\n")
    with pytest.raises(ConfigError) as info:
        load_profile(path)
    assert f"{path}:" in str(info.value) and "invalid YAML" in str(info.value)
    path = _write(tmp_path, "- just\n- a list\n")
    with pytest.raises(ConfigError) as info:
        load_profile(path)
    assert "expected a mapping" in str(info.value)


def test_builtin_profile_files_are_valid():
    for name in ("mocopi", "bandai"):
        prof = get_profile(name)
        assert set(prof.end_effectors) == {"head", "left_hand", "right_hand", "left_foot", "right_foot"}
        assert all(j in prof.joints for j in prof.spine_chain)
