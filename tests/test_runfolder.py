"""The run folder (retargetkit.formats.runfolder): the one reader and writer of joints.csv, metrics.json,
motion.bvh, targets.csv and ee.csv; and the NPZ export reading it (retargetkit.formats.exports)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from retargetkit.errors import RetargetkitError
from retargetkit.formats import runfolder
from retargetkit.trajectory import JointCommand, JointTrajectory


def _traj(n=5):
    return JointTrajectory(("a", "b/c"), np.arange(n) / 50.0, np.linspace(-1, 1, 2 * n).reshape(n, 2))


def test_joints_csv_round_trip_offline_and_live(tmp_path):
    traj = _traj()
    runfolder.write_joints_csv(tmp_path / "joints.csv", traj)
    text = (tmp_path / "joints.csv").read_text().splitlines()
    assert text[0] == "time,a,b/c" and text[1] == "0.000000,-1.000000,-0.777778"
    back = runfolder.read_joints_csv(tmp_path / "joints.csv")
    assert back.joint_names == ("a", "b/c") and np.allclose(back.q, traj.q, atol=1e-6)
    live = runfolder.LiveJointsWriter(tmp_path / "live.csv", traj.joint_names)
    for i, (t, q) in enumerate(zip(traj.times, traj.q)):
        live.write(JointCommand(i + 7, float(t), traj.joint_names, q))
        assert len((tmp_path / "live.csv").read_text().splitlines()) == i + 2  # flushed per command
    live.close()
    assert (tmp_path / "live.csv").read_text().splitlines()[0] == "time,a,b/c,seq"
    back = runfolder.read_joints_csv(tmp_path / "live.csv")  # the seq column is not a joint
    assert back.joint_names == ("a", "b/c") and np.allclose(back.q, traj.q, atol=1e-6)


def test_positions_and_metrics_round_trip(tmp_path):
    pos = np.arange(5 * 2 * 3, dtype=float).reshape(5, 2, 3) / 10
    runfolder.write_positions_csv(tmp_path / "ee.csv", np.arange(5) / 50.0, ["head", "left_hand"], pos)
    back = runfolder.read_positions_csv(tmp_path / "ee.csv")
    assert back.names == ["head", "left_hand"] and np.allclose(back.values, pos) and back.get("x") is None
    runfolder.write_positions_csv(tmp_path / "none.csv", np.arange(5), [], None)
    assert not (tmp_path / "none.csv").exists()
    runfolder.write_metrics(tmp_path / "metrics.json", {"a": np.float32(1.5), "b": np.arange(2), 3: (1, 2)})
    assert runfolder.read_metrics(tmp_path / "metrics.json") == {"a": 1.5, "b": [0, 1], "3": [1, 2]}


@pytest.mark.parametrize("text, words", [("t,a\n0,1\n", "header starting with 'time'"),
                                         ("time,a\n0,1,2\n", "2 numbers each"), ("", "header")])
def test_a_bad_csv_is_one_line_naming_the_file(tmp_path, text, words):
    (tmp_path / "joints.csv").write_text(text)
    with pytest.raises(RetargetkitError, match=words) as info:
        runfolder.read_joints_csv(tmp_path / "joints.csv")
    assert str(tmp_path / "joints.csv") in str(info.value)
    (tmp_path / "metrics.json").write_text("{")
    with pytest.raises(RetargetkitError, match="invalid JSON"):
        runfolder.read_metrics(tmp_path / "metrics.json")


def test_write_result_writes_the_whole_folder(tmp_path):
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.robots.bundle import get_robot
    from retargetkit.sink import RetargetResult
    from retargetkit.testing import demo_motion

    robot = get_robot("torobo")
    motion = demo_motion(0.2)
    traj = JointTrajectory(robot.joint_names, motion.times, np.tile(robot.home, (motion.n_frames, 1)))
    result = RetargetResult("r", traj, motion, robot, {"x": np.int64(3)})
    runfolder.write_result(tmp_path / "r", result)
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == ["ee.csv", "joints.csv", "metrics.json", "motion.bvh"]
    assert json.loads((tmp_path / "r" / "metrics.json").read_text()) == {"x": 3}  # no targets: no targets.csv
    assert read_bvh(tmp_path / "r" / "motion.bvh").n_frames == motion.n_frames
    ee = runfolder.read_positions_csv(tmp_path / "r" / "ee.csv")
    assert ee.names == list(robot.end_effectors) and ee.values.shape == (motion.n_frames, len(ee.names), 3)
    runfolder.write_result(tmp_path / "nobvh", result, bvh=False)
    assert not (tmp_path / "nobvh" / "motion.bvh").exists()


def test_export_npz_reads_the_run_folders(tmp_path):
    from retargetkit.formats.exports import ExportContext, export_npz
    from retargetkit.pipeline import batch

    assert batch.export_npz is export_npz  # batch's name for it stays
    rows = []
    for i, n in enumerate((4, 6)):
        folder = tmp_path / f"clip{i}" / "mink"
        folder.mkdir(parents=True)
        runfolder.write_joints_csv(folder / "joints.csv", _traj(n))
        rows.append({"clip": f"clip{i}", "path": f"c{i}.bvh", "status": "ok", "metrics": {"mink": {"m": i}}})
    rows.append({"clip": "bad", "path": "bad.bvh", "status": "failed", "metrics": {}})
    (path,) = export_npz(ExportContext(tmp_path, rows))  # no robot: the npz export does not need one
    d = np.load(path)
    assert d["q"].shape == (10, 2) and d["q"].dtype == np.float32 and list(d["offsets"]) == [0, 4, 10]
    assert list(d["joint_names"]) == ["a", "b/c"] and np.allclose(d["fps"], 50.0)
    assert [m["frames"] for m in json.loads(str(d["metadata_json"]))] == [4, 6]
    assert "root_pos" not in d and "root_quat" not in d


# -- a floating base ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def floater(tmp_path_factory):
    """The small floating-base bundle of tests/floating_robot.py."""
    from floating_robot import write_floating_bundle

    from retargetkit.robots.bundle import get_robot

    return get_robot(str(write_floating_bundle(tmp_path_factory.mktemp("bundle") / "floater")))


def _rooted(n=5):
    t = _traj(n)
    quat = np.tile([np.cos(0.2), 0.0, 0.0, np.sin(0.2)], (n, 1))
    return JointTrajectory(t.joint_names, t.times, t.q, root_pos=np.arange(3 * n).reshape(n, 3) / 10, root_quat=quat)


def test_joints_csv_root_columns_round_trip(tmp_path):
    traj = _rooted()
    runfolder.write_joints_csv(tmp_path / "joints.csv", traj)
    text = (tmp_path / "joints.csv").read_text().splitlines()
    assert text[0] == "time,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz,a,b/c"
    assert text[1] == "0.000000,0.000000,0.100000,0.200000,0.980067,0.000000,0.000000,0.198669,-1.000000,-0.777778"
    back = runfolder.read_joints_csv(tmp_path / "joints.csv")
    assert back.has_root and back.joint_names == ("a", "b/c") and np.allclose(back.q, traj.q, atol=1e-6)
    assert np.allclose(back.root_pos, traj.root_pos, atol=1e-6) and np.allclose(back.root_quat, traj.root_quat, atol=1e-6)
    assert np.allclose(np.linalg.norm(back.root_quat, axis=1), 1.0, atol=1e-12)  # read back normalised
    runfolder.write_joints_csv(tmp_path / "fixed.csv", _traj())  # a fixed base: no root columns
    assert (tmp_path / "fixed.csv").read_text().splitlines()[0] == "time,a,b/c"
    assert not runfolder.read_joints_csv(tmp_path / "fixed.csv").has_root


@pytest.mark.parametrize("text, words", [
    ("time,a,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz\n0,0,0,0,0,1,0,0,0\n", "right after 'time'"),
    ("time,root_x,root_y,root_z,root_qw,root_qx,root_qy\n0,0,0,0,1,0,0\n", "right after 'time'"),
    ("time,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz,a\n0,0,0,0,1,0,0,0,1\n0.1,0,0,0,0.5,0,0,0,1\n",
     "row 3: the root quaternion has norm 0.5, expected a unit quaternion"),
])
def test_bad_root_columns_are_one_line(tmp_path, text, words):
    (tmp_path / "joints.csv").write_text(text)
    with pytest.raises(RetargetkitError, match=words) as info:
        runfolder.read_joints_csv(tmp_path / "joints.csv")
    assert str(info.value).startswith(str(tmp_path / "joints.csv")) and "\n" not in str(info.value)


def test_motion_bvh_carries_the_root(tmp_path, floater):
    """FK of the written BVH's joints matches the robot's frames (MuJoCo FK with the root) within 1 mm
    on a trajectory whose root walks, bobs and turns; ee.csv follows the root too."""
    from floating_robot import AXES_FROM_ROBOT, moving_trajectory

    from retargetkit.formats.bvh import read_bvh
    from retargetkit.sink import RetargetResult
    from retargetkit.testing import demo_motion

    traj = moving_trajectory(floater)
    runfolder.write_result(tmp_path / "r", RetargetResult("r", traj, demo_motion(0.2), floater, {}))
    motion = read_bvh(tmp_path / "r" / "motion.bvh")
    sk = floater.intermediate.skeleton
    assert motion.n_frames == traj.n_frames and sorted(motion.skeleton.names) == sorted(sk.names)
    bvh = motion.positions() / 100.0  # cm -> m, BVH axes (the file lists the joints depth-first)
    roles = ["head", "left_hand", "right_hand", "left_foot", "right_foot"]
    frames = floater.kinematics.trajectory(traj.q, [floater.end_effectors[r] for r in roles], traj.root_pos,
                                           traj.root_quat)
    want = frames @ AXES_FROM_ROBOT.T  # robot world -> BVH axes (the root offset is the base at q = 0)
    got = np.stack([bvh[:, motion.skeleton.index(sk.end_effectors[r])] for r in roles], axis=1)
    assert np.max(np.linalg.norm(got - want, axis=-1)) < 1e-3
    moved = np.linalg.norm(frames[-1, 0] - frames[0, 0])
    assert moved > 0.3  # the root really moved
    ee = runfolder.read_positions_csv(tmp_path / "r" / "ee.csv")
    assert np.allclose(ee.values, frames, atol=1e-5)
    # a fixed-base trajectory on this robot keeps the root at its offset; a root on a fixed base is refused
    still = floater.trajectory_motion(JointTrajectory(traj.joint_names, traj.times, traj.q))
    assert np.allclose(still.root_translation, sk.offsets[0])
    from retargetkit.robots.bundle import get_robot

    torobo = get_robot("torobo")
    with pytest.raises(RetargetkitError, match="robot 'torobo' has a fixed base"):
        torobo.trajectory_motion(JointTrajectory(torobo.joint_names, traj.times, np.tile(torobo.home, (traj.n_frames, 1)),
                                                 root_pos=traj.root_pos, root_quat=traj.root_quat))


def _floating_run_folders(out, robot, clips=3, retargeters=("mink", "placo")):
    """Run folders of synthetic floating-base trajectories and their manifest rows."""
    from floating_robot import moving_trajectory

    rows = []
    for c in range(clips):
        for name in retargeters:
            folder = out / f"clip{c}" / name
            folder.mkdir(parents=True)
            runfolder.write_joints_csv(folder / "joints.csv", moving_trajectory(robot, frames=20 + 5 * c, seed=c))
        rows.append({"clip": f"clip{c}", "path": f"c{c}.bvh", "status": "ok", "metrics": {n: {} for n in retargeters}})
    return rows + [{"clip": "bad", "path": "bad.bvh", "status": "failed", "metrics": {}}]


def test_exports_of_floating_run_folders(tmp_path, floater):
    from export_checks import check_beyondmimic_file, check_csv_file

    from retargetkit.formats.exports import EXPORTS, ExportContext, run_exports

    rows = _floating_run_folders(tmp_path, floater)
    ctx = ExportContext(tmp_path, rows, str(floater.root / "robot.yaml"))
    written = run_exports(["beyondmimic", "csv", "npz", "csv"], ctx)  # a name given twice runs once
    assert list(written) == ["beyondmimic", "csv", "npz"] and set(EXPORTS) == {"npz", "beyondmimic", "csv"}
    assert [p.relative_to(tmp_path).as_posix() for p in written["beyondmimic"]] == [
        f"export/beyondmimic/{n}/clip{c}.npz" for n in ("mink", "placo") for c in range(3)]
    assert [p.relative_to(tmp_path).as_posix() for p in written["csv"]] == [
        f"export/csv/{n}/clip{c}.csv" for n in ("mink", "placo") for c in range(3)]
    names = [floater.kinematics.body_names[b] for b in range(1, floater.kinematics.model.nbody)]
    for c in range(3):
        joints = tmp_path / f"clip{c}" / "mink" / "joints.csv"
        d = check_beyondmimic_file(tmp_path / "export" / "beyondmimic" / "mink" / f"clip{c}.npz", joints)
        assert list(d["body_names"]) == names and list(d["joint_names"]) == list(floater.joint_names)
        assert d["joint_pos"].shape == (20 + 5 * c, floater.n_joints)
        # the bodies are MuJoCo's FK with the root
        traj = runfolder.read_joints_csv(joints)
        hand = floater.kinematics.trajectory(traj.q, ["left_hand"], traj.root_pos, traj.root_quat)[:, 0]
        assert np.allclose(d["body_pos_w"][:, names.index("left_hand_link")], hand, atol=1e-5)
        check_csv_file(tmp_path / "export" / "csv" / "mink" / f"clip{c}.csv", joints, floater.joint_names)
    d = np.load(written["npz"][0])
    assert d["root_pos"].shape == (20 + 25 + 30, 3) and d["root_quat"].shape == (75, 4)
    first = runfolder.read_joints_csv(tmp_path / "clip0" / "mink" / "joints.csv")
    assert np.allclose(d["root_pos"][:20], first.root_pos, atol=1e-6)


def test_exports_refuse_what_does_not_fit_the_robot(tmp_path, floater):
    from retargetkit.formats.exports import ExportContext, run_exports
    from retargetkit.errors import UnknownNameError

    rows = _floating_run_folders(tmp_path, floater, clips=1, retargeters=("mink",))
    with pytest.raises(RetargetkitError, match="clip0/mink/joints.csv: has a root pose, but robot 'torobo' has a fixed base"):
        run_exports(["beyondmimic"], ExportContext(tmp_path, rows, "torobo"))
    wrong = runfolder.read_joints_csv(tmp_path / "clip0" / "mink" / "joints.csv")
    runfolder.write_joints_csv(tmp_path / "clip0" / "mink" / "joints.csv", JointTrajectory(
        wrong.joint_names[:-1] + ("extra",), wrong.times, wrong.q))
    with pytest.raises(RetargetkitError, match="expected the joints of robot 'floater'; unknown: extra; missing: head_yaw_joint$"):
        run_exports(["beyondmimic"], ExportContext(tmp_path, rows, str(floater.root)))
    with pytest.raises(UnknownNameError, match="unknown export 'bvh' .installed: beyondmimic, csv, gmr, lerobot, npz."):
        run_exports(["bvh"], ExportContext(tmp_path, rows, "torobo"))
    with pytest.raises(RetargetkitError, match="this export needs the pipeline's robot"):
        run_exports(["csv"], ExportContext(tmp_path, rows))
    runfolder.write_joints_csv(tmp_path / "clip0" / "mink" / "joints.csv", _traj())
    with pytest.raises(RetargetkitError, match=r"joints.csv: expected the joints of robot 'floater'; unknown: a, b/c; "
                                               r"missing: head_yaw_joint, left_ankle_joint, left_elbow_joint, "
                                               r"left_hip_pitch_joint and 8 more$"):
        run_exports(["csv"], ExportContext(tmp_path, rows, str(floater.root)))
