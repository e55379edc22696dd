"""The ``gmr`` export and sink: GMR's motion pickle, read back with ``pickle.load`` (the trainers' reader;
retargetkit itself never loads a pickle) and checked against ``joints.csv`` and MuJoCo FK run here."""

from __future__ import annotations

import pickle
from pathlib import Path

import mujoco
import numpy as np

from retargetkit.formats.bvh import read_bvh, write_bvh

from conftest import DEMO_BVH, load_robot, run_cli, shared_path

WALK = ("data", "human", "bandai2", "dataset-2_walk_active_001.bvh")
KEYS = {"fps", "root_pos", "root_rot", "dof_pos", "local_body_pos", "link_body_list"}


def quat_matrix_xyzw(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of x, y, z, w quaternions (written out here, not retargetkit's)."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                     2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                     2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1).reshape(q.shape[:-1] + (3, 3))


def check_gmr_file(pkl: Path, joints_csv: Path, robot_name: str, fps: float, atol_body: float = 1e-6) -> dict:
    """A GMR pickle against its clip's ``joints.csv`` and MuJoCo forward kinematics of the bundle's MJCF."""
    raw = pkl.read_bytes()
    assert b"numpy._core" not in raw  # numpy 1.x (the trainers' isaacgym) can read it
    with open(pkl, "rb") as f:
        d = pickle.load(f)
    assert set(d) == KEYS and type(d["fps"]) is float and abs(d["fps"] - fps) < 1e-5 * fps
    header = joints_csv.read_text().splitlines()[0].split(",")
    rows = np.loadtxt(joints_csv, delimiter=",", skiprows=1, ndmin=2)
    T = len(rows)
    robot = load_robot(robot_name)
    joints = list(robot.joint_names)
    n = len(joints)
    assert d["root_pos"].shape == (T, 3) and d["root_rot"].shape == (T, 4) and d["dof_pos"].shape == (T, n)
    assert all(d[k].flags.writeable and d[k].dtype == np.float64 for k in ("root_pos", "root_rot", "dof_pos", "local_body_pos"))
    assert np.allclose(d["dof_pos"], rows[:, [header.index(j) for j in joints]], atol=1e-6, rtol=0)
    assert np.allclose(np.linalg.norm(d["root_rot"], axis=1), 1.0, atol=1e-9)

    model = mujoco.MjModel.from_xml_path(str(robot.model_path))
    data = mujoco.MjData(model)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, model.nbody)]
    assert d["link_body_list"] == names and all(type(s) is str for s in names)
    assert d["local_body_pos"].shape == (T, len(names), 3)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.base_body)
    if robot.floating_base:
        assert np.allclose(d["root_pos"], rows[:, 1:4], atol=1e-6, rtol=0)
        assert np.allclose(d["root_rot"], rows[:, [5, 6, 7, 4]], atol=1e-6, rtol=0)  # csv qw,qx,qy,qz -> x,y,z,w
    else:
        assert "root_x" not in header
    world = np.empty_like(d["local_body_pos"])
    for t in range(T):
        data.qpos[:] = model.qpos0
        for j in range(model.njnt):
            adr = model.jnt_qposadr[j]
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                data.qpos[adr:adr + 3] = rows[t, 1:4]
                data.qpos[adr + 3:adr + 7] = rows[t, 4:8]
            elif mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) in joints:
                data.qpos[adr] = rows[t, header.index(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j))]
        mujoco.mj_kinematics(model, data)
        world[t] = data.xpos[1:]
        if not robot.floating_base:  # the root is the base body's fixed pose
            assert np.allclose(d["root_pos"][t], data.xpos[base], atol=1e-9)
            assert np.allclose(d["root_rot"][t], data.xquat[base][[1, 2, 3, 0]], atol=1e-9)
    # local_body_pos: in the root's frame, relative to the root; the root body's row is zero
    rebuilt = d["root_pos"][:, None] + np.einsum("tij,tbj->tbi", quat_matrix_xyzw(d["root_rot"]), d["local_body_pos"])
    assert np.allclose(rebuilt, world, atol=atol_body, rtol=0)
    assert np.allclose(d["local_body_pos"][:, names.index(robot.base_body)], 0.0, atol=1e-9)
    return d


def make_clips(src: Path, folder: Path, n: int, frames: int, step: int) -> None:
    folder.mkdir(parents=True)
    m = read_bvh(src)
    for i in range(n):
        write_bvh(m.slice(i * step, i * step + frames), folder / f"clip{i:02d}.bvh")


