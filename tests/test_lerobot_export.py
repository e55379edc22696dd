"""The ``lerobot`` export (``retargetkit batch --export lerobot``) and sink: LeRobot v3 datasets,
loaded back by lerobot's own ``LeRobotDataset`` in a separate venv and compared with ``joints.csv``.

lerobot 0.4.x pins ``torch<2.11`` (and packaging, torchvision ...) against this project's
``torch==2.13``, so it cannot live in the project's venv. The test builds a venv with
``pip install lerobot==0.4.4`` once (it downloads torch 2.10 and its CUDA wheels: 8.3 GB and
4.6 min on the 2-core dev machine) under ``~/.cache/retargetkit-tests/`` (or
``$RETARGETKIT_TEST_CACHE``), reuses it afterwards, and skips with the pip error where it cannot
be built (offline). ``RETARGETKIT_LEROBOT_PYTHON`` names
a python that has lerobot instead.

Tolerances: the datasets hold float32. The export reads ``joints.csv`` (6 decimals), so each
value must be ``float32(csv value)`` to 1e-6 (absolute: it is that exactly, bar the root
quaternion, which the run-folder reader normalises: 5e-6). The sink writes the in-memory result,
which the 6-decimal csv rounds: 5e-7 plus float32 rounding, checked to 1e-6 + 1e-7 |x|.
"""

from __future__ import annotations

import dataclasses
import fcntl
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli, shared_path

pytest.importorskip("pyarrow", reason="the lerobot export needs pyarrow: pip install 'retargetkit[lerobot]'")

LEROBOT = "lerobot==0.4.4"
CLIPS = ("dataset-2_walk_active_001", "dataset-2_raise-up-both-hands_active_001",
         "dataset-2_walk-turn-left_normal_001")
FRAMES = 30  # 1 s of each bandai2 clip (30 fps)
G1_ROOT = ["root_x", "root_y", "root_z", "root_qw", "root_qx", "root_qy", "root_qz"]

# Runs in the lerobot venv: each dataset folder given loaded with LeRobotDataset, offline, every
# frame read through __getitem__; written out as NPZ (no pickle) + JSON for the test to compare.
CHECK_PY = r'''
import json, sys
from pathlib import Path
import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

out = Path(sys.argv[1])
report = {}
for i, root in enumerate(sys.argv[2:]):
    ds = LeRobotDataset("local/retargetkit-test", root=root)
    items = [ds[k] for k in range(len(ds))]
    arrays = {key: torch.stack([it[key] for it in items]).numpy()
              for key in ("observation.state", "action", "timestamp", "frame_index", "episode_index", "index",
                          "task_index")}
    np.savez(out / f"ds{i}.npz", **arrays)
    eps = ds.meta.episodes
    # a policy's view: the state now and one frame ahead, padded at the episode's end
    ahead = LeRobotDataset("local/retargetkit-test", root=root,
                           delta_timestamps={"observation.state": [0.0, 1.0 / ds.fps]})
    last = ahead[int(eps[0]["dataset_to_index"]) - 1]
    batch = next(iter(torch.utils.data.DataLoader(ahead, batch_size=4, shuffle=False)))
    report[root] = {
        "len": len(ds), "num_episodes": ds.num_episodes, "fps": ds.fps, "robot_type": ds.meta.robot_type,
        "features": {k: {"dtype": v["dtype"], "shape": list(v["shape"]), "names": v["names"]}
                     for k, v in ds.features.items()},
        "tasks": [it["task"] for it in items],
        "episodes": [dict(eps[e]) for e in range(len(eps))],  # LeRobot's columns and ours, less the stats
        "stats_mean": ds.meta.stats["observation.state"]["mean"].tolist(),
        "stats_count": ds.meta.stats["observation.state"]["count"].tolist(),
        "last_pad": last["observation.state_is_pad"].tolist(),
        "batch_shape": list(batch["observation.state"].shape),
    }
(out / "report.json").write_text(json.dumps(report))
'''


def _cache_dir() -> Path:
    base = os.environ.get("RETARGETKIT_TEST_CACHE") or Path.home() / ".cache" / "retargetkit-tests"
    return Path(base)


