"""``retargetkit batch``: a folder of clips, resumable after kill -9, failures isolated, Ray local, NPZ export;
workers that die with the batch or mid-clip, one batch per folder, unwritable folders, which Ray (issue #24)."""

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
        if d.name in ("manifest.jsonl", ".partial", "export", ".lock"):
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
    folders = {d.name for d in out.iterdir() if d.name not in ("manifest.jsonl", ".partial", ".lock")}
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


# -- dying parents and workers, the folder lock, an unwritable folder, which Ray (issue #24) --------
DYING_PLUGIN = '''"""Test only: a BVH source whose worker process dies (SIGKILL, as the OOM killer does) on a clip
named crash_always (every time) or crash_once (the first time: a marker file next to the clip)."""
import os
import signal
from pathlib import Path

from retargetkit import registry
from retargetkit.hookspecs import hookimpl


def build(config, context):
    clip = Path(config["path"])
    marker = clip.with_suffix(".died")
    if clip.stem == "crash_always" or (clip.stem == "crash_once" and not marker.exists()):
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return registry.build("source", "bvh", config, context)


@hookimpl
def retargetkit_register_sources(register):
    register("dying-bvh", build, description="test only: the worker dies on clips named crash_*")
'''


def dying_plugin(folder: Path) -> dict:
    """The test-only source plugin, installed as a distribution on PYTHONPATH: the env to run with."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "rk_dying_test.py").write_text(DYING_PLUGIN)
    info = folder / "rk_dying_test-0.0.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: rk-dying-test\nVersion: 0.0\n")
    (info / "entry_points.txt").write_text("[retargetkit]\ndyingtest = rk_dying_test\n")
    return {"PYTHONPATH": os.pathsep.join(p for p in (str(folder), os.environ.get("PYTHONPATH", "")) if p)}


def descendants(pid: int) -> dict[int, str]:
    """The processes under ``pid`` (Linux /proc): their command lines (Ray's processes name themselves there)."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        try:
            stat = (d / "stat").read_text()
            children.setdefault(int(stat.rsplit(")", 1)[1].split()[1]), []).append(int(d.name))
        except (ValueError, OSError):
            continue
    out, todo = {}, [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            try:
                out[c] = (Path("/proc") / str(c) / "cmdline").read_bytes().replace(b"\0", b" ").decode().strip()
            except OSError:
                continue
            todo.append(c)
    return out


def alive(pids) -> list[int]:
    """Those of ``pids`` still running (a zombie is dead)."""
    from retargetkit.pipeline.workers import process_alive

    return [p for p in pids if process_alive(p)]


def gone_within(pids, seconds: float) -> list[int]:
    """Wait up to ``seconds`` for ``pids`` to end; those still running then."""
    deadline = time.monotonic() + seconds
    while alive(pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return alive(pids)


def kill_all(pids) -> None:
    """Clean-up: SIGKILL, by pid, whatever of ``pids`` (processes this test started) still runs."""
    for p in alive(pids):
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass


def wait_for_rows(out: Path, n: int, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "manifest.jsonl").is_file() and len((out / "manifest.jsonl").read_text().splitlines()) >= n:
            return
        time.sleep(0.05)
    raise AssertionError(f"no {n} manifest rows in {timeout} s (batch exit {proc.poll()})")


def start_batch(pipeline: Path, clips: Path, out: Path, *extra: str, env: dict | None = None) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "retargetkit.cli", "batch", str(pipeline), "--inputs", str(clips), "--out", str(out),
           "--quiet", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)


def test_kill_9_of_the_batch_alone_ends_its_workers_and_frees_its_folder(tmp_path, pipeline):
    """``kill -9`` of the batch process only (as the OOM killer does: not its group): its workers are gone
    within 2 s. While it ran, a second batch on its folder was refused in one line; once it is dead, its
    lock has gone with it and a rerun finishes the clips from an intact manifest."""
    clips = make_clips(tmp_path / "clips", 6, frames=120)
    out = tmp_path / "out"
    proc = start_batch(pipeline, tmp_path / "clips", out, "--workers", "2")
    workers: dict[int, str] = {}
    try:
        deadline = time.monotonic() + 60
        while not ((out / ".lock").is_file() and (out / ".lock").read_text().strip() == str(proc.pid)):
            assert time.monotonic() < deadline and proc.poll() is None, "the batch took no lock"
            time.sleep(0.05)
        second = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(out))
        assert second.returncode == 2 and len(second.stderr.splitlines()) == 1, second.stderr
        assert f"--out {out}: another batch (pid {proc.pid}) is running on this folder" in second.stderr
        wait_for_rows(out, 1, proc)
        assert proc.poll() is None, "the batch ended before the kill: give it more clips"
        workers = descendants(proc.pid)
        assert sum("multiprocessing.spawn" in c for c in workers.values()) == 2, workers
        os.kill(proc.pid, signal.SIGKILL)  # the parent alone
        proc.wait()
        assert gone_within(workers, 2.0) == [], {p: workers[p] for p in alive(workers)}
    finally:
        proc.kill()
        kill_all(workers)
    done_before = {row["clip"] for row in manifest(out)}
    assert 1 <= len(done_before) < len(clips)
    r = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(out), "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert sorted(row["clip"] for row in manifest(out)) == sorted(c.stem for c in clips)
    assert_complete(out)


def test_a_worker_that_dies_mid_clip_is_replaced_and_its_clip_retried_once(tmp_path):
    """A worker killed mid-clip (SIGKILL, by a test-only source plugin): the pool replaces it, the clip is
    retried once (crash_once then succeeds), and a clip that kills its worker twice is recorded as failed
    with the reason. The other clips are not disturbed."""
    env = dying_plugin(tmp_path / "plugin")
    make_clips(tmp_path / "clips", 1, frames=20)
    for name in ("crash_once", "crash_always"):
        (tmp_path / "clips" / f"{name}.bvh").write_bytes((tmp_path / "clips" / "clip00.bvh").read_bytes())
    p = tmp_path / "dying.yaml"
    p.write_text("source: {type: dying-bvh, path: any.bvh}\nrobot: torobo\nretargeters: [{type: mink}]\n")
    out = tmp_path / "out"
    r = run_cli("batch", str(p), "--inputs", str(tmp_path / "clips"), "--out", str(out), "--workers", "2", env=env)
    assert r.returncode == 1, r.stderr
    rows = manifest(out)
    by = {row["clip"]: row for row in rows}
    assert len(rows) == 3 and sorted(by) == ["clip00", "crash_always", "crash_once"]
    assert by["clip00"]["status"] == by["crash_once"]["status"] == "ok"
    assert by["crash_once"]["frames"] == 20 and (tmp_path / "clips" / "crash_once.died").is_file()
    bad = by["crash_always"]
    assert bad["status"] == "failed" and bad["frames"] == 0
    assert bad["error"] == "the worker process died while running it (killed by SIGKILL; out of memory?), 2 times"
    assert f"failed: {tmp_path / 'clips' / 'crash_always.bvh'}: the worker process died" in r.stderr
    assert "Traceback" not in r.stderr and "3 clips retargeted" in r.stdout and "1 failed" in r.stdout
    assert_complete(out)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes into a read-only folder anyway")
def test_a_read_only_output_folder_stops_the_batch_in_one_line(tmp_path, pipeline):
    make_clips(tmp_path / "clips", 1, frames=20)
    out = tmp_path / "out"
    r = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(out))
    assert r.returncode == 0, r.stderr
    before = (out / "manifest.jsonl").read_bytes()
    make_clips(tmp_path / "clips", 2, frames=20)  # one more to do
    out.chmod(0o555)
    try:
        r = run_cli("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(out))
    finally:
        out.chmod(0o755)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith(f"error: --out {out}: cannot write there (Permission denied)")
    assert (out / "manifest.jsonl").read_bytes() == before
    assert_complete(out)


@pytest.fixture
def stale_ray_address(tmp_path_factory):
    """A Ray temp folder (RAY_TMPDIR) whose address file, as an earlier ``ray start`` leaves it, names a
    dead cluster: the env to run with. (A short path: Ray's socket paths must fit in 107 bytes.)"""
    import shutil
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="rk-ray-", dir="/tmp"))
    (root / "ray").mkdir()
    (root / "ray" / "ray_current_cluster").write_text("127.0.0.1:1")
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "RETARGETKIT_LOAD_PLUGINS")}
    yield {**env, "RAY_TMPDIR": str(root)}
    shutil.rmtree(root, ignore_errors=True)


