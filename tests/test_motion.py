"""Motion editing: slicing, resampling, windows, padding."""

from __future__ import annotations

import numpy as np
import pytest

from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import Skeleton

Z = np.array([0.0, 0.0, 1.0])


def make_motion(n_frames: int = 61, fps: float = 60.0, joint_translations: bool = False) -> Motion:
    """A smooth 4-joint motion: joint rotations and root translation are functions of time."""
    sk = Skeleton(("root", "a", "b", "c"), (-1, 0, 1, 1),
                  np.array([[0.0, 90.0, 0.0], [0.0, 10.0, 0.0], [20.0, 0.0, 0.0], [-15.0, 0.0, 5.0]]))
    t = np.arange(n_frames) / fps
    angles = np.stack([np.stack([30 * np.sin(2 * t + k), 20 * np.cos(3 * t - k), 10 * t * (k + 1)], -1)
                       for k in range(4)], axis=1)  # (T, J, 3) degrees
    rotations = rot.from_euler(angles, "ZXY")
    # random sign flips must not matter to resampling
    rotations[::3, 1] *= -1
    root = np.stack([100 * t, 90 + 5 * np.sin(4 * t), -30 * t], -1)
    jt = None
    if joint_translations:
        jt = np.broadcast_to(sk.offsets, (n_frames, 4, 3)).copy()
        jt[:, 2, 0] += 3 * np.sin(5 * t)
    return Motion(sk, rotations, root, fps, joint_translations=jt, channels=(("Xposition",),) * 4)


def test_basic_properties():
    m = make_motion(61, 60.0)
    assert m.n_frames == len(m) == 61
    assert m.duration == pytest.approx(61 / 60)
    np.testing.assert_allclose(m.times, np.arange(61) / 60)
    assert m.positions().shape == (61, 4, 3)
    np.testing.assert_allclose(m.positions()[:, 0], m.root_translation)


def test_validation():
    m = make_motion(5)
    with pytest.raises(ValueError):
        Motion(m.skeleton, m.rotations[:, :3], m.root_translation, 30.0)
    with pytest.raises(ValueError):
        Motion(m.skeleton, m.rotations, m.root_translation[:4], 30.0)
    for fps in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            Motion(m.skeleton, m.rotations, m.root_translation, fps)
    with pytest.raises(ValueError):
        Motion(m.skeleton, m.rotations, m.root_translation, 30.0, joint_translations=np.zeros((5, 3, 3)))


@pytest.mark.parametrize("jt", [False, True])
def test_slice(jt):
    m = make_motion(61, 60.0, joint_translations=jt)
    s = m.slice(10, 20)
    assert s.n_frames == 10 and s.fps == 60.0
    np.testing.assert_array_equal(s.rotations, m.rotations[10:20])
    np.testing.assert_array_equal(s.root_translation, m.root_translation[10:20])
    np.testing.assert_allclose(s.positions(), m.positions()[10:20])
    if jt:
        np.testing.assert_array_equal(s.joint_translations, m.joint_translations[10:20])
    s2 = m.slice(0, None, 2)
    assert s2.n_frames == 31 and s2.fps == 30.0
    np.testing.assert_allclose(s2.positions(), m.positions()[::2])
    assert s.channels == m.channels and s.skeleton is m.skeleton
    assert m.slice(100).n_frames == 0


def test_slice_rejects_bad_step():
    m = make_motion(10)
    for step in (0, -1, 1.5):
        with pytest.raises(ValueError):
            m.slice(0, None, step)


def test_getitem():
    m = make_motion(61, 60.0)
    np.testing.assert_array_equal(m[5:15].rotations, m.rotations[5:15])
    np.testing.assert_array_equal(m[-10:].rotations, m.rotations[-10:])
    np.testing.assert_array_equal(m[:7].root_translation, m.root_translation[:7])
    s = m[1::3]
    assert s.fps == pytest.approx(20.0)
    np.testing.assert_array_equal(s.rotations, m.rotations[1::3])
    with pytest.raises(TypeError):
        m[3]
    with pytest.raises(ValueError):
        m[::0]
    with pytest.raises(ValueError):
        m[::-1]


def _same_rotations(a, b, atol):
    return np.abs(rot.to_matrix(a) - rot.to_matrix(b)).max() < atol


@pytest.mark.parametrize("jt", [False, True])
def test_resample_downsample_keeps_endpoints_and_halves_frames(jt):
    m = make_motion(61, 60.0, joint_translations=jt)
    r = m.resample(30.0)
    assert r.fps == 30.0
    assert r.n_frames == 31
    assert r.times[-1] == pytest.approx(m.times[-1])
    assert _same_rotations(r.rotations[0], m.rotations[0], 1e-12)
    assert _same_rotations(r.rotations[-1], m.rotations[-1], 1e-12)
    np.testing.assert_allclose(r.root_translation[[0, -1]], m.root_translation[[0, -1]], atol=1e-9)
    # common times (every other source frame): the same poses
    np.testing.assert_allclose(r.positions(), m.positions()[::2], atol=1e-9)
    if jt:
        np.testing.assert_allclose(r.joint_translations, m.joint_translations[::2], atol=1e-9)
    assert r.channels == m.channels


