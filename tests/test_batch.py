"""``retargetkit batch``: a folder of clips, resumable after kill -9, failures isolated, Ray local, NPZ export."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from retargetkit.formats.bvh import read_bvh, write_bvh
from retargetkit.robots.bundle import get_robot

from conftest import run_cli

DEMO = Path(__file__).resolve().parents[1] / "retargetkit" / "data" / "demo.bvh"


def make_clips(folder: Path, n: int, frames: int = 50, corrupt: bool = False) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    m = read_bvh(DEMO)
    out = []
    for i in range(n):
        a = (i * 37) % (m.n_frames - frames)
        write_bvh(m.slice(a, a + frames), folder / f"clip{i:02d}.bvh")
        out.append(folder / f"clip{i:02d}.bvh")
    if corrupt:
        (folder / "corrupt.bvh").write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    return out


@pytest.fixture
def pipeline(tmp_path) -> Path:
    p = tmp_path / "batch.yaml"
    p.write_text("source: {type: bvh, path: any.bvh}\nrobot: torobo\nretargeters: [{type: mink}]\n"
                 "sinks: [{type: mujoco}]\n")  # the sinks are dropped: the batch writes the run folders itself
    return p


def manifest(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]


def assert_complete(out: Path) -> None:
    """Every clip folder that counts as done is whole; nothing else is in DIR but the bookkeeping."""
    for d in out.iterdir():
        if d.name in ("manifest.jsonl", ".partial", "export"):
            continue
        row = json.loads((d / "batch.json").read_text())
        q = np.loadtxt(d / "mink" / "joints.csv", delimiter=",", skiprows=1, ndmin=2)
        assert row["status"] == "ok" and len(q) == row["frames"] and (d / "mink" / "metrics.json").is_file()


def test_a_corrupt_clip_is_recorded_and_the_rest_finish(tmp_path, pipeline):
    make_clips(tmp_path / "clips", 4, corrupt=True)
    out = tmp_path / "out"
    r = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(out), "--workers", "2")
    assert r.returncode == 1, r.stderr
    rows = {row["clip"]: row for row in manifest(out)}
    assert len(rows) == 5 and all(rows[f"clip{i:02d}"]["status"] == "ok" for i in range(4))
    bad = rows["corrupt"]
    assert bad["status"] == "failed" and "corrupt.bvh:4: OFFSET of 'Hips' needs 3 numbers" in bad["error"]
    assert "\n" not in bad["error"]
    assert f"failed: {tmp_path / 'clips' / 'corrupt.bvh'}: " in r.stderr and "Traceback" not in r.stderr
    assert "4 clips retargeted" not in r.stdout and "5 clips retargeted" in r.stdout
    assert rows["clip00"]["frames"] == 50 and rows["clip00"]["metrics"]["mink"]["joint_limit_violations"] == 0
    assert_complete(out)
    # a rerun skips the finished clips and tries the failed one again
    r2 = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(out))
    assert r2.returncode == 1 and "4 already done" in r2.stdout and "1 clips retargeted" in r2.stdout
    assert len(manifest(out)) == 6
    # another pipeline (its hash) redoes them all
    r3 = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips" / "clip0*.bvh"), "--out", str(out),
                 "--set", "retargeters[0].iterations=2")
    assert r3.returncode == 0, r3.stderr
    assert "4 clips retargeted" in r3.stdout and "0 already done" in r3.stdout


def test_kill_9_mid_batch_then_rerun_does_only_the_missing_clips(tmp_path, pipeline):
    clips = make_clips(tmp_path / "clips", 12, frames=120)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "retargetkit.cli", "batch", str(pipeline), "--inputs", str(tmp_path / "clips"),
           "--out", str(out), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if (out / "manifest.jsonl").is_file() and len((out / "manifest.jsonl").read_text().splitlines()) >= 3:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the batch and its worker, mid-clip
    proc.wait()
    done_before = {row["clip"] for row in manifest(out)}
    assert 3 <= len(done_before) < len(clips)
    assert_complete(out)
    folders = {d.name for d in out.iterdir() if d.name not in ("manifest.jsonl", ".partial")}
    assert folders >= done_before  # (one more may have been moved in before its manifest line)
    r = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(out), "--workers", "1")
    assert r.returncode == 0, r.stderr
    rows = manifest(out)
    assert sorted(row["clip"] for row in rows) == sorted(c.stem for c in clips)  # each clip exactly once
    redone = len(clips) - len(folders)
    assert f"{redone} clips retargeted" in r.stdout and f"{len(folders)} already done" in r.stdout
    assert not (out / ".partial").exists()
    assert_complete(out)


def test_ray_local_matches_the_process_pool_and_exports(tmp_path, pipeline):
    pytest.importorskip("ray")
    make_clips(tmp_path / "clips", 3)
    a, b = tmp_path / "pool", tmp_path / "ray"
    r1 = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(a), "--workers", "2",
                 "--export", "npz")
    r2 = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(b), "--workers", "2",
                 "--ray", timeout=300)
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr + r2.stderr
    assert "2 Ray actors" in r2.stdout
    for i in range(3):
        qa = np.loadtxt(a / f"clip{i:02d}" / "mink" / "joints.csv", delimiter=",", skiprows=1)
        qb = np.loadtxt(b / f"clip{i:02d}" / "mink" / "joints.csv", delimiter=",", skiprows=1)
        assert np.array_equal(qa, qb)
    # the NPZ export: one array of frames, clip offsets, joint names, rates, metadata
    d = np.load(a / "export" / "mink.npz")
    assert list(d["joint_names"]) == list(get_robot("torobo").joint_names)
    assert list(d["clips"]) == ["clip00", "clip01", "clip02"] and list(d["offsets"]) == [0, 50, 100, 150]
    assert d["q"].shape == (150, 20) and np.allclose(d["fps"], 50.0)
    q1 = np.loadtxt(a / "clip01" / "mink" / "joints.csv", delimiter=",", skiprows=1)[:, 1:]
    assert np.allclose(d["q"][50:100], q1, atol=1e-6)
    meta = json.loads(str(d["metadata_json"]))
    assert meta[0]["clip"] == "clip00" and meta[0]["frames"] == 50


def test_bad_arguments_are_one_line(tmp_path, pipeline):
    r = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "none"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and r.stderr.startswith("error: --inputs: no BVH files")
    make_clips(tmp_path / "a", 1)
    make_clips(tmp_path / "b", 1)
    r = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "*" / "*.bvh"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "two clips named 'clip00'" in r.stderr and len(r.stderr.splitlines()) == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text("source: {type: bvh}\nrobot: torobo\nretargeters: [{type: nope}]\n")
    r = run_cli("batch", str(bad), "--inputs", str(tmp_path / "a"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "retargeters[0].type: unknown retargeter 'nope'" in r.stderr


def test_the_batch_writes_run_folders_without_the_files_plugin(tmp_path, pipeline):
    """The core names no plugin: the run folders are written by the core's run-folder writer."""
    make_clips(tmp_path / "clips", 1)
    out = tmp_path / "out"
    r = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(out),
                env={"RETARGETKIT_LOAD_PLUGINS": "humans,bvh,mink,mujoco,retargetkit-robot-torobo"})
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (out / "clip00" / "mink").iterdir()) == [
        "ee.csv", "joints.csv", "metrics.json", "motion.bvh", "targets.csv"]
    assert_complete(out)


