"""Multi-process GAN training: a real 2-process CPU run (gloo) launched by torchrun on tiny files.

``python -m torch.distributed.run --standalone --nproc_per_node=2 -m retargetkit.cli train CONFIG.yaml``
on a tiny Bandai-like human BVH folder, a tiny robot motion set (``*/*/joints.csv``), a split and a
config; then ``--resume`` with a time limit that stops both ranks together.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
dist = pytest.importorskip("torch.distributed")
if not (dist.is_available() and dist.is_gloo_available()):  # pragma: no cover
    pytest.skip("torch.distributed with gloo is not available", allow_module_level=True)

from retargetkit.kinematics import rotations as rot  # noqa: E402
from retargetkit.kinematics.motion import Motion  # noqa: E402
from retargetkit.kinematics.skeleton import Skeleton  # noqa: E402
from conftest import load_robot  # noqa: E402
from test_gan import bandai_like, tpose_reference  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def bandai_full() -> Skeleton:
    """:func:`bandai_like` with the feet and toes, so that it fits the ``bandai`` profile when read back."""
    sk = bandai_like()
    names, parents, offsets = list(sk.names), list(sk.parents), [*sk.offsets]
    for side, s in (("L", 1), ("R", -1)):
        names += [f"Foot_{side}", f"Toes_{side}"]
        parents += [names.index(f"LowerLeg_{side}"), len(names) - 2]
        offsets += [np.array([s * 40.0, 0, 0]), np.array([s * 5.0, 0, 12.0])]
    return Skeleton(tuple(names), tuple(parents), np.array(offsets), sk.units, dict(sk.roles),
                    dict(sk.end_effectors), tuple(sk.spine_chain))


def _write_tiny_files(tmp: Path) -> Path:
    """Human BVH clips, robot joints.csv clips, a split and a config; returns the config path."""
    from retargetkit.formats.bvh import write_bvh
    from retargetkit.trajectory import JointTrajectory
    from retargetkit.formats.runfolder import write_joints_csv
    from retargetkit_gan.robot_data import random_joint_motion

    robot = load_robot("torobo")
    rng = np.random.default_rng(0)
    sk = bandai_full()
    base = tpose_reference(sk, noise=0.05).rotations[0]  # (J, 4) local rotations near a T-pose
    T = 80
    names = [f"clip{i}.bvh" for i in range(4)]
    for i, n in enumerate(names):
        t = np.arange(T)[:, None] / 30.0
        ang = 0.3 * np.sin(2 * np.pi * (0.3 + rng.random(sk.n_joints)) * t + rng.random(sk.n_joints) * 6)
        if i == 0:
            ang = ang * np.minimum(1.0, t / 0.5)  # the reference clip starts at the T-pose
        ax = rng.normal(size=(sk.n_joints, 3))
        ax /= np.linalg.norm(ax, axis=-1, keepdims=True)
        q = rot.multiply(base[None], rot.from_axis_angle(ax[None], ang))
        write_bvh(Motion(sk, q, np.zeros((T, 3)), 30.0), tmp / "human" / n)
    (tmp / "split.json").write_text(json.dumps({"human_train": names[:3], "eval": names[3:], "robot_source": []}))
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    for i in range(2):
        qr = random_joint_motion(lo, hi, robot.velocity_limits, robot.home, T, 30.0, rng)
        d = tmp / "robot_data" / "random" / f"r{i}"
        d.mkdir(parents=True)
        write_joints_csv(d / "joints.csv", JointTrajectory(tuple(robot.joint_names), np.arange(T) / 30.0, qr))
    cfg = f"""
