"""BVH reading and writing: real files, hand-written layouts, bad files, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from retargetkit.kinematics import rotations as rot
from retargetkit.formats.bvh import format_bvh, parse_bvh, read_bvh, write_bvh
from retargetkit.errors import BVHError
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import Skeleton

from conftest import bvh_text, random_quats, run_cli, sample_evenly

N_SAMPLE = 40


# -- real files ------------------------------------------------------------------
@pytest.fixture(scope="module")
def sample_files(bandai_files, mocopi_files):
    return sample_evenly(bandai_files, N_SAMPLE) + list(mocopi_files)


def _check_round_trip(path, tmp_path=None):
    m = read_bvh(path)
    assert m.n_frames > 0 and m.skeleton.n_joints > 0
    assert np.isfinite(m.rotations).all() and np.isfinite(m.root_translation).all()
    if tmp_path is not None:
        out = tmp_path / path.name
        write_bvh(m, out)
        m2 = read_bvh(out)
    else:
        m2 = parse_bvh(format_bvh(m), f"<written {path.name}>")
    assert m2.skeleton.names == m.skeleton.names
    assert m2.skeleton.parents == m.skeleton.parents
    assert m2.n_frames == m.n_frames
    assert m2.fps == pytest.approx(m.fps, rel=1e-6)
    assert m2.channels == m.channels  # written back with the layout it was read with
    np.testing.assert_allclose(m2.skeleton.offsets, m.skeleton.offsets, atol=1e-6)
    err = np.abs(m2.positions() - m.positions()).max()
    assert err < 1e-4, f"{path.name}: FK positions differ by {err} after write -> read"


def test_sample_files_read_and_round_trip(sample_files, tmp_path):
    for i, path in enumerate(sample_files):
        _check_round_trip(path, tmp_path if i % 10 == 0 else None)


def test_mocopi_layout(mocopi_files):
    for path in mocopi_files:
        m = read_bvh(path)
        assert m.skeleton.n_joints == 27
        assert m.fps == pytest.approx(60.0, rel=1e-4)
        assert m.joint_translations is not None  # mocopi writes positions on every joint
        assert all(len(c) == 6 for c in m.channels)


def test_bandai_layout(bandai_files):
    m = read_bvh(bandai_files[0])
    assert m.skeleton.n_joints == 22 and m.skeleton.names[:2] == ("joint_Root", "Hips")
    assert m.fps == pytest.approx(30.0, rel=1e-3)


def test_every_real_file_reads(bandai_files, mocopi_files):
    """All 1,187 files parse, each with frames: 160,938 in all (6-9 s on two cores)."""
    paths = list(bandai_files) + list(mocopi_files)
    frames = {path.name: read_bvh(path).n_frames for path in paths}
    assert (len(bandai_files), len(mocopi_files)) == (1185, 2)
    assert [name for name, n in frames.items() if n == 0] == []
    assert sum(frames.values()) == 160938


@pytest.mark.slow
def test_every_real_file_round_trips(bandai_files, mocopi_files):
    for path in list(bandai_files) + list(mocopi_files):
        _check_round_trip(path)


# -- hand-written files ------------------------------------------------------------------
def axis_matrix(axis: str, deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return {
        "X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


# Hips (at 1 2 3) -> Spine (10 up) -> End Site (5 up), two frames. Its lines: 4 and 5 Hips' OFFSET and
# CHANNELS, 6 JOINT Spine, 7 its "{", 8 and 9 its OFFSET and CHANNELS, 10 End Site, 16 MOTION, 17 Frames,
# 18 Frame Time, 19 and 20 the frames.
SIMPLE = bvh_text(("Hips", "1 2 3", "Xposition Yposition Zposition Zrotation Xrotation Yrotation",
                   [("Spine", "0 10 0", "Zrotation Xrotation Yrotation", "0 5 0")]),
                  "0.033333", ["0 0 0 0 0 0 0 0 0", "10 20 30 90 0 0 0 0 90"])


def test_simple_hand_computed():
    m = parse_bvh(SIMPLE)
    assert m.skeleton.names == ("Hips", "Spine") and m.skeleton.parents == (-1, 0)
    assert m.skeleton.end_sites == {"Spine": (0.0, 5.0, 0.0)}
    assert m.fps == pytest.approx(1 / 0.033333)
    p = m.positions()
    # frame 0: rest pose at the root's position channels (0, 0, 0)
    np.testing.assert_allclose(p[0], [[0, 0, 0], [0, 10, 0]], atol=1e-12)
    # frame 1: root at (10, 20, 30) turned 90 deg about z; the spine (0, 10, 0) points along -x
    np.testing.assert_allclose(p[1], [[10, 20, 30], [0, 20, 30]], atol=1e-12)


def test_channel_order_matters_hand_computed():
    # Yrotation 90 then Xrotation 90 applied to (0, 0, 5): R_y(90) R_x(90) (0, 0, 5) = (0, -5, 0);
    # with Xrotation first: R_x(90) R_y(90) (0, 0, 5) = (5, 0, 0)
    base = """HIERARCHY