def test_batch_exports_beyondmimic_and_csv(tmp_path, pipeline):
    """``--export beyondmimic --export csv`` over 10 clips: one file per clip and retargeter, read back with
    numpy only. Torobo has a fixed base: the root is the base body's reference pose, the same in both."""
    from export_checks import check_beyondmimic_file, check_csv_file

    make_clips(tmp_path / "clips", 10, frames=20)
    out = tmp_path / "out"
    r = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(out), "--workers", "2",
                "--export", "beyondmimic", "--export", "csv", timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"exported beyondmimic: 10 files under {out / 'export'}" in r.stdout
    assert f"exported csv: 10 files under {out / 'export'}" in r.stdout
    robot = get_robot("torobo")
    for i in range(10):
        joints = out / f"clip{i:02d}" / "mink" / "joints.csv"
        d = check_beyondmimic_file(out / "export" / "beyondmimic" / "mink" / f"clip{i:02d}.npz", joints)
        assert list(d["joint_names"]) == list(robot.joint_names) and d["joint_pos"].shape == (20, 20)
        assert "world" not in d["body_names"] and len(d["body_names"]) == robot.kinematics.model.nbody - 1
        base = list(d["body_names"]).index(robot.base_body)
        reference = np.concatenate([d["body_pos_w"][0, base], d["body_quat_w"][0, base][[1, 2, 3, 0]]])
        assert np.allclose(d["body_pos_w"][:, base], d["body_pos_w"][0, base]) and np.allclose(d["body_lin_vel_w"][:, base], 0)
        rows = check_csv_file(out / "export" / "csv" / "mink" / f"clip{i:02d}.csv", joints, robot.joint_names,
                              reference_root=reference)
        assert rows.shape == (20, 27)
    assert sorted(p.name for p in (out / "export").iterdir()) == ["beyondmimic", "csv"]


def test_batch_exports_the_whole_g1_walking(tmp_path):
    """The whole G1 on 10 real clips (walks, runs, turns; 60 frames each): the exports carry the
    travelling root, read back with numpy only, and the manifest keeps the feet."""
    from conftest import shared_path
    from export_checks import check_beyondmimic_file, check_csv_file

    src = shared_path("data", "human", "bandai2")
    names = [f"dataset-2_{c}.bvh" for c in ("walk_active_001", "walk_normal_001", "walk_feminine_001", "run_active_001",
                                            "run_normal_001", "run_feminine_001", "walk-turn-left_active_001",
                                            "walk-turn-left_normal_001", "walk-turn-right_active_001",
                                            "walk-turn-right_normal_001")]
    (tmp_path / "clips").mkdir()
    for n in names:
        write_bvh(read_bvh(src / n).slice(0, 60), tmp_path / "clips" / n)
    p = tmp_path / "batch.yaml"
    p.write_text("source: {type: bvh, path: any.bvh}\nrobot: g1\nretargeters: [{type: mink}]\n")
    out = tmp_path / "out"
    r = run_cli("batch", str(p), "--inputs", str(tmp_path / "clips"), "--out", str(out), "--workers", "2",
                "--export", "beyondmimic", "--export", "csv", timeout=600)
    assert r.returncode == 0, r.stderr
    assert "feet sliding" in r.stdout
    robot = get_robot("g1")
    for n in names:
        stem = n[:-4]
        joints = out / stem / "mink" / "joints.csv"
        d = check_beyondmimic_file(out / "export" / "beyondmimic" / "mink" / f"{stem}.npz", joints)
        assert d["joint_pos"].shape == (60, 29)
        rows = check_csv_file(out / "export" / "csv" / "mink" / f"{stem}.csv", joints, robot.joint_names)
        assert rows.shape == (60, 36)  # root xyz, quaternion xyzw, 29 joints
        assert np.linalg.norm(rows[-1, :2] - rows[0, :2]) > 0.5  # the root travels
    manifest = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]
    for row in manifest:
        wb = row["metrics"]["mink"]["whole_body"]
        assert wb["penetration_share"] == 0.0 and wb["contact_frames"] > 0
