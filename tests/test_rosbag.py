"""The ``rosbag`` sink: ROS 2 bags (MCAP) read back with ``rosbags`` (an independent implementation),
offline on the whole G1 and Torobo, live in teleop stopped with Ctrl-C, unwritable paths, failed runs."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import DEMO_BVH, default_sigint, load_robot, run_cli, shared_path

pytest.importorskip("mcap_ros2")
pytest.importorskip("rosbags")

WALK = ("data", "human", "bandai2", "dataset-2_walk_active_001.bvh")


def read_bag(path: Path) -> dict[str, list[tuple[int, object]]]:
    """topic -> [(log time ns, message)] of an MCAP bag, decoded with the ROS 2 Humble definitions of
    ``rosbags``; each stored message definition must have the same fields as those."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    store = get_typestore(Stores.ROS2_HUMBLE)
    out: dict[str, list[tuple[int, object]]] = {}
    with Reader(path) as reader:
        for c in reader.connections:
            assert c.msgdef.format.name == "MSG" and c.ext.serialization_format == "cdr"
            for name, (consts, fields) in get_types_from_msg(c.msgdef.data, c.msgtype).items():
                assert fields == store.fielddefs[name][1], name
        for c, ns, raw in reader.messages():
            out.setdefault(c.topic, []).append((ns, store.deserialize_cdr(raw, c.msgtype)))
        types = {c.topic: c.msgtype for c in reader.connections}
    assert types.get("/joint_states") == "sensor_msgs/msg/JointState"
    assert "/tf" not in types or types["/tf"] == "tf2_msgs/msg/TFMessage"
    return out


def stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def check_joint_states(msgs: list, joints_csv: Path) -> np.ndarray:
    """Every /joint_states message against ``joints.csv``: one per row, stamps = log times = the row's
    time, names = the joint columns, positions to 1e-6. Returns the CSV's rows."""
    header = joints_csv.read_text().splitlines()[0].split(",")
    rows = np.loadtxt(joints_csv, delimiter=",", skiprows=1, ndmin=2)
    first = header.index("root_qz") + 1 if "root_qz" in header else 1
    last = header.index("seq") if "seq" in header else len(header)
    assert len(msgs) == len(rows) > 10
    for (ns, m), row in zip(msgs, rows):
        assert abs(stamp(m.header) - row[0]) <= 1e-6 and ns == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        assert list(m.name) == header[first:last]
        assert np.allclose(m.position, row[first:last], atol=1e-6, rtol=0)
    return rows


def test_offline_bag_on_the_whole_g1_matches_joints_csv(tmp_path):
    """A real walk onto the floating-base G1: /joint_states and /tf (world -> pelvis) per frame, equal to
    joints.csv's joints and root columns; one bag per retargeter in a folder, no partial file left."""
    walk = shared_path(*WALK)
    out = tmp_path / "out"
    p = tmp_path / "walk.yaml"
    p.write_text(f"source: {{type: bvh, path: {walk}, stop: 0.5}}\nrobot: g1\nretargeters: [{{type: mink}}]\n"
                 f"sinks: [{{type: rosbag, path: {out / 'bags'}}}, {{type: files, dir: {out}}}]\n")
    r = run_cli("run", str(p))
    assert r.returncode == 0, r.stderr
    assert sorted(x.name for x in (out / "bags").iterdir()) == ["mink.mcap"]
    bag = read_bag(out / "bags" / "mink.mcap")
    assert sorted(bag) == ["/joint_states", "/tf"]
    rows = check_joint_states(bag["/joint_states"], out / "mink" / "joints.csv")
    robot = load_robot("g1")
    assert len(bag["/joint_states"][0][1].velocity) == robot.n_joints
    assert len(bag["/tf"]) == len(rows)
    travelled = 0.0
    for (ns, m), (ns_js, _), row in zip(bag["/tf"], bag["/joint_states"], rows):
        assert ns == ns_js and len(m.transforms) == 1
        tf = m.transforms[0]
        assert tf.header.frame_id == "world" and tf.child_frame_id == robot.base_body == "pelvis"
        assert abs(stamp(tf.header) - row[0]) <= 1e-6
        t, q = tf.transform.translation, tf.transform.rotation
        assert np.allclose([t.x, t.y, t.z], row[1:4], atol=1e-6, rtol=0)
        assert np.allclose([q.x, q.y, q.z, q.w], row[[5, 6, 7, 4]], atol=1e-6, rtol=0)  # csv: qw, qx, qy, qz
        travelled = max(travelled, float(np.linalg.norm(row[1:3] - rows[0, 1:3])))
    assert travelled > 0.05  # the root walks: a constant /tf would not pass