@pytest.fixture(scope="session")
def lerobot_python() -> Path:
    """A python with lerobot installed: ``RETARGETKIT_LEROBOT_PYTHON``, else a venv built once under the
    cache (moved into place only when the install succeeded)."""
    given = os.environ.get("RETARGETKIT_LEROBOT_PYTHON")
    if given:
        return Path(given)
    venv = _cache_dir() / f"venv-{LEROBOT.replace('==', '-')}"
    python = venv / "bin" / "python"
    venv.parent.mkdir(parents=True, exist_ok=True)
    with open(venv.with_name(venv.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another test session building it: wait for it
        if not python.is_file():
            _build_venv(venv)
    return python


def _build_venv(venv: Path) -> None:
    """``pip install lerobot`` into a fresh venv at ``venv`` (built beside it, moved in when complete);
    skips the test when pip cannot install it."""
    partial = venv.with_name(venv.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "venv", str(partial)], check=True, capture_output=True, timeout=300)
    try:
        r = subprocess.run([str(partial / "bin" / "python"), "-m", "pip", "install", "-q", "--disable-pip-version-check",
                            "--retries", "1", "--timeout", "30", LEROBOT], capture_output=True, text=True, timeout=2400)
        why = None if r.returncode == 0 else (r.stderr.strip().splitlines() or ["?"])[-1]
    except subprocess.TimeoutExpired:
        why = "pip took more than 40 minutes"
    if why is not None:
        shutil.rmtree(partial, ignore_errors=True)
        pytest.skip(f"cannot build a venv with {LEROBOT} to load the dataset back (offline?): {why}")
    os.replace(partial, venv)  # (its bin/ scripts still name the old folder: only bin/python is used)
    (venv / "retargetkit-build-seconds.txt").write_text(f"{time.monotonic() - t0:.0f}\n")


def load_back(python: Path, folders: list[Path], work: Path) -> tuple[dict, list[dict]]:
    """Every dataset folder loaded by LeRobotDataset (offline) in the lerobot venv: the report and the arrays."""
    work.mkdir(parents=True, exist_ok=True)
    (work / "check.py").write_text(CHECK_PY)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env.update(HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", HF_HOME=str(work / "hf"), WANDB_MODE="disabled")
    r = subprocess.run([str(python), str(work / "check.py"), str(work), *map(str, folders)], capture_output=True,
                       text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads((work / "report.json").read_text())
    return report, [dict(np.load(work / f"ds{i}.npz")) for i in range(len(folders))]


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """``joints.csv`` read with numpy only: the header and the rows."""
    header = path.read_text().splitlines()[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def expected_state(csv: Path, names: list[str]) -> np.ndarray:
    """The csv's columns in the dataset's state order (float64, as written)."""
    header, rows = read_csv(csv)
    return rows[:, [header.index(n) for n in names]]


@pytest.fixture(scope="module")
def g1_batch(tmp_path_factory) -> Path:
    """3 bandai2 clips, 1 s each, retargeted onto the whole G1 (a floating base) with mink, exported."""
    from retargetkit.formats.bvh import read_bvh, write_bvh

    src = shared_path("data", "human", "bandai2")
    work = tmp_path_factory.mktemp("lerobot")
    (work / "clips").mkdir()
    for name in CLIPS:
        write_bvh(read_bvh(src / f"{name}.bvh").slice(0, FRAMES), work / "clips" / f"{name}.bvh")
    (work / "batch.yaml").write_text("source: {type: bvh, path: any.bvh}\nrobot: g1\nretargeters: [{type: mink}]\n")
    out = work / "out"
    r = run_cli("batch", str(work / "batch.yaml"), "--inputs", str(work / "clips"), "--out", str(out),
                "--workers", "2", "--export", "lerobot", timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"exported lerobot: {out / 'export' / 'lerobot' / 'mink'}" in r.stdout
    return out


def test_the_batch_export_loads_in_lerobot_and_matches_joints_csv(g1_batch, lerobot_python, tmp_path):
    from retargetkit.robots.bundle import get_robot

    out = g1_batch
    folder = out / "export" / "lerobot" / "mink"
    info = json.loads((folder / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 30 and info["total_episodes"] == 3
    assert sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()) == [
        "data/chunk-000/file-000.parquet", "meta/episodes/chunk-000/file-000.parquet", "meta/info.json",
        "meta/stats.json", "meta/tasks.parquet"]
    report, (arrays,) = load_back(lerobot_python, [folder], tmp_path)
    rep = report[str(folder)]
    robot = get_robot("g1")
    names = G1_ROOT + list(robot.joint_names)
    assert rep["len"] == 3 * FRAMES and rep["num_episodes"] == 3 and rep["fps"] == 30 and rep["robot_type"] == "g1"
    assert rep["features"]["observation.state"] == {"dtype": "float32", "shape": [36], "names": names}
    assert rep["features"]["action"] == {"dtype": "float32", "shape": [29], "names": list(robot.joint_names)}
    state, action = arrays["observation.state"], arrays["action"]
    assert state.dtype == np.float32 and state.shape == (90, 36) and action.shape == (90, 29)
    assert np.array_equal(arrays["index"], np.arange(90))
    manifest = {row["clip"]: row for row in map(json.loads, (out / "manifest.jsonl").read_text().splitlines())}
    for e, clip in enumerate(sorted(CLIPS)):
        rows = slice(e * FRAMES, (e + 1) * FRAMES)
        want = expected_state(out / clip / "mink" / "joints.csv", names).astype(np.float32)
        got = state[rows]
        assert np.abs(got[:, 7:] - want[:, 7:]).max() <= 1e-6          # joints: float32 of the csv
        assert np.abs(got[:, :3] - want[:, :3]).max() <= 1e-6          # root position
        assert np.abs(got[:, 3:7] - want[:, 3:7]).max() <= 5e-6        # root quaternion (normalised on reading)
        assert np.linalg.norm(got[-1, :2] - got[0, :2]) > 0.05 or "walk" not in clip  # the walks' root travels
        assert np.array_equal(action[rows][:-1], got[1:, 7:]) and np.array_equal(action[rows][-1], got[-1, 7:])
        assert np.array_equal(arrays["frame_index"][rows], np.arange(FRAMES))
        assert np.array_equal(arrays["episode_index"][rows], np.full(FRAMES, e))
        assert np.allclose(arrays["timestamp"][rows], np.arange(FRAMES) / 30.0, atol=1e-6)
        assert rep["tasks"][rows.start:rows.stop] == [clip] * FRAMES
        ep = rep["episodes"][e]
        assert (ep["clip"], ep["retargeter"], ep["tasks"], ep["length"]) == (clip, "mink", [clip], FRAMES)
        assert (ep["dataset_from_index"], ep["dataset_to_index"]) == (rows.start, rows.stop)
        assert ep["source_path"] == manifest[clip]["path"]
        assert json.loads(ep["metrics_json"]) == manifest[clip]["metrics"]["mink"]
    assert np.allclose(rep["stats_mean"], state.astype(np.float64).mean(axis=0), atol=1e-5)
    assert rep["stats_count"] == [90]
    assert rep["last_pad"] == [False, True] and rep["batch_shape"] == [4, 2, 36]


def test_the_run_sink_writes_a_fixed_base_episode(lerobot_python, tmp_path):
    """``retargetkit run`` with the lerobot sink next to the files sink, on g1_upper (a fixed base): one
    episode per retargeter, the joints only, equal to the in-memory result (so to the 6-decimal csv)."""
    from retargetkit.formats.bvh import read_bvh, write_bvh
    from retargetkit.robots.bundle import get_robot

    src = shared_path("data", "human", "bandai2")
    write_bvh(read_bvh(src / f"{CLIPS[1]}.bvh").slice(0, FRAMES), tmp_path / "wave.bvh")
    def pipeline(lerobot_dir: Path) -> Path:
        p = tmp_path / "wave.yaml"
        p.write_text(f"source: {{type: bvh, path: {tmp_path / 'wave.bvh'}}}\nrobot: g1_upper\n"
                     f"retargeters: [{{type: mink}}]\nsinks: [{{type: files, dir: {tmp_path / 'out'}}}, "
                     f"{{type: lerobot, dir: {lerobot_dir}, task: wave}}]\n")
        return p

    (tmp_path / "blocked").write_text("a file in the way\n")
    r = run_cli("run", str(pipeline(tmp_path / "blocked" / "lerobot")), "--quiet", timeout=300)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith(f"error: {tmp_path / 'blocked' / 'lerobot'}: cannot write the LeRobot dataset there")
    assert not (tmp_path / "out" / "mink").exists()  # it failed before retargeting: no result anywhere
    r = run_cli("run", str(pipeline(tmp_path / "lerobot")), "--quiet", timeout=300)
    assert r.returncode == 0, r.stderr
    folder = tmp_path / "lerobot" / "mink"
    report, (arrays,) = load_back(lerobot_python, [folder], tmp_path / "check")
    rep = report[str(folder)]
    joints = list(get_robot("g1_upper").joint_names)
    assert rep["features"]["observation.state"]["names"] == joints and rep["num_episodes"] == 1
    assert rep["tasks"] == ["wave"] * FRAMES and rep["episodes"][0]["retargeter"] == "mink"
    want = expected_state(tmp_path / "out" / "mink" / "joints.csv", joints)
    assert np.all(np.abs(arrays["observation.state"] - want) <= 1e-6 + 1e-7 * np.abs(want))
    assert np.array_equal(arrays["action"][:-1], arrays["observation.state"][1:])
    metrics = json.loads((tmp_path / "out" / "mink" / "metrics.json").read_text())
    assert json.loads(rep["episodes"][0]["metrics_json"])["joint_limit_violations"] == metrics["joint_limit_violations"]


def test_an_unwritable_export_folder_is_one_line_and_writes_nothing(g1_batch, tmp_path):
    """The export's place blocked (``OUT/export`` a file: root writes into read-only folders): one line, exit 2,
    nothing written. A rerun with the place free replaces the dataset whole and leaves no temporary folder."""
    out = tmp_path / "out"
    shutil.copytree(g1_batch, out, ignore=shutil.ignore_patterns("export"))
    (out / "export").write_text("in the way\n")
    pipeline = g1_batch.parent / "batch.yaml"
    clips = g1_batch.parent / "clips"
    r = run_cli("batch", str(pipeline), "--inputs", str(clips), "--out", str(out), "--export", "lerobot", timeout=300)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith(f"error: {out / 'export' / 'lerobot' / 'mink'}: cannot write the LeRobot dataset there")
    assert "Traceback" not in r.stderr and "3 already done" in r.stdout
    assert (out / "export").read_text() == "in the way\n"
    (out / "export").unlink()
    (out / "export" / "lerobot" / "mink").mkdir(parents=True)
    (out / "export" / "lerobot" / "mink" / "stale.txt").write_text("an older export\n")
    r = run_cli("batch", str(pipeline), "--inputs", str(clips), "--out", str(out), "--export", "lerobot", timeout=300)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (out / "export" / "lerobot").iterdir()) == ["mink"]
    assert not (out / "export" / "lerobot" / "mink" / "stale.txt").exists()
    assert ((out / "export" / "lerobot" / "mink" / "data" / "chunk-000" / "file-000.parquet").read_bytes()
            == (g1_batch / "export" / "lerobot" / "mink" / "data" / "chunk-000" / "file-000.parquet").read_bytes())


def test_clips_at_two_rates_are_refused_before_anything_is_written(tmp_path):
    """A LeRobot dataset has one frame rate: clips at 30 and 50 frames/s are one line naming both."""
    from retargetkit.formats.bvh import read_bvh, write_bvh

    demo = Path(__file__).resolve().parents[1] / "retargetkit" / "data" / "demo.bvh"
    (tmp_path / "clips").mkdir()
    m = read_bvh(demo)
    write_bvh(m.slice(0, 10), tmp_path / "clips" / "a50.bvh")
    write_bvh(dataclasses.replace(m.slice(0, 10), fps=30.0), tmp_path / "clips" / "b30.bvh")
    (tmp_path / "p.yaml").write_text("source: {type: bvh, path: any.bvh}\nrobot: torobo\nretargeters: [{type: mink}]\n")
    r = run_cli("batch", str(tmp_path / "p.yaml"), "--inputs", str(tmp_path / "clips"), "--out", str(tmp_path / "out"),
                "--export", "lerobot", timeout=300)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert "clip 'b30' is at 30 frames/s but 'a50' at 50" in r.stderr
    assert not (tmp_path / "out" / "export" / "lerobot").exists()


def test_a_library_over_several_data_files_and_chunks_loads_in_lerobot(lerobot_python, tmp_path, monkeypatch):
    """Episodes spread over data files and chunk folders (the file size and chunk size made tiny), some
    sharing a task: LeRobotDataset finds each episode's frames and task."""
    import retargetkit_lerobot.dataset as lrd

    monkeypatch.setattr(lrd, "DATA_FILE_SIZE_IN_MB", 1e-4)  # one episode per file
    monkeypatch.setattr(lrd, "CHUNKS_SIZE", 2)              # two files per chunk folder
    rng = np.random.default_rng(7)
    layout = lrd.DatasetLayout(fps=50, state_names=["a", "b", "c"], action_names=["c", "a"], robot_type="toy")
    episodes = [lrd.Episode(rng.normal(size=(n, 3)), task=f"task{i % 2}", metadata={"clip": f"c{i}"})
                for i, n in enumerate((4, 7, 1, 5, 3))]
    folder = lrd.write_dataset(tmp_path / "toy", layout, episodes)
    files = sorted(p.relative_to(folder / "data").as_posix() for p in (folder / "data").rglob("*.parquet"))
    assert files == ["chunk-000/file-000.parquet", "chunk-000/file-001.parquet", "chunk-001/file-000.parquet",
                     "chunk-001/file-001.parquet", "chunk-002/file-000.parquet"]
    report, (arrays,) = load_back(lerobot_python, [folder], tmp_path / "check")
    rep = report[str(folder)]
    assert rep["len"] == 20 and rep["num_episodes"] == 5 and rep["fps"] == 50
    state = np.concatenate([e.state for e in episodes]).astype(np.float32)
    assert np.array_equal(arrays["observation.state"], state)
    starts = np.cumsum([0] + [e.length for e in episodes])
    for i, e in enumerate(episodes):
        rows = slice(starts[i], starts[i + 1])
        nxt = np.concatenate([e.state[1:], e.state[-1:]]).astype(np.float32)[:, [2, 0]]
        assert np.array_equal(arrays["action"][rows], nxt)
        assert rep["tasks"][rows] == [e.task] * e.length and rep["episodes"][i]["clip"] == f"c{i}"
    assert np.array_equal(arrays["task_index"], np.repeat([0, 1, 0, 1, 0], [4, 7, 1, 5, 3]))
