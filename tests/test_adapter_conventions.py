"""Human-skeleton adapter: rotations relative to each profile's T-pose, twist conventions (no ../shared needed).

The mocopi skeleton is the repository's demo clip's; the Bandai one is built
here with the Bandai files' rest offsets (every bone along +-X), so that the
profile's ``tpose`` table is what makes it a T-pose.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from retargetkit.kinematics import rotations as rot
from retargetkit.humans.adapter import SkeletonAdapter, adapt_motion, bone_direction_errors_deg, mapped_bones, tpose_rotations
from retargetkit.formats.bvh import read_bvh
from retargetkit.errors import ConfigError, ProfileError
from retargetkit.kinematics.motion import Motion
from retargetkit.humans.profiles import load_profile, with_profile
from retargetkit.kinematics.skeleton import Skeleton

DEMO = Path(__file__).resolve().parents[1] / "retargetkit" / "data" / "demo.bvh"

BANDAI_REST = [
    ("joint_Root", -1, (0, 0, 0)), ("Hips", 0, (0, 91.5, 0)), ("Spine", 1, (15.74, 0, 0)), ("Chest", 2, (8.98, -0.41, 0)),
    ("Neck", 3, (16.38, 0, 0)), ("Head", 4, (6.46, 0, 0)),
    ("Shoulder_L", 3, (12.99, -0.24, 4.98)), ("UpperArm_L", 6, (5.35, 0, 0)), ("LowerArm_L", 7, (24.33, 0, 0)),
    ("Hand_L", 8, (22.29, 0, 0)),
    ("Shoulder_R", 3, (12.99, -0.24, -4.98)), ("UpperArm_R", 10, (-5.35, 0, 0)), ("LowerArm_R", 11, (-24.33, 0, 0)),
    ("Hand_R", 12, (-22.29, 0, 0)),
    ("UpperLeg_L", 1, (-2.19, -6.47, 0)), ("LowerLeg_L", 14, (39.08, 0, 0)), ("Foot_L", 15, (40.99, 0, 0)),
    ("Toes_L", 16, (11.75, 0, 0)),
    ("UpperLeg_R", 1, (-2.19, 6.47, 0)), ("LowerLeg_R", 18, (-39.08, 0, 0)), ("Foot_R", 19, (-40.99, 0, 0)),
    ("Toes_R", 20, (-11.75, 0, 0)),
]


@pytest.fixture(scope="module")
def mocopi_sk() -> Skeleton:
    m = read_bvh(str(DEMO))
    return with_profile(m.skeleton, "mocopi")


@pytest.fixture(scope="module")
def bandai_sk() -> Skeleton:
    sk = Skeleton(tuple(n for n, _, _ in BANDAI_REST), tuple(p for _, p, _ in BANDAI_REST),
                  np.array([o for _, _, o in BANDAI_REST], float), "cm")
    return with_profile(sk, "bandai")


def _axis_angle(axis, deg):
    axis = np.asarray(axis, float)
    return rot.from_axis_angle(axis / np.linalg.norm(axis), np.radians(deg))


def synthetic(sk: Skeleton, T: int = 24) -> tuple[Motion, dict[str, np.ndarray]]:
    """A mocopi motion with known hand twist about the forearm, elbow flexion, humeral twist and head turn."""
    t = np.linspace(0.0, 1.0, T)
    q = rot.identity((T, sk.n_joints))
    known = {}

    def put(joint, quat):
        q[:, sk.index(joint)] = quat

    for side, s in (("l", 1.0), ("r", -1.0)):
        amp = 60.0 if side == "l" else -45.0
        # upper arm: down 50 and forward 30 degrees, plus a humeral twist
        down = _axis_angle([0, 0, -s], 50.0)
        fwd = _axis_angle([0, -s, 0], 30.0)
        twist_ua = rot.from_axis_angle(np.array([s, 0, 0]), np.radians(20.0 * np.sin(3 * t)))
        put(f"{side}_up_arm", rot.multiply(rot.multiply(fwd, down)[None], twist_ua))
        # forearm: elbow flexion only (mocopi keeps the forearm untwisted)
        put(f"{side}_low_arm", np.broadcast_to(_axis_angle([0, -s, 0], 70.0), (T, 4)))
        # hand: the pronation about the forearm (+-X at rest) and a little flexion
        tau = np.radians(amp * np.sin(2 * np.pi * t))
        known[side] = tau
        put(f"{side}_hand", rot.multiply(np.broadcast_to(_axis_angle([0, 0, 1], 10.0), (T, 4)),
                                         rot.from_axis_angle(np.array([1.0, 0, 0]), tau)))
    put("head", rot.multiply(_axis_angle([0, 1, 0], 30.0), rot.from_axis_angle(np.array([1.0, 0, 0]), np.radians(15 * t)))[...])
    put("neck_1", np.broadcast_to(_axis_angle([1, 0, 0], 8.0), (T, 4)))
    put("torso_3", np.broadcast_to(_axis_angle([1, 0, 0.3], 6.0), (T, 4)))
    put("root", rot.from_axis_angle(np.array([0, 1.0, 0]), np.radians(40 * t)))
    root = np.array([0.0, 93.0, 0.0]) + np.outer(t, [10.0, 0, 5.0])
    return Motion(sk, q, root, 30.0), known


def _from_tpose(m: Motion, role: str) -> np.ndarray:
    """World rotation of a role joint relative to its T-pose (the skeleton-independent orientation)."""
    sk = m.skeleton
    j = sk.role_index(role)
    return rot.multiply(m.world()[1][:, j], rot.conjugate(tpose_rotations(sk)[j]))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(a * b, -1)), 0, 1)))


def test_tpose_maps_to_tpose(mocopi_sk, bandai_sk):
    rest = Motion(mocopi_sk, rot.identity((1, mocopi_sk.n_joints)), mocopi_sk.offsets[:1].copy(), 30.0)
    there = adapt_motion(rest, bandai_sk)
    T_b = tpose_rotations(bandai_sk)
    glob = there.world()[1][0]
    # branching joints and joints without role children land exactly on the Bandai T-pose ...
    for role in ("pelvis", "chest", "head", "left_hand", "right_hand", "left_toes", "right_toes"):
        j = bandai_sk.role_index(role)
        assert _angle_deg(glob[j], T_b[j]) < 1e-6, role
    # ... so the chest stays upright (the old position-only fit tilted it by ~70 degrees)
    p = there.positions()[0]
    neck = p[bandai_sk.role_index("neck")] - p[bandai_sk.role_index("chest")]
    assert np.degrees(np.arccos(neck[1] / np.linalg.norm(neck))) < 1.0
    # and back: the Bandai T-pose is mocopi's rest pose
    T = rot.to_matrix(T_b)
    local = [T_b[j] if p < 0 else rot.from_matrix(T[p].T @ T[j]) for j, p in enumerate(bandai_sk.parents)]
    btpose = Motion(bandai_sk, np.array(local)[None], np.array([[0.0, 0.0, 0.0]]), 30.0)
    back = adapt_motion(btpose, mocopi_sk)
    g = back.world()[1][0]
    for role in ("pelvis", "chest", "head", "left_hand", "right_hand"):
        assert _angle_deg(g[mocopi_sk.role_index(role)], rot.identity()) < 1e-6, role


def test_hand_twist_and_head_survive_mocopi_bandai_mocopi(mocopi_sk, bandai_sk):
    m, known = synthetic(mocopi_sk)
    there = adapt_motion(m, bandai_sk)
    back = adapt_motion(there, mocopi_sk)
    pairs = mapped_bones(mocopi_sk, bandai_sk)
    assert bone_direction_errors_deg(m, back, pairs).max() < 2.0
    # hand and head orientations carry over (relative to each skeleton's T-pose), both ways
    for role in ("left_hand", "right_hand", "head", "pelvis", "chest"):
        assert _angle_deg(_from_tpose(m, role), _from_tpose(there, role)).max() < 1.0, role
        assert _angle_deg(_from_tpose(m, role), _from_tpose(back, role)).max() < 0.5, role
    for side, s, b in (("l", 1.0, "L"), ("r", -1.0, "R")):
        # mocopi convention on the way back: the twist in the hand, none in the forearm
        jh, jf = mocopi_sk.index(f"{side}_hand"), mocopi_sk.index(f"{side}_low_arm")
        got = rot.twist_angle(back.rotations[:, jh], np.array([1.0, 0, 0]))
        assert np.degrees(np.abs(got - known[side])).max() < 1.0
        assert np.degrees(np.abs(rot.twist_angle(back.rotations[:, jf], np.array([1.0, 0, 0])))).max() < 1.0
        # Bandai convention in between: the forearm carries it, the hand does not turn about the forearm
        D = {r: _from_tpose(there, f"{'left' if s > 0 else 'right'}_{r}") for r in ("upper_arm", "forearm", "hand")}
        fa_twist = rot.twist_angle(rot.multiply(rot.conjugate(D["upper_arm"]), D["forearm"]), np.array([s, 0, 0]))
        hand_twist = rot.twist_angle(rot.multiply(rot.conjugate(D["forearm"]), D["hand"]), np.array([s, 0, 0]))
        assert np.degrees(np.abs(s * fa_twist - known[side])).max() < 2.0, b
        assert np.degrees(np.abs(hand_twist)).max() < 1.0, b


def test_bone_directions_one_way(mocopi_sk, bandai_sk):
    m, _ = synthetic(mocopi_sk)
    there = adapt_motion(m, bandai_sk)
    limbs = [p for p in mapped_bones(mocopi_sk, bandai_sk) if p[0] not in ("chest", "pelvis")]
    assert bone_direction_errors_deg(m, there, limbs).max() < 0.5


def test_adapter_reuse_and_wrong_motion(mocopi_sk, bandai_sk):
    m, _ = synthetic(mocopi_sk)
    ad = SkeletonAdapter(mocopi_sk, bandai_sk)
    a, b = ad(m), adapt_motion(m, bandai_sk)
    assert np.allclose(a.rotations, b.rotations) and np.allclose(a.positions(), b.positions())
    one = ad(m.slice(5, 6))  # a single frame (streaming) gives the same as that frame of the clip
    assert np.allclose(one.positions()[0], a.positions()[5], atol=1e-9)
    with pytest.raises(ProfileError):
        ad(Motion(bandai_sk, rot.identity((1, bandai_sk.n_joints)), np.zeros((1, 3)), 30.0))


def test_profile_tpose_and_forearm_twist_are_validated(tmp_path):
    base = "name: x\njoints: [a, b]\nroles: {pelvis: a, head: b}\n"
    ok = tmp_path / "ok.yaml"
    ok.write_text(base + "tpose: {b: [0.7071068, 0, 0.7071068, 0]}\nforearm_twist: hand\n")
    prof = load_profile(ok)
    assert prof.forearm_twist == "hand" and np.allclose(prof.tpose["b"], [0.7071068, 0, 0.7071068, 0], atol=1e-6)
    for bad in ("tpose: {b: [1, 0, 0]}\n", "tpose: {b: [2, 0, 0, 0]}\n", "tpose: {c: [1, 0, 0, 0]}\n",
                "forearm_twist: wrist\n"):
        p = tmp_path / "bad.yaml"
        p.write_text(base + bad)
        with pytest.raises(ConfigError):
            load_profile(p)