def test_ray_is_local_despite_a_stale_address_and_its_actors_die_with_the_batch(tmp_path, pipeline,
                                                                                  stale_ray_address):
    """``--ray`` alone with a stale address file starts a local Ray of its own; ``kill -9`` of the batch
    alone ends its actors, and Ray's GCS and raylet, within 2 s. (Ray's dashboard and runtime-env
    agents notice about a minute later: Ray's own, not the batch's workers.)"""
    pytest.importorskip("ray")
    make_clips(tmp_path / "clips", 8, frames=120)
    out = tmp_path / "out"
    proc = start_batch(pipeline, tmp_path / "clips", out, "--workers", "2", "--ray", env=stale_ray_address)
    tree: dict[int, str] = {}
    try:
        wait_for_rows(out, 1, proc)
        tree = descendants(proc.pid)
        assert sum(c.startswith("ray::_Actor") for c in tree.values()) == 2, tree
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        workers = [p for p, c in tree.items() if c not in ("ray::DashboardAgent", "ray::RuntimeEnvAgent")]
        assert gone_within(workers, 2.0) == [], {p: tree[p] for p in alive(workers)}
    finally:
        proc.kill()
        kill_all(tree)  # Ray's own agents outlive the driver by up to a minute
    assert manifest(out)[0]["status"] == "ok"