name: ddp_tiny
run_dir: {tmp / 'run'}
robot: torobo
human: {{dir: {tmp / 'human'}, profile: bandai, split: {tmp / 'split.json'}}}
robot_data: {tmp / 'robot_data'}
cache_dir: {tmp / 'cache'}
loss: {{limits: 100.0, rec3_on_retargeted: true, cycle: 2000.0}}
train: {{steps: 4, batch: 4, lr: 1.0e-3, seed: 0, history: 4, threads: 1, device: cpu}}
validate: {{every: 4, clips: 1}}
checkpoint: {{every: 2, keep: 2}}
log: {{every: 2}}
"""
    p = tmp / "train.yaml"
    p.write_text(cfg)
    return p


def _torchrun(cfg: Path, report: Path, *extra: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", MUJOCO_GL="egl", RETARGETKIT_GAN_RANK_REPORT=str(report),
               PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           "-m", "retargetkit.cli", "train", str(cfg), "--quiet", *extra]
    r = subprocess.run(cmd, env=env, cwd=cfg.parent, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"torchrun failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-5000:]}"
    return r


def _reports(report: Path) -> list[dict]:
    reps = [json.loads((report / f"rank{r}.json").read_text()) for r in range(2)]
    assert [x["rank"] for x in reps] == [0, 1] and all(x["world"] == 2 for x in reps)
    return reps


def test_two_process_cpu_training_through_torchrun(tmp_path):
    from retargetkit_gan import checkpoint as ckpt
    from retargetkit_gan.distributed import tensor_digest

    cfg = _write_tiny_files(tmp_path)
    run = tmp_path / "run"

    # -- a fresh 2-process run ------------------------------------------------------
    r = _torchrun(cfg, tmp_path / "report1")
    out = r.stdout + r.stderr
    assert "rank 0/2: finished at step 4" in out and "rank 1/2: finished at step 4" in out
    assert out.count("training ddp_tiny on cpu, 2 processes (gloo), global batch 8") == 1  # rank 0 only
    a, b = _reports(tmp_path / "report1")
    assert a["step"] == b["step"] == 4
    assert a["stats"] == b["stats"]  # normalisation statistics computed independently on each rank
    assert a["G"] == b["G"] and a["D"] == b["D"]  # DDP kept the weights identical
    assert all(math.isfinite(v) for x in (a, b) for v in x["last_losses"].values())
    assert a["last_losses"]["total"] != b["last_losses"]["total"]  # different windows per rank (seed + rank)
    # rank 0's checkpoint holds those weights
    tensors, meta = ckpt.load(run / "checkpoints" / "last.safetensors")
    assert meta["step"] == 4
    assert tensor_digest({k[2:]: v for k, v in tensors.items() if k.startswith("G.")}) == a["G"]
    assert tensor_digest({k[2:]: v for k, v in tensors.items() if k.startswith("D.")}) == a["D"]
    assert sorted(p.name for p in (run / "checkpoints").glob("step_*.safetensors")) == \
        ["step_0000002.safetensors", "step_0000004.safetensors"]
    assert (run / "model.safetensors").is_file() and (run / "config.json").is_file()
    # one writer: one row per logged step, finite losses
    rows = list(csv.DictReader(open(run / "train.csv")))
    assert [int(x["step"]) for x in rows] == [2, 4]
    assert all(math.isfinite(float(x["total"])) for x in rows)
    vrows = list(csv.DictReader(open(run / "val.csv")))
    assert [int(x["step"]) for x in vrows] == [0, 4]

    # -- resume on both ranks; a time limit that rank 0 decides for everyone ------------
    r = _torchrun(cfg, tmp_path / "report2", "--resume", "--set", "train.steps=100", "--set", "train.max_minutes=1e-6")
    out = r.stdout + r.stderr
    assert "resumed at step 4" in out
    a, b = _reports(tmp_path / "report2")
    assert a["step"] == b["step"] == 5  # one step, then both stop together
    assert a["last_losses"]["total"] != b["last_losses"]["total"]  # rank 1 did not resume rank 0's random state
    assert a["G"] == b["G"] and a["D"] == b["D"] and a["stats"] == b["stats"]
    tensors, meta = ckpt.load(run / "checkpoints" / "last.safetensors")
    assert meta["step"] == 5
    assert tensor_digest({k[2:]: v for k, v in tensors.items() if k.startswith("G.")}) == a["G"]