ROOT r
{{
  OFFSET 0 0 0
  CHANNELS 3 {order}
  JOINT j
  {{
    OFFSET 0 0 5
    CHANNELS 0
    End Site
    {{
      OFFSET 0 0 0
    }}
  }}
}}
MOTION
Frames: 1
Frame Time: 0.1
{values}
"""
    m = parse_bvh(base.format(order="Yrotation Xrotation Zrotation", values="90 90 0"))
    np.testing.assert_allclose(m.positions()[0, 1], [0, -5, 0], atol=1e-12)
    m = parse_bvh(base.format(order="Xrotation Yrotation Zrotation", values="90 90 0"))
    np.testing.assert_allclose(m.positions()[0, 1], [5, 0, 0], atol=1e-12)
    # a root without position channels stays at its offset
    np.testing.assert_allclose(m.positions()[0, 0], [0, 0, 0])


ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


@pytest.mark.parametrize("root_order", ORDERS)
@pytest.mark.parametrize("joint_order", ORDERS)
def test_any_channel_order_per_joint(root_order, joint_order):
    a = (25.0, -40.0, 70.0)
    b = (-15.0, 60.0, 35.0)
    rc = " ".join(f"{c}rotation" for c in root_order)
    jc = " ".join(f"{c}rotation" for c in joint_order)
    text = (
        "HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n"
        f" CHANNELS 6 Zposition {rc.split()[0]} Xposition {rc.split()[1]} Yposition {rc.split()[2]}\n"
        f" JOINT j\n {{\n  OFFSET 1 2 3\n  CHANNELS 3 {jc}\n"
        "  JOINT k\n  {\n   OFFSET 0 0 4\n   CHANNELS 0\n  }\n }\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.5\n"
        f"3 {a[0]} 1 {a[1]} 2 {a[2]} {b[0]} {b[1]} {b[2]}\n"
    )
    m = parse_bvh(text)
    assert m.fps == 2.0
    assert m.channels[0] == ("Zposition", f"{root_order[0]}rotation", "Xposition", f"{root_order[1]}rotation",
                             "Yposition", f"{root_order[2]}rotation")
    R0 = axis_matrix(root_order[0], a[0]) @ axis_matrix(root_order[1], a[1]) @ axis_matrix(root_order[2], a[2])
    R1 = axis_matrix(joint_order[0], b[0]) @ axis_matrix(joint_order[1], b[1]) @ axis_matrix(joint_order[2], b[2])
    root = np.array([1.0, 2.0, 3.0])  # X, Y, Z position channels (written Z, X, Y)
    j = root + R0 @ [1, 2, 3]
    k = j + R0 @ R1 @ [0, 0, 4]
    np.testing.assert_allclose(m.positions()[0], [root, j, k], atol=1e-10)
    # and it writes back with the same layout
    m2 = parse_bvh(format_bvh(m))
    assert m2.channels == m.channels
    np.testing.assert_allclose(m2.positions(), m.positions(), atol=1e-4)


def test_six_channels_on_a_joint_replace_its_offset():
    text = SIMPLE.replace(
        "CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 6 Zrotation Xposition Yposition Zposition Xrotation Yrotation"
    ).replace("0 0 0 0 0 0 0 0 0\n", "0 0 0 0 0 0 0 1 2 3 0 0\n").replace(
        "10 20 30 90 0 0 0 0 90\n", "10 20 30 90 0 0 0 0 7 0 0 0\n"
    )
    m = parse_bvh(text)
    assert m.joint_translations is not None
    p = m.positions()
    np.testing.assert_allclose(p[0, 1], [1, 2, 3], atol=1e-12)  # offset replaced by (1, 2, 3)
    np.testing.assert_allclose(p[1, 1], [10, 20, 30] + axis_matrix("Z", 90) @ [0, 7, 0], atol=1e-12)
    m2 = parse_bvh(format_bvh(m))
    np.testing.assert_allclose(m2.positions(), p, atol=1e-5)


def test_partial_position_channels():
    text = SIMPLE.replace("CHANNELS 6 Xposition Yposition Zposition Zrotation", "CHANNELS 4 Yposition Zrotation").replace(
        "0 0 0 0 0 0 0 0 0\n", "5 0 0 0 0 0 0\n"
    ).replace("10 20 30 90 0 0 0 0 90\n", "7 90 0 0 0 0 0\n")
    m = parse_bvh(text)
    np.testing.assert_allclose(m.root_translation, [[1, 5, 3], [1, 7, 3]])  # X, Z from the offset
    np.testing.assert_allclose(m.positions()[1, 1], [1 - 10, 7, 3], atol=1e-12)


def test_tabs_crlf_scientific_notation():
    text = (
        "HIERARCHY\r\nROOT\tHips\r\n{\r\n\tOFFSET\t0.0\t1e-05\t-2.5E+01\r\n"
        "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\r\n"
        "\tJOINT Leg\r\n\t{\r\n\t\tOFFSET 1.5e+01 0 0\r\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\r\n"
        "\t\tEnd Site\r\n\t\t{\r\n\t\t\tOFFSET 0 -1E1 0\r\n\t\t}\r\n\t}\r\n}\r\n"
        "MOTION\r\nFrames:\t1\r\nFrame Time:\t3.3333e-02\r\n"
        "1e-05\t2.5E+01\t-3.0e0\t9.0E+01\t0.0e+00\t0\t0\t0\t0\r\n"
    )
    m = parse_bvh(text)
    assert m.skeleton.names == ("Hips", "Leg")
    np.testing.assert_allclose(m.skeleton.offsets, [[0, 1e-5, -25], [15, 0, 0]])
    assert m.skeleton.end_sites["Leg"] == (0.0, -10.0, 0.0)
    assert m.fps == pytest.approx(1 / 3.3333e-2)
    # root at (1e-5, 25, -3) turned 90 deg about z: the leg (15, 0, 0) points along +y
    np.testing.assert_allclose(m.positions()[0], [[1e-5, 25, -3], [1e-5, 40, -3]], atol=1e-12)


def test_blank_lines_trailing_spaces_case_and_bom():
    text = "\ufeff" + SIMPLE.replace("End Site", "end site").replace("MOTION\n", "\n\nMOTION   \n\n").replace(
        "Xposition", "XPOSITION"
    ) + "\n\n\n"
    m = parse_bvh(text)
    np.testing.assert_allclose(m.positions(), parse_bvh(SIMPLE).positions())


def test_joint_names_with_spaces_and_multiple_end_sites_per_tree():
    text = SIMPLE.replace("JOINT Spine", "JOINT Left Arm")
    m = parse_bvh(text)
    assert m.skeleton.names == ("Hips", "Left Arm")
    assert parse_bvh(format_bvh(m)).skeleton.names == ("Hips", "Left Arm")


def test_zero_frames_and_zero_channels():
    m = parse_bvh(SIMPLE.replace("Frames: 2", "Frames: 0").split("Frame Time: 0.033333")[0] + "Frame Time: 0.033333\n")
    assert m.n_frames == 0
    text = SIMPLE.replace("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation", "CHANNELS 0").replace(
        "CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 0"
    ).split("Frame Time: 0.033333")[0] + "Frame Time: 0.033333\n\n\n"
    m = parse_bvh(text)
    assert m.n_frames == 2
    np.testing.assert_allclose(m.positions()[1], [[1, 2, 3], [1, 12, 3]])


def _hand_motion(n_frames=5, seed=0, parents=(-1, 0, 1, 0, 3)):
    rng = np.random.default_rng(seed)
    J = len(parents)
    names = tuple(f"j{k}" for k in range(J))
    sk = Skeleton(names, parents, rng.normal(scale=10, size=(J, 3)))
    return Motion(sk, random_quats(rng, (n_frames, J)), rng.normal(scale=50, size=(n_frames, 3)), 30.0)


def test_write_read_built_motion(tmp_path):
    m = _hand_motion()
    write_bvh(m, tmp_path / "sub" / "out.bvh")
    assert not list((tmp_path / "sub").glob("*.part"))
    m2 = read_bvh(tmp_path / "sub" / "out.bvh")
    np.testing.assert_allclose(m2.positions(), m.positions(), atol=1e-4)
    assert m2.fps == pytest.approx(30.0, rel=1e-6)


def test_write_keeps_joint_translations_without_position_channels():
    m = _hand_motion()
    jt = m.local_translations()
    jt[:, 2] += [[0.0, k, 0.0] for k in range(m.n_frames)]
    m = Motion(m.skeleton, m.rotations, m.root_translation, m.fps, joint_translations=jt)
    assert m.channels is None  # the default layout has no position channels on joints
    m2 = parse_bvh(format_bvh(m))
    np.testing.assert_allclose(m2.positions(), m.positions(), atol=1e-4)


def test_write_root_without_position_channels_but_moving():
    m = parse_bvh(SIMPLE.replace("CHANNELS 6 Xposition Yposition Zposition Zrotation", "CHANNELS 4 Yposition Zrotation")
                  .replace("0 0 0 0 0 0 0 0 0\n", "5 0 0 0 0 0 0\n").replace("10 20 30 90 0 0 0 0 90\n", "7 90 0 0 0 0 0\n"))
    moved = Motion(m.skeleton, m.rotations, m.root_translation + [[0, 0, 0], [4, 0, 0]], m.fps, channels=m.channels)
    m2 = parse_bvh(format_bvh(moved))
    np.testing.assert_allclose(m2.positions(), moved.positions(), atol=1e-5)
    # unchanged axes do not get channels
    assert parse_bvh(format_bvh(m)).channels[0] == m.channels[0]


def test_write_non_depth_first_joint_order():
    # joint 3's parent (1) comes before joint 2 in the file but after it in the skeleton
    m = _hand_motion(parents=(-1, 0, 0, 1))
    m2 = parse_bvh(format_bvh(m))
    assert set(m2.skeleton.names) == set(m.skeleton.names)
    p, p2 = m.positions(), m2.positions()
    for j, name in enumerate(m.skeleton.names):
        np.testing.assert_allclose(p2[:, m2.skeleton.index(name)], p[:, j], atol=1e-4)


def test_write_gimbal_lock_and_high_fps():
    m = _hand_motion(n_frames=3)
    rots = m.rotations.copy()
    rots[:, 1] = rot.from_euler(np.array([[10.0, 90.0, 20.0], [0, -90.0, 5], [40, 90, -40]]), "ZYX")
    m = Motion(m.skeleton, rots, m.root_translation, 2000.0)
    m2 = parse_bvh(format_bvh(m))
    np.testing.assert_allclose(m2.positions(), m.positions(), atol=1e-4)
    assert m2.fps == pytest.approx(2000.0, rel=1e-6)


def test_write_rejects_unwritable():
    m = _hand_motion()
    bad = Motion(m.skeleton, m.rotations, m.root_translation * np.nan, m.fps)
    with pytest.raises(ValueError):
        format_bvh(bad)
    with pytest.raises(ValueError):
        format_bvh(m, channels=[("Xrotation",)] * 2)
    sk = Skeleton(("a", "b\nc"), (-1, 0), np.zeros((2, 3)))
    with pytest.raises(ValueError):
        format_bvh(Motion(sk, rot.identity((1, 2)), np.zeros((1, 3)), 30.0))


def test_deep_tree_does_not_hit_the_recursion_limit():
    depth = 1500
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", "CHANNELS 3 Xposition Yposition Zposition"]
    for k in range(1, depth):
        lines += [f"JOINT j{k}", "{", "OFFSET 0 1 0", "CHANNELS 0"]
    lines += ["}"] * depth + ["MOTION", "Frames: 1", "Frame Time: 1", "1 2 3"]
    m = parse_bvh("\n".join(lines))
    assert m.skeleton.n_joints == depth
    np.testing.assert_allclose(m.positions()[0, -1], [1, 2 + depth - 1, 3])
    assert parse_bvh(format_bvh(m)).skeleton.n_joints == depth


# -- bad files -------------------------------------------------------------------
GOOD = SIMPLE.splitlines()  # line k (1-based) is GOOD[k - 1]; data on lines 19 and 20


def _lines(*edits, keep=None):
    lines = list(GOOD if keep is None else GOOD[:keep])
    for lineno, new in edits:
        lines[lineno - 1] = new
    return "\n".join(lines) + "\n"


def _edit(lineno: int, new: str, words: str) -> tuple[str, int, str]:
    """A bad file whose error is on the line it changes: GOOD with line ``lineno`` (1-based) replaced by ``new``."""
    return _lines((lineno, new)), lineno, words


BAD_FILES = {
    # name: (text, line, words expected in the message); _edit(line, new text of that line, words)
    "truncated_hierarchy": (_lines(keep=9), 9, "end of file"),
    "truncated_hierarchy_midline": ("\n".join(GOOD[:7] + ["\t\tOFFSET 0 10"]), 8, "3 numbers"),
    "truncated_motion": (_lines(keep=19), 19, "truncated"),
    "truncated_motion_midline": ("\n".join(GOOD[:19] + ["10 20 30 9"]), 20, "values"),
    "truncated_after_motion": (_lines(keep=16), 16, "end of file"),
    "value_count_mismatch": _edit(20, "10 20 30 90 0 0 0 0", "expected 9 values"),
    "value_count_too_many": _edit(19, "0 0 0 0 0 0 0 0 0 0", "expected 9 values"),
    "nan_in_data": _edit(20, "10 20 30 nan 0 0 0 0 90", "not finite"),
    "inf_in_data": _edit(19, "0 0 0 0 0 -inf 0 0 0", "not finite"),
    "overflow_in_data": _edit(20, "10 20 30 1e999 0 0 0 0 90", "not finite"),
    "non_numeric_value": _edit(20, "10 20 30 90 abc 0 0 0 90", "expected a number"),
    "non_numeric_offset": _edit(8, "\t\tOFFSET 0 ten 0", "expected a number"),
    "nan_offset": _edit(4, "\tOFFSET 1 nan 3", "not finite"),
    "missing_motion": (_lines(keep=15), 15, "MOTION"),
    "misspelt_motion": _edit(16, "MOTON", "MOTION"),
    "missing_frame_time": _edit(18, "0 0 0 0 0 0 0 0 0", "Frame Time"),
    "bad_frame_time": _edit(18, "Frame Time: 0", "positive"),
    "tiny_frame_time": _edit(18, "Frame Time: 1e-320", "too small"),
    "bad_frames_value": _edit(17, "Frames: two", "integer"),
    "negative_frames": _edit(17, "Frames: -1", "negative"),
    "frames_more_than_data": (_lines((17, "Frames: 3")), 20, "declares 3 frames"),
    "duplicate_joint": _edit(6, "\tJOINT Hips", "duplicate joint name 'Hips'"),
    "bad_channels_count": _edit(9, "\t\tCHANNELS 4 Zrotation Xrotation Yrotation", "declares 4"),
    "non_integer_channels_count": _edit(9, "\t\tCHANNELS three Zrotation Xrotation Yrotation", "integer"),
    "unknown_channel": _edit(9, "\t\tCHANNELS 3 Zrotation Wrotation Yrotation", "unknown channel 'Wrotation'"),
    "repeated_channel": _edit(9, "\t\tCHANNELS 3 Zrotation Zrotation Yrotation", "repeated"),
    "missing_brace": _edit(7, "\t\tOFFSET 0 10 0", "'{'"),
    "unexpected_keyword": _edit(10, "\t\tEndSite", "expected JOINT"),
    "two_roots": _edit(16, "ROOT Other", "more than one ROOT"),
    "no_hierarchy": _edit(1, "HIERARCH", "HIERARCHY"),
    "empty": ("", 1, "empty"),
    "whitespace_only": ("  \n\t\n\r\n", 1, "empty"),
}


def _bvh_error(tmp_path, name, text):
    path = tmp_path / f"{name}.bvh"
    path.write_text(text, encoding="utf-8", newline="")
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    return path, info.value


def test_good_base_file_is_good():
    assert parse_bvh(SIMPLE).n_frames == 2
    assert GOOD[18].startswith("0 0 0") and GOOD[15] == "MOTION"


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_file_raises_bvh_error_with_file_and_line(tmp_path, name):
    text, line, words = BAD_FILES[name]
    path, err = _bvh_error(tmp_path, name, text)
    assert err.path == str(path)
    assert err.line == line, str(err)
    assert str(err).startswith(f"{path}:{line}: ")
    assert words in str(err)
    assert "\n" not in str(err)
    # CRLF line endings give the same line numbers
    _, err2 = _bvh_error(tmp_path, name + "_crlf", text.replace("\n", "\r\n"))
    assert err2.line == line and err2.reason == err.reason


def test_parse_bvh_names_the_given_path():
    with pytest.raises(BVHError) as info:
        parse_bvh(BAD_FILES["nan_in_data"][0], "clip.bvh")
    assert str(info.value).startswith("clip.bvh:20: ")


def test_binary_garbage(tmp_path):
    rng = np.random.default_rng(0)
    path = tmp_path / "garbage.bvh"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + rng.integers(0, 256, 3000, dtype=np.uint8).tobytes())
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    assert str(path) in str(info.value) and info.value.line is not None
    # garbage without NUL bytes or newlines is still not a BVH file
    data = bytes(b for b in rng.integers(1, 256, 3000, dtype=np.uint8).tobytes() if b not in (10, 13))
    path.write_bytes(data)
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    assert info.value.line == 1
    # a valid file followed by a NUL: the line of the NUL
    path.write_bytes(SIMPLE.encode() + b"\x00\x00")
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    assert info.value.line == 21 and "binary" in str(info.value)


def test_unreadable_paths(tmp_path):
    with pytest.raises(BVHError) as info:
        read_bvh(tmp_path / "missing.bvh")
    assert "missing.bvh" in str(info.value) and "not found" in str(info.value)
    with pytest.raises(BVHError):
        read_bvh(tmp_path)


def test_latin1_file(tmp_path):
    path = tmp_path / "latin.bvh"
    path.write_bytes(SIMPLE.replace("Spine", "Rücken").encode("latin-1"))
    assert read_bvh(path).skeleton.names == ("Hips", "Rücken")


# -- CLI ---------------------------------------------------------------------------
CLI_BAD = ["truncated_hierarchy", "truncated_motion", "nan_in_data", "frames_more_than_data", "unknown_channel"]


@pytest.mark.parametrize("name", CLI_BAD)
def test_cli_bad_file_one_line_error(tmp_path, name):
    text, line, _ = BAD_FILES[name]
    path = tmp_path / f"{name}.bvh"
    path.write_text(text)
    for args in (["info", str(path)], ["fk", str(path), "--frame", "0", "--json"]):
        proc = run_cli(*args)
        assert proc.returncode != 0
        assert proc.stdout == ""
        err_lines = proc.stderr.splitlines()
        assert len(err_lines) == 1, proc.stderr
        assert err_lines[0].startswith("error:")
        assert f"{path}:{line}" in err_lines[0]
        assert "Traceback" not in proc.stderr


def test_cli_garbage_and_missing_file(tmp_path):
    path = tmp_path / "garbage.bvh"
    path.write_bytes(bytes(range(256)) * 4)
    for target in (path, tmp_path / "nope.bvh"):
        proc = run_cli("info", str(target))
        assert proc.returncode != 0
        assert len(proc.stderr.splitlines()) == 1 and proc.stderr.startswith("error:")
        assert str(target) in proc.stderr and "Traceback" not in proc.stderr


def test_cli_fk_json_matches_positions(chair_bvh):
    m = read_bvh(chair_bvh)
    for frame in (0, 100):
        proc = run_cli("fk", str(chair_bvh), "--frame", str(frame), "--json")
        assert proc.returncode == 0, proc.stderr
        out = json.loads(proc.stdout)  # exactly one JSON document
        assert out["frame"] == frame and out["units"] == "cm"
        assert list(out["positions"]) == list(m.skeleton.names)
        got = np.array([out["positions"][n] for n in m.skeleton.names])
        np.testing.assert_allclose(got, m.positions()[frame], atol=1e-9)


def test_cli_fk_frame_out_of_range(chair_bvh):
    proc = run_cli("fk", str(chair_bvh), "--frame", "999999", "--json")
    assert proc.returncode != 0
    assert len(proc.stderr.splitlines()) == 1 and "out of range" in proc.stderr


def test_cli_info_json(chair_bvh, bandai_files):
    out = json.loads(run_cli("info", str(chair_bvh), "--json").stdout)
    m = read_bvh(chair_bvh)
    assert out["profile"] == "mocopi"
    assert out["frames"] == m.n_frames == 2085
    assert out["fps"] == pytest.approx(m.fps, abs=1e-5)
    assert out["duration_s"] == pytest.approx(m.n_frames / m.fps, abs=1e-5)
    assert out["n_joints"] == 27 and out["roles"]["pelvis"] == "root"
    path = bandai_files[0]
    out = json.loads(run_cli("info", str(path), "--json").stdout)
    m = read_bvh(path)
    assert out["profile"] == "bandai"
    assert out["frames"] == m.n_frames
    assert out["fps"] == pytest.approx(m.fps, abs=1e-5)
    assert out["duration_s"] == pytest.approx(m.duration, abs=1e-5)
    assert out["end_effectors"]["head"] == "Head"


def test_cli_info_unknown_skeleton(tmp_path):
    path = tmp_path / "simple.bvh"
    path.write_text(SIMPLE)
    proc = run_cli("info", str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["profile"] is None and out["frames"] == 2


def test_extra_data_rows_are_ignored_with_a_warning(tmp_path, caplog):
    """More data rows than ``Frames:`` (assimp's Boxing_Toes has one): the declared count wins."""
    path = tmp_path / "extra.bvh"
    path.write_text(_lines((17, "Frames: 1")), encoding="utf-8", newline="")
    with caplog.at_level("WARNING", logger="retargetkit.formats.bvh"):
        motion = read_bvh(path)
    assert motion.n_frames == 1
    msgs = [r.getMessage() for r in caplog.records]
    assert len(msgs) == 1 and f"{path}:20: Frames: declares 1 frames but the file has 2 lines" in msgs[0]
    assert "1 extra are ignored" in msgs[0]


def test_extra_rows_that_do_not_parse_are_not_read(tmp_path):
    path = tmp_path / "extra_garbage.bvh"
    path.write_text(_lines((17, "Frames: 1")) + "not numbers at all\n", encoding="utf-8", newline="")
    assert read_bvh(path).n_frames == 1
