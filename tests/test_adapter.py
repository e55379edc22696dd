"""Human-skeleton adapter: mocopi <-> bandai by roles and bone directions."""

from __future__ import annotations

import numpy as np
import pytest

from retargetkit.humans.adapter import adapt_motion, bone_direction_errors_deg, mapped_bones
from retargetkit.formats.bvh import read_bvh
from retargetkit.errors import ProfileError
from retargetkit.humans.profiles import with_profile


def load(path):
    m = read_bvh(path)
    return m.with_skeleton(with_profile(m.skeleton))


@pytest.fixture(scope="module")
def clips(shared_dir):
    human = shared_dir / "data" / "human"
    return load(human / "mocopi" / "chair.bvh"), load(human / "bandai2" / "dataset-2_raise-up-both-hands_active_001.bvh")


def test_mocopi_to_bandai_and_back_keeps_bone_directions(clips):
    mocopi, bandai = clips
    pairs = mapped_bones(mocopi.skeleton, bandai.skeleton)
    assert len(pairs) >= 18 and ("left_upper_arm", "left_forearm") in pairs
    there = adapt_motion(mocopi, bandai.skeleton)
    back = adapt_motion(there, mocopi.skeleton)
    assert there.skeleton.names == bandai.skeleton.names and there.n_frames == mocopi.n_frames
    err = bone_direction_errors_deg(mocopi, back, pairs)
    assert err.max() < 2.0, dict(zip(pairs, err.max(axis=0).round(2)))


def test_limb_bones_match_exactly_one_way(clips):
    mocopi, bandai = clips
    there = adapt_motion(mocopi, bandai.skeleton)
    limbs = [p for p in mapped_bones(mocopi.skeleton, bandai.skeleton) if p[0] not in ("chest", "pelvis")]
    err = bone_direction_errors_deg(mocopi, there, limbs)
    assert err.max() < 0.5  # arms, legs, neck and spine follow the source exactly


def test_bandai_round_trip_and_pelvis_scaling(clips):
    mocopi, bandai = clips
    there = adapt_motion(bandai, mocopi.skeleton)
    back = adapt_motion(there, bandai.skeleton)
    pairs = mapped_bones(mocopi.skeleton, bandai.skeleton)
    assert bone_direction_errors_deg(bandai, back, pairs).max() < 2.0
    hips = bandai.positions()[:, bandai.skeleton.role_index("pelvis")]
    hips_back = back.positions()[:, bandai.skeleton.role_index("pelvis")]
    assert np.abs(hips - hips_back).max() < 0.1  # cm


def test_needs_roles(clips):
    mocopi, bandai = clips
    bare = mocopi.skeleton.with_roles({}, {})
    with pytest.raises(ProfileError):
        adapt_motion(mocopi.with_skeleton(bare), bandai.skeleton)


def test_a_source_with_other_world_axes_is_adapted_as_the_same_motion(clips):
    """The same motion written Z-up (forward -Y) adapts to what it adapts to Y-up: the change of axes
    is applied (without it a Z-up rig came out lying on its back: the gan on video2bvh's dance, 60 cm off)."""
    from dataclasses import replace

    from retargetkit.kinematics import rotations as rot
    from retargetkit.kinematics.motion import Motion

    mocopi, bandai = clips
    mocopi = mocopi.slice(0, 200)
    R = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # Y-up, Z-forward files -> Z-up, -Y-forward
    qR = rot.from_matrix(R)
    sk = replace(mocopi.skeleton, offsets=mocopi.skeleton.offsets @ R.T, up="Z", forward="-Y")
    conj = lambda q: rot.multiply(rot.multiply(np.broadcast_to(qR, q.shape), q), np.broadcast_to(rot.conjugate(qR), q.shape))
    jt = mocopi.joint_translations
    z_up = Motion(sk, conj(mocopi.rotations), mocopi.root_translation @ R.T, mocopi.fps,
                  joint_translations=None if jt is None else jt @ R.T)
    assert np.abs(z_up.positions() - mocopi.positions() @ R.T).max() < 1e-6  # the same motion, other axes
    a, b = adapt_motion(mocopi, bandai.skeleton), adapt_motion(z_up, bandai.skeleton)
    assert np.abs(a.positions() - b.positions()).max() < 1e-4  # cm
