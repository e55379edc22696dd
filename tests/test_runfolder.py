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
    from retargetkit.formats.exports import export_npz
    from retargetkit.pipeline import batch

    assert batch.export_npz is export_npz  # batch's name for it stays
    rows = []
    for i, n in enumerate((4, 6)):
        folder = tmp_path / f"clip{i}" / "mink"
        folder.mkdir(parents=True)
        runfolder.write_joints_csv(folder / "joints.csv", _traj(n))
        rows.append({"clip": f"clip{i}", "path": f"c{i}.bvh", "status": "ok", "metrics": {"mink": {"m": i}}})
    rows.append({"clip": "bad", "path": "bad.bvh", "status": "failed", "metrics": {}})
    (path,) = export_npz(tmp_path, rows)
    d = np.load(path)
    assert d["q"].shape == (10, 2) and d["q"].dtype == np.float32 and list(d["offsets"]) == [0, 4, 10]
    assert list(d["joint_names"]) == ["a", "b/c"] and np.allclose(d["fps"], 50.0)
    assert [m["frames"] for m in json.loads(str(d["metadata_json"]))] == [4, 6]