def test_a_mcap_path_holds_the_chosen_retargeter_and_a_fixed_base_has_no_tf(tmp_path):
    out = tmp_path / "out"
    p = tmp_path / "p.yaml"
    p.write_text(f"source: {{type: bvh, path: {DEMO_BVH}, stop: 1}}\nrobot: torobo\nretargeters: [{{type: mink}}]\n"
                 f"sinks: [{{type: rosbag, path: {out / 'run.mcap'}, retargeter: mink}}, {{type: files, dir: {out}}}]\n")
    r = run_cli("run", str(p))
    assert r.returncode == 0, r.stderr
    assert str(out / "run.mcap") in r.stdout
    bag = read_bag(out / "run.mcap")
    assert list(bag) == ["/joint_states"]  # Torobo has a fixed base: robot_state_publisher does the rest
    check_joint_states(bag["/joint_states"], out / "mink" / "joints.csv")
    assert not list(out.glob(".*partial*"))
    # a retargeter that is not in the pipeline: one line, nothing written
    r = run_cli("run", str(p), "--set", "sinks[0].retargeter=placo", "--set", f"sinks[0].path={tmp_path / 'b.mcap'}")
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "sinks[0].retargeter" in r.stderr and "'placo'" in r.stderr
    assert not (tmp_path / "b.mcap").exists() and not list(tmp_path.glob(".b.mcap*"))


@pytest.mark.parametrize("where", ["under_a_file", "a_folder_named_mcap"])
def test_an_unwritable_bag_path_is_one_line_and_writes_nothing(tmp_path, where):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("a file\n")
    target = blocker / "run.mcap" if where == "under_a_file" else tmp_path / "taken.mcap"
    if where == "a_folder_named_mcap":
        target.mkdir()
    p = tmp_path / "p.yaml"
    p.write_text(f"source: {{type: bvh, path: {DEMO_BVH}, stop: 1}}\nrobot: torobo\nretargeters: [{{type: mink}}]\n"
                 f"sinks: [{{type: rosbag, path: {target}}}]\n")
    before = sorted(tmp_path.rglob("*"))
    r = run_cli("run", str(p))
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "sinks[0].path" in lines[0] and "cannot write the bag" in lines[0] and str(target) in lines[0]
    assert sorted(tmp_path.rglob("*")) == before  # nothing written, not even a log file


def test_a_failed_run_leaves_no_bag_and_a_good_one_is_moved_into_place(tmp_path):
    """Through the sink itself: a result written, then the run fails: the bag and its partial file are gone."""
    from retargetkit.sink import RetargetResult
    from retargetkit.trajectory import JointTrajectory
    from retargetkit_rosbag.sink import RosbagSink

    robot = load_robot("g1")
    times = np.arange(5) / 50.0
    traj = JointTrajectory(robot.joint_names, times, np.tile(robot.home, (5, 1)),
                           root_pos=np.tile([0.0, 0.0, 0.79], (5, 1)), root_quat=np.tile([1.0, 0, 0, 0], (5, 1)))
    result = RetargetResult("mink", traj, None, robot)
    for error in (RuntimeError("boom"), None):
        sink = RosbagSink(tmp_path / "run.mcap")
        sink.open(robot, ["mink"])
        sink.write_result(result)
        assert not (tmp_path / "run.mcap").exists() and (tmp_path / ".run.mcap.partial").is_file()
        sink.close(error)
        assert not (tmp_path / ".run.mcap.partial").exists()
        assert (tmp_path / "run.mcap").exists() == (error is None)
    bag = read_bag(tmp_path / "run.mcap")
    assert len(bag["/joint_states"]) == len(bag["/tf"]) == 5
    assert [ns for ns, _ in bag["/tf"]] == [0, 20_000_000, 40_000_000, 60_000_000, 80_000_000]