def batch(tmp_path: Path, robot: str, src: Path, frames: int, step: int) -> Path:
    make_clips(src, tmp_path / "clips", 3, frames, step)
    p = tmp_path / "batch.yaml"
    p.write_text(f"source: {{type: bvh, path: any.bvh}}\nrobot: {robot}\nretargeters: [{{type: mink}}]\n")
    out = tmp_path / "out"
    r = run_cli("batch", str(p), "--inputs", str(tmp_path / "clips"), "--out", str(out), "--workers", "1",
                "--export", "gmr", "--quiet", timeout=300)
    assert r.returncode == 0, r.stderr
    assert "exported gmr: " in r.stdout
    files = sorted((out / "export" / "gmr" / "mink").iterdir())
    assert [f.name for f in files] == ["clip00.pkl", "clip01.pkl", "clip02.pkl"]  # no .part left
    return out


def test_batch_export_gmr_on_the_whole_g1(tmp_path):
    """Three short pieces of a real walk onto the floating-base G1: the root travels, 38 bodies."""
    out = batch(tmp_path, "g1", shared_path(*WALK), frames=12, step=30)
    fps = read_bvh(shared_path(*WALK)).fps
    roots = []
    for i in range(3):
        d = check_gmr_file(out / "export" / "gmr" / "mink" / f"clip{i:02d}.pkl",
                           out / f"clip{i:02d}" / "mink" / "joints.csv", "g1", fps)
        assert d["link_body_list"][0] == "pelvis" and len(d["link_body_list"]) == 38
        roots.append(d["root_pos"])
    assert not np.allclose(roots[0][0], roots[0][-1], atol=1e-3)  # a moving root, not the reference pose


def test_batch_export_gmr_on_a_fixed_base(tmp_path):
    """Torobo (fixed base): the root is the base body's reference pose in every frame."""
    out = batch(tmp_path, "torobo", DEMO_BVH, frames=20, step=37)
    for i in range(3):
        d = check_gmr_file(out / "export" / "gmr" / "mink" / f"clip{i:02d}.pkl",
                           out / f"clip{i:02d}" / "mink" / "joints.csv", "torobo", 50.0)
        assert np.allclose(d["root_pos"], d["root_pos"][0]) and np.allclose(d["root_rot"], d["root_rot"][0])
        assert d["link_body_list"][0] == "base_link"


def test_the_gmr_sink_writes_one_file_per_retargeter(tmp_path):
    """``retargetkit run`` with ``{type: gmr}``: ``<dir>/<retargeter>.pkl``, equal to the files sink's joints.csv
    (which holds 6 decimals, hence the body tolerance); a failed run leaves nothing."""
    out = tmp_path / "out"
    p = tmp_path / "p.yaml"
    p.write_text(f"source: {{type: bvh, path: {DEMO_BVH}, stop: 1}}\nrobot: torobo\nretargeters: [{{type: mink}}]\n"
                 f"sinks: [{{type: files, dir: {out}}}, {{type: gmr, dir: {out / 'gmr'}}}]\n")
    r = run_cli("run", str(p))
    assert r.returncode == 0, r.stderr
    assert sorted(x.name for x in (out / "gmr").iterdir()) == ["mink.pkl"]
    check_gmr_file(out / "gmr" / "mink.pkl", out / "mink" / "joints.csv", "torobo", 50.0, atol_body=1e-5)


def test_a_failed_run_leaves_no_gmr_file(tmp_path):
    from retargetkit.sink import RetargetResult
    from retargetkit.trajectory import JointTrajectory
    from retargetkit_gmr.sink import GmrSink

    robot = load_robot("torobo")
    traj = JointTrajectory(robot.joint_names, np.arange(4) / 30.0, np.tile(robot.home, (4, 1)))
    for error in (RuntimeError("boom"), None):
        sink = GmrSink(tmp_path / "gmr")
        sink.open(robot, ["mink"])
        sink.write_result(RetargetResult("mink", traj, None, robot))
        assert not (tmp_path / "gmr" / "mink.pkl").exists()
        sink.close(error)
        assert sorted(x.name for x in (tmp_path / "gmr").iterdir()) == ([] if error else ["mink.pkl"])
    with open(tmp_path / "gmr" / "mink.pkl", "rb") as f:
        d = pickle.load(f)
    assert abs(d["fps"] - 30.0) < 1e-9 and d["dof_pos"].shape == (4, robot.n_joints)