def test_a_ray_that_does_not_answer_is_one_line_fast(tmp_path, pipeline):
    pytest.importorskip("ray")
    make_clips(tmp_path / "clips", 1, frames=20)
    args = ("batch", str(pipeline), "--inputs", str(tmp_path / "clips"), "--out", str(tmp_path / "out"), "--ray")
    for extra, env, what in ((("127.0.0.1:1",), {}, "--ray 127.0.0.1:1"),
                             ((), {"RAY_ADDRESS": "127.0.0.1:1"}, "--ray: RAY_ADDRESS=127.0.0.1:1")):
        t0 = time.monotonic()
        r = run_cli(*args, *extra, env=env, timeout=60)
        assert time.monotonic() - t0 < 30
        assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
        assert r.stderr.startswith(f"error: {what}: no Ray cluster answers there (Connection refused)"), r.stderr
    assert not list((tmp_path / "out").glob("clip00"))


WATCHED = """import os, sys, time
from retargetkit.pipeline.workers import start_watchdog
start_watchdog(os.getppid())
print(os.getpid(), flush=True)
time.sleep(60)
"""


def test_the_watchdog_alone_ends_a_worker_whose_parent_dies():
    """The portable part (no parent-death signal, as on macOS): a process watching its parent exits
    within 2 s of the parent's ``kill -9``."""
    parent = subprocess.Popen([sys.executable, "-c", f"import subprocess, sys, time\n"
                               f"subprocess.Popen([sys.executable, '-c', {WATCHED!r}])\ntime.sleep(60)"],
                              stdout=subprocess.PIPE, text=True, start_new_session=True)
    child = None
    try:
        child = int(parent.stdout.readline())
        assert alive([child])
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        assert gone_within([child], 2.0) == []
    finally:
        parent.kill()
        kill_all([child] if child else [])


def test_a_torn_manifest_line_is_cut_off(tmp_path):
    """A last line without its newline (a kill mid-write) is cut off, through a temporary file and
    ``os.replace``, when the next run opens the manifest; its rows after it are whole."""
    from retargetkit.pipeline.batch import Manifest

    path = tmp_path / "manifest.jsonl"
    path.write_text('{"clip": "a"}\n{"clip": "b", "sta')
    m = Manifest(path)
    m.append({"clip": "c"})
    m.close()
    assert [json.loads(line)["clip"] for line in path.read_text().splitlines()] == ["a", "c"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["manifest.jsonl"]


FULL_DISK = """import json, os, sys
from pathlib import Path
from retargetkit.pipeline.batch import Manifest, OutputError
path = Path(sys.argv[1]) / "manifest.jsonl"
m = Manifest(path)
m.append({"clip": "a"})
fd = os.open(path.parent / "filler", os.O_WRONLY | os.O_CREAT)
try:
    while True:
        os.write(fd, b"0" * 4096)
except OSError:  # full; then 8 kB free again, so the next append is cut short
    os.ftruncate(fd, os.fstat(fd).st_size - 8192)
try:
    m.append({"clip": "b", "error": "x" * 20000})
except OutputError as e:
    print(json.dumps({"error": str(e), "manifest": path.read_text()}))
"""


def test_a_full_disk_leaves_the_manifest_as_it_was(tmp_path):
    """A real full disk (a 64 kB tmpfs, mounted in a user namespace where the system allows one): the
    append that does not fit raises the one-line OutputError and leaves the manifest as it was."""
    import shutil

    mnt = tmp_path / "full"
    mnt.mkdir()
    if not shutil.which("unshare") or subprocess.run(["unshare", "-rm", "true"], capture_output=True).returncode:
        pytest.skip("no user namespaces here to mount a small tmpfs in")
    r = subprocess.run(["unshare", "-rm", "sh", "-c", f'mount -t tmpfs -o size=64k tmpfs "{mnt}" && '
                        f'exec "{sys.executable}" -c "$0" "{mnt}"', FULL_DISK], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and r.stdout, r.stderr
    out = json.loads(r.stdout)
    assert out["error"] == f"{mnt / 'manifest.jsonl'}: cannot write (No space left on device); the batch stopped, rerun it to resume"
    assert out["manifest"] == '{"clip": "a"}\n'