def test_teleop_records_a_live_bag_and_closes_it_on_ctrl_c(tmp_path):
    """``retargetkit teleop`` on the demo clip replayed live, stopped with SIGINT: the bag is finished
    and moved into place, one /joint_states per command the files sink recorded, same times and joints."""
    out = tmp_path / "out"
    p = tmp_path / "teleop.yaml"
    p.write_text(f"source: {{type: bvh, path: {DEMO_BVH}}}\nrobot: torobo\nretargeters: [{{type: mink}}]\n"
                 f"teleop: {{rate: 25}}\n"
                 f"sinks: [{{type: rosbag, path: {out / 'live.mcap'}}}, {{type: files, dir: {out}}}]\n")
    proc = subprocess.Popen([sys.executable, "-m", "retargetkit.cli", "teleop", str(p), "--no-record", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)
    partial = out / ".live.mcap.partial"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not partial.exists():
        time.sleep(0.05)
    assert partial.exists(), proc.stderr.read() if proc.poll() is not None else "no partial bag after 60 s"
    time.sleep(2.5)
    assert not (out / "live.mcap").exists()  # still being written
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert (out / "live.mcap").is_file() and not partial.exists()
    bag = read_bag(out / "live.mcap")
    assert list(bag) == ["/joint_states"]
    rows = check_joint_states(bag["/joint_states"], out / "mink" / "joints.csv")
    assert len(rows) >= 40 and np.all(np.diff(rows[:, 0]) > 0)
    assert bag["/joint_states"][0][1].velocity.size == 0  # live: positions only


def test_teleop_of_the_whole_g1_records_the_walking_base_on_tf(tmp_path):
    """Live on a floating base: every command carries the retargeter's root pose, so the bag's /tf has
    one base transform per /joint_states message, and the base walks (a real walk replayed live)."""
    walk = shared_path("data", "human", "bandai2", "dataset-2_walk_active_001.bvh")
    out = tmp_path / "out"
    p = tmp_path / "teleop.yaml"
    p.write_text(f"source: {{type: bvh, path: {walk}}}\nrobot: g1\nretargeters: [{{type: mink}}]\n"
                 f"teleop: {{rate: 25}}\nsinks: [{{type: rosbag, path: {out / 'live.mcap'}}}]\n")
    r = subprocess.run([sys.executable, "-m", "retargetkit.cli", "teleop", str(p), "--no-record", "--quiet",
                        "--duration", "4"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    bag = read_bag(out / "live.mcap")
    joints, tf = bag["/joint_states"], bag["/tf"]
    assert len(joints) == len(tf) >= 50
    assert [ns for ns, _ in joints] == [ns for ns, _ in tf]
    xyz = np.array([[m.transforms[0].transform.translation.x, m.transforms[0].transform.translation.y,
                     m.transforms[0].transform.translation.z] for _, m in tf])
    quat = np.array([[m.transforms[0].transform.rotation.w, m.transforms[0].transform.rotation.x,
                      m.transforms[0].transform.rotation.y, m.transforms[0].transform.rotation.z] for _, m in tf])
    assert tf[0][1].transforms[0].child_frame_id == "pelvis"
    assert np.allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-6)
    assert np.linalg.norm(xyz[-1, :2] - xyz[0, :2]) > 0.5  # about 3 s of walking
    assert 0.5 < xyz[:, 2].mean() < 0.9  # the pelvis at standing height, not at the origin