def test_resample_upsample():
    m = make_motion(31, 30.0)
    r = m.resample(60.0)
    assert r.n_frames == 61 and r.fps == 60.0
    np.testing.assert_allclose(r.positions()[::2], m.positions(), atol=1e-9)
    # in-between frames lie between their neighbours and close to the true motion
    fine = make_motion(61, 60.0)
    np.testing.assert_allclose(r.positions(), fine.positions(), atol=0.5)
    mid = r.rotations[1::2]
    a, b = m.rotations[:-1], m.rotations[1:]
    np.testing.assert_allclose(rot.angle_between(a, mid), rot.angle_between(mid, b), atol=1e-9)


def test_resample_non_integer_ratio():
    m = make_motion(121, 60.0)
    r = m.resample(25.0)
    assert r.n_frames == 51  # 2 s at 25 fps, endpoints included
    fine_at_25 = make_motion(121, 60.0)  # compare with the analytic motion at the new times
    t = r.times
    k = np.round(t * 60).astype(int)
    exact = np.isclose(t * 60, k)
    np.testing.assert_allclose(r.positions()[exact], fine_at_25.positions()[k[exact]], atol=1e-9)
    assert np.isfinite(r.positions()).all()


def test_resample_identity_and_short():
    m = make_motion(10, 60.0)
    assert m.resample(60.0).n_frames == 10
    one = m.slice(0, 1)
    assert one.resample(30.0).n_frames == 1 and one.resample(30.0).fps == 30.0
    with pytest.raises(ValueError):
        m.resample(0)
    with pytest.raises(ValueError):
        m.resample(float("nan"))


def test_windows_counts():
    m = make_motion(100, 60.0)
    wins = list(m.windows(30))
    assert [w.n_frames for w in wins] == [30, 30, 30]
    np.testing.assert_array_equal(wins[1].rotations, m.rotations[30:60])
    wins = list(m.windows(30, stride=10))
    assert len(wins) == (100 - 30) // 10 + 1 == 8
    np.testing.assert_array_equal(wins[-1].rotations, m.rotations[70:100])
    assert len(list(m.windows(100))) == 1
    assert len(list(m.windows(1, stride=1))) == 100


def test_windows_short_clip_and_pad():
    m = make_motion(12, 60.0, joint_translations=True)
    assert list(m.windows(30)) == []
    (w,) = list(m.windows(30, pad=True))
    assert w.n_frames == 30
    np.testing.assert_array_equal(w.rotations[:12], m.rotations)
    np.testing.assert_array_equal(w.rotations[12:], np.broadcast_to(m.rotations[-1], (18, 4, 4)))
    np.testing.assert_array_equal(w.joint_translations[29], m.joint_translations[-1])
    assert list(m.slice(0, 0).windows(5, pad=True)) == []


def test_windows_rejects_bad_arguments():
    m = make_motion(20)
    for kw in ({"length": 0}, {"length": 5, "stride": 0}, {"length": 5, "stride": -2}, {"length": -1}):
        with pytest.raises(ValueError):
            list(m.windows(**kw))


def test_pad_to():
    m = make_motion(5, 60.0)
    p = m.pad_to(8)
    assert p.n_frames == 8 and p.fps == m.fps
    np.testing.assert_array_equal(p.root_translation[5:], np.broadcast_to(m.root_translation[-1], (3, 3)))
    np.testing.assert_allclose(p.positions()[:5], m.positions())
    assert m.pad_to(3) is m and m.pad_to(5) is m
    with pytest.raises(ValueError):
        m.slice(0, 0).pad_to(4)


def test_local_translations_and_with_skeleton():
    m = make_motion(4, joint_translations=True)
    lt = m.local_translations()
    np.testing.assert_array_equal(lt[:, 0], m.root_translation)
    np.testing.assert_array_equal(lt[:, 1:], m.joint_translations[:, 1:])
    sk2 = m.skeleton.with_roles({"pelvis": "root"}, {"head": "c"})
    assert m.with_skeleton(sk2).skeleton.roles == {"pelvis": "root"}
    other = Skeleton(("x",), (-1,), np.zeros((1, 3)))
    with pytest.raises(ValueError):
        m.with_skeleton(other)


def test_equality():
    a, b = make_motion(10), make_motion(10)
    assert a == b and not (a != b)
    assert a != make_motion(11) and a != a.slice(0, None, 2)
    assert a != make_motion(10, joint_translations=True)
    changed = Motion(a.skeleton, a.rotations, a.root_translation + 1, a.fps)
    assert a != changed and a != "motion"
    with pytest.raises(TypeError):
        hash(a)


def test_a_motion_from_joint_positions_puts_every_joint_there():
    rng = np.random.default_rng(3)
    sk = Skeleton(("hips", "knee", "ankle", "spine"), (-1, 0, 1, 0), np.zeros((4, 3)), units="m")
    pos = rng.normal(size=(7, 4, 3))
    m = Motion.from_positions(sk, pos, 30.0)
    assert np.allclose(m.positions(), pos, atol=1e-12)
    # rest offsets from the first frame: bone lengths, and so the chain lengths scaling reads, are the data's
    assert np.isclose(m.skeleton.chain_length(0, 2), np.linalg.norm(pos[0, 1] - pos[0, 0]) + np.linalg.norm(pos[0, 2] - pos[0, 1]))
    with pytest.raises(ValueError, match="positions must be"):
        Motion.from_positions(sk, pos[:, :3], 30.0)
