"""holosoma-retargeting as a peer: run it, feed it our human clips, score any G1 motion with its evaluator.

holosoma-retargeting (PyPI ``holosoma-retargeting`` 0.1.0, Apache-2.0, Amazon FAR; the open code of
OmniRetarget) pins numpy 2.3.5 and needs torch, cvxpy, mujoco, libigl, trimesh, smplx and tyro, so it
lives in a virtual environment of its own. This module never imports it: it runs that venv's Python
(``--holosoma-venv``, else ``$HOLOSOMA_VENV``, else ``/tmp/rk/holosoma-venv``; :func:`ensure_venv`
creates it when missing) with the installed package folder as the working directory, as its README's
commands expect (``demo_data/height_dict.pkl`` and ``models/g1/...`` are opened relative to it).

Its venv needs ``mujoco<4`` (:data:`MUJOCO_PIN`, which its metadata does not say): with MuJoCo 4 the
peer's hinges never move (its own demo included) and its evaluator still scores that 0 penetration,
0 sliding. :func:`ensure_venv` pins and repairs it; :func:`run_peer` flags a result whose hinges
never moved.

Usage::

    python benchmarks/holosoma_peer.py --clips 2 --frames 150      # demo + 2 Bandai clips, table + JSON
    python benchmarks/holosoma_peer.py --no-demo --clips 20 --json out.json

From code (the retargetkit side of ``benchmarks/whole_body.py``)::

    from benchmarks.holosoma_peer import (ensure_venv, write_peer_input, human_positions_for_peer,
                                          run_peer, write_peer_format, evaluate)
    human = human_positions_for_peer(motion, stop=150)        # a retargetkit Motion with roles
    write_peer_input(human, data_dir, "walk_active_001")      # the peer's input (+ contact source)
    run_peer(["walk_active_001"], peer_out, data_dir=data_dir, data_format="lafan")
    write_peer_format(ours_out, "walk_active_001", 30, root_pos, root_quat_wxyz, names, q)
    evaluate(ours_out, data_dir)                              # holosoma's evaluator on our motion

What the peer reads and writes (read from its code, 0.1.0)
------------------------------------------------------------
* Input, ``--task-type robot_only``: world joint positions, metres, z up (after its own loader):
  ``smplh``: ``<task>.pt``, a torch float tensor ``(T, >=325)``: columns 162:318 are the 52 SMPL-H
  joints ``(T, 52, 3)`` (``SMPLH_DEMO_JOINTS``), 318:325 an object pose (x y z qx qy qz qw); its scale
  is ``1.32 / height`` with the height looked up by the task name's subject prefix (``sub3``) in
  ``demo_data/height_dict.pkl``. ``lafan``: ``<task>.npy`` ``(T, 22, 3)`` in LAFAN's joint order,
  Y up: the loader maps ``[x, y, z] -> [x, z, y]``, lowers ``Spine1`` by 6 cm and scales by
  1.27 / 1.7. Frames are taken as they are (no resampling); the output says fps 30.
* Bandai (any retargetkit Motion) goes in as ``lafan`` (:func:`write_peer_input`): the ``.npy`` is
  the only custom input that both its retargeter and its ``robot_only`` evaluator read (its
  ``smplx`` ``.npz`` is not read by the evaluator, and ``.pt`` needs the subject in its pickle).
* Output, ``<save_dir>/<task>.npz``: ``qpos (T, 36)`` = root position (3, m, z up), root quaternion
  (4, **w x y z**, MuJoCo free joint of ``pelvis``), 29 hinges in the MJCF order of
  ``models/g1/g1_29dof.xml`` (:data:`PEER_G1_JOINTS`: the Unitree names); ``human_joints (T, J, 3)``
  (the preprocessed human: floor at the lowest toe, scaled to the robot); ``fps`` (always 30);
  ``cost`` (the last frame's QP cost).
* Evaluator (``evaluation/eval_retargeting.py --data-type robot_only``): reads ``qpos`` and ``cost``
  of every ``*.npz`` in ``--res-dir``; for each, ``<task>.pt`` or ``<task>.npy`` in ``--data-dir``.
  Contact: the human's toe (``L_Toe``/``R_Toe`` or ``Left/RightToeBase``, scaled to the robot) moved
  at most 0.01 m in x-y since the previous frame (the first frame is never in contact; no height
  test). Sliding: the robot toe (body ``*_ankle_roll_sphere_5_link``, the point (0.14, 0, -0.03) m
  in ``*_ankle_roll_link``) moved more than 0.01 m in x-y since the previous frame while its foot
  is in contact: **per frame**, i.e. 0.3 m/s at 30 fps, not 1 cm/s. ``sliding_duration`` = frames
  with either foot sliding / frames with either foot in contact. Penetration: a frame counts when
  any robot geom is more than 0.01 m below the ``ground`` plane (``mj_geomDistance``), its model's
  collision geoms (meshes, foot spheres); ``penetration_max_depths`` is the per-frame depth of those
  frames. No contact precision for ``robot_only`` (that is ``robot_object``: hands within 0.28 m of
  the box; and ``robot_terrain``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import resource
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
HUMAN = SHARED / "data" / "human"

PEER = "holosoma-retargeting"
PEER_VERSION = "0.1.0"
TORCH_PIN = "2.13.0"  # the CPU build this machine keeps on disk; an unpinned torch pulls a CUDA build
#: MuJoCo 4 breaks the peer silently: its retargeter builds the qdot -> qvel map with
#: ``jnt_type[j] in (mjJNT_HINGE, mjJNT_SLIDE)``, which is False for MuJoCo 4's enums, so every hinge
#: column of its Jacobians is zero: the 29 hinges never leave their first value and the robot glides
#: as a rigid statue (the evaluator still says 0 penetration, 0 sliding). 3.3.7 was checked here.
MUJOCO_PIN = "3.3.7"
DEFAULT_VENV = Path("/tmp/rk/holosoma-venv")
PEER_FPS = 30  # the peer's output always says 30 and its thresholds are per frame

#: The peer's G1 hinges, in the order of ``qpos[7:]`` (``models/g1/g1_29dof.xml``): Unitree's names.
PEER_G1_JOINTS = (
    "left_hip_pitch_joint", "left_hip_roll_joint", "left_hip_yaw_joint", "left_knee_joint",
    "left_ankle_pitch_joint", "left_ankle_roll_joint",
    "right_hip_pitch_joint", "right_hip_roll_joint", "right_hip_yaw_joint", "right_knee_joint",
    "right_ankle_pitch_joint", "right_ankle_roll_joint",
    "waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint",
    "left_shoulder_pitch_joint", "left_shoulder_roll_joint", "left_shoulder_yaw_joint", "left_elbow_joint",
    "left_wrist_roll_joint", "left_wrist_pitch_joint", "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint", "right_shoulder_roll_joint", "right_shoulder_yaw_joint", "right_elbow_joint",
    "right_wrist_roll_joint", "right_wrist_pitch_joint", "right_wrist_yaw_joint",
)

#: LAFAN's 22 joints in the order of the peer's ``lafan`` input (``LAFAN_DEMO_JOINTS``), and the
#: retargetkit role each is read from (None: built, see :func:`human_positions_for_peer`).
LAFAN_JOINTS = (
    ("Hips", "pelvis"), ("RightUpLeg", "right_upper_leg"), ("RightLeg", "right_lower_leg"),
    ("RightFoot", "right_foot"), ("RightToeBase", "right_toes"),
    ("LeftUpLeg", "left_upper_leg"), ("LeftLeg", "left_lower_leg"), ("LeftFoot", "left_foot"),
    ("LeftToeBase", "left_toes"),
    ("Spine", None), ("Spine1", None), ("Spine2", "chest"), ("Neck", "neck"), ("Head", "head"),
    ("RightShoulder", "right_shoulder"), ("RightArm", "right_upper_arm"), ("RightForeArm", "right_forearm"),
    ("RightHand", "right_hand"),
    ("LeftShoulder", "left_shoulder"), ("LeftArm", "left_upper_arm"), ("LeftForeArm", "left_forearm"),
    ("LeftHand", "left_hand"),
)
LAFAN_NAMES = tuple(n for n, _ in LAFAN_JOINTS)

# The peer's constants the input encoding has to undo (config_types: data_type.py, robot.py).
PEER_ROBOT_HEIGHT = 1.32          # RobotConfig g1 robot_height: its scale is robot_height / human height
PEER_LAFAN_SCALE = 1.27 / 1.7     # DATA_FORMAT_CONSTANTS["lafan"]["default_scale_factor"]
PEER_LAFAN_SPINE1_DROP = 0.06     # its loader: human_joints[:, Spine1, z] -= 0.06 (before scaling)
G1_PELVIS_ABOVE_HIPS = 0.1027     # g1_29dof.xml: left_hip_pitch_link at z = -0.1027 in pelvis

#: Bandai clips for the side-by-side, locomotion and gestures interleaved (the first N are taken).
CLIPS = (
    "bandai2/dataset-2_walk_active_001.bvh",
    "bandai2/dataset-2_wave-both-hands_normal_001.bvh",
    "bandai2/dataset-2_run_normal_001.bvh",
    "bandai2/dataset-2_raise-up-both-hands_feminine_001.bvh",
    "bandai2/dataset-2_walk-turn-left_normal_001.bvh",
    "bandai2/dataset-2_wave-left-hand_feminine_001.bvh",
    "bandai1/dataset-1_dash_happy_001.bvh",
    "bandai1/dataset-1_bye_normal_001.bvh",
    "bandai2/dataset-2_walk-turn-right_normal_001.bvh",
    "bandai2/dataset-2_raise-up-left-hand_normal_001.bvh",
    "bandai1/dataset-1_walk-back_normal_001.bvh",
    "bandai2/dataset-2_wave-right-hand_active_001.bvh",
    "bandai2/dataset-2_run_active_001.bvh",
    "bandai1/dataset-1_byebye_normal_001.bvh",
    "bandai1/dataset-1_walk-left_normal_001.bvh",
    "bandai2/dataset-2_raise-up-right-hand_normal_001.bvh",
    "bandai1/dataset-1_walk-right_normal_001.bvh",
    "bandai1/dataset-1_respond_normal_001.bvh",
    "bandai2/dataset-2_walk_normal_001.bvh",
    "bandai1/dataset-1_slash_normal_001.bvh",
    "bandai2/dataset-2_walk-turn-left_active_001.bvh",
    "bandai2/dataset-2_wave-both-hands_active_001.bvh",
)
DEMO_TASKS = ("sub3_largebox_003", "sub10_largebox_049")  # demo_data/OMOMO_new, robot_only, smplh


# ----------------------------------------------------------------------------- the venv

def venv_path(path: str | os.PathLike | None = None) -> Path:
    """The peer's venv: ``path``, else ``$HOLOSOMA_VENV``, else :data:`DEFAULT_VENV`."""
    return Path(path or os.environ.get("HOLOSOMA_VENV") or DEFAULT_VENV).absolute()


def _python(venv: Path) -> Path:
    return venv / "bin" / "python"


def peer_versions(venv: str | os.PathLike | None = None) -> dict[str, str] | None:
    """``{package: version}`` of the peer's venv (holosoma-retargeting, mujoco, numpy, torch, cvxpy),
    None when holosoma-retargeting is not importable there."""
    py = _python(venv_path(venv))
    if not py.exists():
        return None
    code = ("import importlib.metadata as m, json, holosoma_retargeting, mujoco; print(json.dumps({p: m.version(p) "
            "for p in ('holosoma-retargeting', 'mujoco', 'numpy', 'torch', 'cvxpy', 'clarabel')}))")
    r = subprocess.run([str(py), "-c", code], capture_output=True, text=True)
    return json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else None


def _installed_version(venv: Path) -> str | None:
    v = peer_versions(venv)
    return v["holosoma-retargeting"] if v else None


def _mujoco_ok(versions: dict | None) -> bool:
    return bool(versions) and int(versions["mujoco"].split(".")[0]) < 4


def ensure_venv(path: str | os.PathLike | None = None, *, quiet: bool = False) -> Path:
    """The peer's venv, created and installed when missing (idempotent; about 2 minutes and 2 GB).

    ``python3 -m venv`` then ``pip install torch==2.13.0 holosoma-retargeting==0.1.0 mujoco==3.3.7``:
    torch is pinned to the CPU build this machine keeps on disk, since an unpinned torch pulls a
    CUDA build of several GB; mujoco below 4 (:data:`MUJOCO_PIN`). A venv that has the peer with
    MuJoCo 4 or later is repaired (MuJoCo 4 removed, the pin installed)."""
    venv = venv_path(path)
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    have = peer_versions(venv)
    if have and _mujoco_ok(have):
        return venv
    if have:
        say(f"{venv} has mujoco {have['mujoco']}, with which holosoma-retargeting's hinges never move: "
            f"installing mujoco=={MUJOCO_PIN} there")
        subprocess.run([str(_python(venv)), "-m", "pip", "uninstall", "-y", "-q", "mujoco", "mujoco-core",
                        "mujoco-studio", "mujoco-studio-wasm"], capture_output=True, text=True)
        r = subprocess.run([str(_python(venv)), "-m", "pip", "install", "-q", f"mujoco=={MUJOCO_PIN}"],
                           capture_output=True, text=True)
        if r.returncode != 0 or not _mujoco_ok(peer_versions(venv)):
            raise RuntimeError(f"installing mujoco=={MUJOCO_PIN} into {venv} failed:\n{r.stderr[-2000:]}")
        return venv
    say(f"holosoma-retargeting is not installed in {venv}: creating its own venv "
        f"(it pins numpy 2.3.5, so never the project's), about 2 minutes and 2 GB ...")
    if not _python(venv).exists():
        base = getattr(sys, "_base_executable", None) or sys.executable
        subprocess.run([base, "-m", "venv", str(venv)], check=True)
    cmd = [str(_python(venv)), "-m", "pip", "install", "-q", f"torch=={TORCH_PIN}", f"{PEER}=={PEER_VERSION}",
           f"mujoco=={MUJOCO_PIN}"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or not _mujoco_ok(peer_versions(venv)):
        raise RuntimeError(f"installing {PEER} into {venv} failed ({' '.join(cmd)}):\n{r.stdout[-2000:]}"
                           f"{r.stderr[-2000:]}")
    say(f"installed {PEER} {_installed_version(venv)} in {time.perf_counter() - t0:.0f} s")
    return venv


_PKG: dict[Path, Path] = {}
_CHECKED: set[Path] = set()


def _require_mujoco(venv: Path) -> None:
    if venv in _CHECKED:
        return
    have = peer_versions(venv)
    if not _mujoco_ok(have):
        raise RuntimeError(f"{venv} has mujoco {have and have['mujoco']}: holosoma-retargeting needs mujoco < 4 "
                           f"(its hinges never move with 4.x); run ensure_venv({str(venv)!r}) to repair it")
    _CHECKED.add(venv)


def package_dir(venv: str | os.PathLike | None = None) -> Path:
    """The installed ``holosoma_retargeting`` folder (where its README's commands run)."""
    v = venv_path(venv)
    if v not in _PKG:
        r = subprocess.run([str(_python(v)), "-c", "import holosoma_retargeting, os; "
                            "print(os.path.dirname(holosoma_retargeting.__file__))"],
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"no holosoma_retargeting in {v} (run ensure_venv): {r.stderr.strip()[-500:]}")
        _PKG[v] = Path(r.stdout.strip())
    return _PKG[v]


def demo_data_dir(venv: str | os.PathLike | None = None) -> Path:
    """The peer's OMOMO demo sequences (``robot_only``, ``smplh``)."""
    return package_dir(venv) / "demo_data" / "OMOMO_new"


def demo_scales(tasks: Iterable[str], venv: str | os.PathLike | None = None) -> dict[str, float]:
    """The peer's own human-to-robot scale of each demo task, ``1.32 / height`` with the subject's
    height from its ``demo_data/height_dict.pkl`` (a pickle: read by the peer's Python, in its own
    venv, as its loader does; nothing of it is loaded here)."""
    tasks = list(tasks)
    code = ("import json, pickle, sys; d = pickle.load(open('demo_data/height_dict.pkl', 'rb')); "
            "print(json.dumps({t: 1.32 / float(d[t.split('_')[0]]) for t in sys.argv[1:]}))")
    r = subprocess.run([str(_python(venv_path(venv))), "-c", code, *tasks], cwd=package_dir(venv),
                       capture_output=True, text=True, check=True, env=_env(1))
    return {t: float(v) for t, v in json.loads(r.stdout).items()}


def _env(threads: int) -> dict:
    env = dict(os.environ)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
                "VECLIB_MAXIMUM_THREADS", "BLIS_NUM_THREADS"):
        env[var] = str(threads)
    env["PYTHONUNBUFFERED"] = "1"
    env.pop("PYTHONPATH", None)  # nothing of the project's environment leaks into the peer's
    env.pop("VIRTUAL_ENV", None)
    return env


def peer_model_joints(venv: str | os.PathLike | None = None) -> list[str]:
    """The hinge names of the peer's G1 model, read through its own MuJoCo (a check of
    :data:`PEER_G1_JOINTS`)."""
    code = ("import mujoco; m = mujoco.MjModel.from_xml_path('models/g1/g1_29dof.xml'); "
            "print('\\n'.join(m.joint(i).name for i in range(1, m.njnt)))")
    r = subprocess.run([str(_python(venv_path(venv))), "-c", code], cwd=package_dir(venv), capture_output=True,
                       text=True, check=True)
    return r.stdout.split()


# ----------------------------------------------------------------------------- running the peer

_TQDM = re.compile(r"(\d+)/(\d+) \[(\d+:)?(\d+):(\d+)<")


def _loop_seconds(log: str) -> float | None:
    """The retargeting loop's time from tqdm's last progress line (``196/196 [01:05<00:00, ...]``)."""
    best = None
    for m in _TQDM.finditer(log):
        if m.group(1) == m.group(2):
            h = int(m.group(3)[:-1]) if m.group(3) else 0
            best = 3600 * h + 60 * int(m.group(4)) + int(m.group(5))
    return None if best is None else float(best)


def run_peer(tasks: Iterable[str | os.PathLike], out_dir: str | os.PathLike, *,
             data_dir: str | os.PathLike | None = None, data_format: str | None = None,
             venv: str | os.PathLike | None = None, threads: int = 1, nice: int = 0,
             extra_args: Sequence[str] = (), ground_range: tuple[float, float] | None = None,
             ground_size: int | None = None,
             timeout: float | None = None, verbose: bool = True) -> dict[str, dict]:
    """Run ``examples/robot_retarget.py --task-type robot_only`` on each task; ``{task: timings}``.

    ``tasks``: task names in ``data_dir`` (default: the peer's OMOMO demo folder), or paths of input
    files (``.pt``: ``smplh``; ``.npy``: ``lafan``). The data format is inferred from the files
    unless given. ``lafan`` inputs get ``--task-config.ground-range -10 10`` (the README's setting for
    LAFAN and AMASS, whose clips travel further than the default 1 m ground patch) unless
    ``ground_range`` says otherwise. Each run writes ``<out_dir>/<task>.npz`` and ``<task>.log``.

    Timings: ``wall_s`` (the whole process: imports, model load, the loop, the save), ``loop_s``
    (tqdm's loop time, whole seconds), ``frames``, ``frames_per_s`` and ``ms_per_frame`` (from the
    loop), ``cpu_s`` and ``cpu_ms_per_frame`` (the process's user + system CPU time, start-up
    included: what a loaded machine does not inflate), one thread (``threads``) per process."""
    v = venv_path(venv)
    pkg = package_dir(v)
    _require_mujoco(v)
    out = Path(out_dir).absolute()
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for t in tasks:
        p = Path(t)
        if p.suffix in (".pt", ".npy"):
            name, ddir = p.stem, p.absolute().parent
            fmt = data_format or ("smplh" if p.suffix == ".pt" else "lafan")
        else:
            name = str(t)
            ddir = Path(data_dir).absolute() if data_dir else demo_data_dir(v)
            fmt = data_format or ("smplh" if (ddir / f"{name}.pt").exists() else "lafan")
        cmd = [str(_python(v)), "examples/robot_retarget.py", "--data_path", str(ddir), "--task-type",
               "robot_only", "--task-name", name, "--data_format", fmt, "--save_dir", str(out)]
        gr = ground_range if ground_range is not None else ((-10.0, 10.0) if fmt != "smplh" else None)
        gs = ground_size
        if gr is not None:
            cmd += ["--task-config.ground-range", str(gr[0]), str(gr[1])]
        if gs is not None:
            cmd += ["--task-config.ground-size", str(int(gs))]
        cmd += list(extra_args)
        if nice:
            cmd = ["nice", "-n", str(nice)] + cmd
        t0, c0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
        r = subprocess.run(cmd, cwd=pkg, env=_env(threads), capture_output=True, text=True, timeout=timeout)
        wall = time.perf_counter() - t0
        c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
        log = r.stdout + r.stderr
        (out / f"{name}.log").write_text(" ".join(cmd) + "\n" + log)
        npz = out / f"{name}.npz"
        if r.returncode != 0 or not npz.exists():
            tail = log.strip().splitlines()[-3:]
            results[name] = {"ok": False, "error": " | ".join(tail), "wall_s": wall, "log": str(out / f"{name}.log")}
            if verbose:
                print(f"  peer {name}: FAILED ({results[name]['error'][-200:]})", file=sys.stderr)
            continue
        with np.load(npz) as d:
            frames = int(d["qpos"].shape[0])
            moved = float(np.ptp(d["qpos"][:, 7:], axis=0).max()) if frames > 1 else 0.0
        loop = _loop_seconds(log)
        per = loop if loop else wall
        results[name] = {"ok": True, "frames": frames, "wall_s": round(wall, 2), "loop_s": loop,
                         "cpu_s": round(cpu, 2), "cpu_ms_per_frame": round(1e3 * cpu / frames, 1),
                         "frames_per_s": round(frames / per, 3), "ms_per_frame": round(1e3 * per / frames, 1),
                         "data_format": fmt, "npz": str(npz), "hinge_range_max_rad": round(moved, 4),
                         "cmd": cmd}
        if frames > 10 and moved < 1e-6:
            results[name]["warning"] = "no hinge moved: the peer's Jacobians lost their hinge columns (MuJoCo 4?)"
        if verbose:
            print(f"  peer {name}: {frames} frames, {wall:.0f} s wall, {frames / per:.2f} frames/s", file=sys.stderr)
    return results


# ----------------------------------------------------------------------------- our motion in its format

def _nlerp_resample(x: np.ndarray, src_fps: float, dst_fps: float, quat: bool = False) -> np.ndarray:
    n = max(1, int(math.floor((len(x) - 1) / src_fps * dst_fps + 1e-6)) + 1)
    pos = np.arange(n) / dst_fps * src_fps
    i0 = np.clip(np.floor(pos).astype(int), 0, len(x) - 1)
    i1 = np.clip(i0 + 1, 0, len(x) - 1)
    a = (pos - i0)[:, None]
    b = x[i1]
    if quat:
        b = np.where(np.sum(x[i0] * b, axis=1, keepdims=True) < 0, -b, b)
    y = x[i0] * (1 - a) + b * a
    return y / np.linalg.norm(y, axis=1, keepdims=True) if quat else y


def write_peer_format(out_dir: str | os.PathLike, task_name: str, fps: float, root_pos, root_quat,
                      joint_names: Sequence[str], q, *, quat_order: str = "wxyz",
                      cost: float = float("nan"), start: int = 0, stop: int | None = None) -> Path:
    """Write a floating-base G1 motion as the peer's result file, ``<out_dir>/<task_name>.npz``.

    ``root_pos (T, 3)`` m and ``root_quat (T, 4)`` (``quat_order`` ``wxyz`` or ``xyzw``) are the pose
    of the ``pelvis`` body in a z-up world whose floor is z = 0; ``q (T, N)`` the hinges named by
    ``joint_names`` (Unitree names; they are put in the peer's order, :data:`PEER_G1_JOINTS`, by
    name; extra names are dropped). A motion not at 30 fps is resampled to 30 (lerp, nlerp), since
    the evaluator's thresholds are per frame; frame i must be the human's frame i of the peer's
    input for ``task_name`` (same start, at most as many frames: ``start``/``stop`` cut the motion,
    in 30 fps frames, e.g. to the ``start`` and ``frames`` its input's ``.json`` records). Keys: ``qpos (T, 36)``
    (root xyz, quaternion w x y z, 29 hinges), ``fps`` (30), ``cost`` (not ours: NaN by default),
    ``joint_names``: what the evaluator reads, and the order."""
    root_pos = np.asarray(root_pos, dtype=np.float64)
    root_quat = np.asarray(root_quat, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    T = len(q)
    if root_pos.shape != (T, 3) or root_quat.shape != (T, 4) or q.ndim != 2 or q.shape[1] != len(joint_names):
        raise ValueError(f"expected root_pos (T, 3), root_quat (T, 4), q (T, {len(joint_names)}); got "
                         f"{root_pos.shape}, {root_quat.shape}, {q.shape}")
    if quat_order not in ("wxyz", "xyzw"):
        raise ValueError(f"quat_order must be 'wxyz' or 'xyzw', got {quat_order!r}")
    if quat_order == "xyzw":
        root_quat = root_quat[:, [3, 0, 1, 2]]
    norm = np.linalg.norm(root_quat, axis=1, keepdims=True)
    if np.any(norm < 1e-6) or not np.all(np.isfinite(root_quat)):
        raise ValueError("root_quat has zero or non-finite rows")
    root_quat = root_quat / norm
    index = {n: i for i, n in enumerate(joint_names)}
    missing = [n for n in PEER_G1_JOINTS if n not in index]
    if missing:
        raise ValueError(f"joint_names lacks the peer's G1 hinges {', '.join(missing)} (it needs all 29, "
                         f"Unitree names)")
    hinges = q[:, [index[n] for n in PEER_G1_JOINTS]]
    if abs(fps - PEER_FPS) > 1e-3 * PEER_FPS:
        root_pos = _nlerp_resample(root_pos, fps, PEER_FPS)
        root_quat = _nlerp_resample(root_quat, fps, PEER_FPS, quat=True)
        hinges = _nlerp_resample(hinges, fps, PEER_FPS)
    qpos = np.concatenate([root_pos, root_quat, hinges], axis=1)[start:stop]
    if len(qpos) < 2:
        raise ValueError(f"{len(qpos)} frames left after start={start}, stop={stop}")
    if not np.all(np.isfinite(qpos)):
        raise ValueError("the motion has non-finite values")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{task_name}.npz"
    np.savez(path, qpos=qpos, fps=np.int64(PEER_FPS), cost=np.float64(cost),
             joint_names=np.array(PEER_G1_JOINTS))
    return path


# ----------------------------------------------------------------------------- the evaluator

_DRIVER = r"""
import importlib.util, json, sys
from dataclasses import asdict
import numpy as np
spec = importlib.util.spec_from_file_location("eval_retargeting", "evaluation/eval_retargeting.py")
ev = importlib.util.module_from_spec(spec)
sys.modules["eval_retargeting"] = ev
spec.loader.exec_module(ev)
a = json.loads(sys.argv[1])
robot_cfg = ev.RobotConfig(robot_type=a["robot"])
motion_cfg = ev.MotionDataConfig(data_format=a["data_format"], robot_type=a["robot"])
seen = {}
_slide = ev.RetargetingEvaluator.detect_foot_sliding
def detect_foot_sliding(self, q, contact_sequences):  # unchanged; also counts the contact frames
    l = np.array([c["L_Toe"] for c in contact_sequences], dtype=bool)
    r = np.array([c["R_Toe"] for c in contact_sequences], dtype=bool)
    seen.update(contact_frames=int(np.sum(l | r)), contact_left=int(l.sum()), contact_right=int(r.sum()),
                human_frames=len(contact_sequences))
    return _slide(self, q, contact_sequences)
ev.RetargetingEvaluator.detect_foot_sliding = detect_foot_sliding
names, files = ev.get_task_names(a["res_dir"], a["data_type"])
out = {}
for name, f in zip(names, files):
    seen.clear()
    _, res = ev._evaluate_single_task(name, f, a["data_dir"], asdict(robot_cfg), asdict(motion_cfg),
                                      a["object_name"], a["data_type"])
    if res is None:
        out[name] = None
        continue
    row = {}
    for k, v in res.items():
        row[k] = [float(x) for x in np.asarray(v).ravel()] if "max" in k else float(v)
    row["frames"] = int(np.load(f, allow_pickle=True)["qpos"].shape[0])
    row.update(seen)
    out[name] = row
print("@@JSON@@" + json.dumps(out))
"""

_OBJECT = {"robot_only": "ground", "robot_object": "largebox", "robot_terrain": "multi_boxes"}


def _infer_format(data_dir: Path) -> str:
    if any(data_dir.glob("*.pt")):
        return "smplh"
    if any(data_dir.glob("*.npy")):
        return "lafan"
    raise FileNotFoundError(f"no .pt or .npy peer inputs in {data_dir}")


def evaluate(res_dir: str | os.PathLike, data_dir: str | os.PathLike | None = None,
             data_type: str = "robot_only", *, data_format: str | None = None,
             venv: str | os.PathLike | None = None, threads: int = 1) -> dict:
    """Score every ``<res_dir>/*.npz`` with holosoma's own evaluator; per task and summarised.

    ``data_dir``: where the human inputs (``<task>.pt`` / ``<task>.npy``) are, from which the
    evaluator takes the contacts (default: the peer's OMOMO demo folder); its data format is
    inferred (``.pt``: ``smplh``, ``.npy``: ``lafan``). The evaluator's own functions do the work
    (``get_task_names``, ``_evaluate_single_task``, as its ``main`` calls them), one task at a time,
    from a driver that also counts the contact frames. Per task: ``penetration_fraction``,
    ``penetration_frames``, ``penetration_max_depth_m`` (the deepest frame), ``sliding_fraction``,
    ``sliding_frames``, ``contact_frames``, ``sliding_max_m_per_frame``, ``opt_cost``,
    ``contact_preservation`` (``robot_object`` only), ``frames``. ``summary``: holosoma's own
    aggregation (the mean of each task's fraction; the depth and sliding means over all flagged
    frames of all tasks, as its ``main`` prints them) plus the totals."""
    v = venv_path(venv)
    pkg = package_dir(v)
    _require_mujoco(v)
    ddir = Path(data_dir).absolute() if data_dir else demo_data_dir(v)
    fmt = data_format or _infer_format(ddir)
    args = {"res_dir": str(Path(res_dir).absolute()), "data_dir": str(ddir), "data_type": data_type,
            "data_format": fmt, "robot": "g1", "object_name": _OBJECT[data_type]}
    for f in Path(res_dir).glob("*.npz"):
        src = ddir / f"{f.stem}.npy"
        if src.exists():
            with np.load(f, allow_pickle=False) as d:
                n_res = len(d["qpos"])
            n_src = len(np.load(src, mmap_mode="r"))
            if n_res > n_src:
                raise ValueError(f"{f} has {n_res} frames, its human input {src} only {n_src}: the evaluator "
                                 f"needs frame i of both to be the same instant")
    r = subprocess.run([str(_python(v)), "-c", _DRIVER, json.dumps(args)], cwd=pkg, env=_env(threads),
                       capture_output=True, text=True)
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("@@JSON@@")), None)
    if r.returncode != 0 or line is None:
        raise RuntimeError(f"holosoma's evaluator failed on {res_dir}: {(r.stdout + r.stderr).strip()[-1500:]}")
    raw = json.loads(line[len("@@JSON@@"):])
    tasks = {}
    for name, res in raw.items():
        if res is None:
            tasks[name] = None
            continue
        depths, slides = res.get("penetration_max_depths", []), res.get("max_toe_sliding_velocities", [])
        row = {
            "frames": res["frames"],
            "penetration_fraction": res["penetration_duration"],
            "penetration_frames": len(depths),
            "penetration_max_depth_m": max(depths) if depths else 0.0,
            "sliding_fraction": res["sliding_duration"],
            "sliding_frames": len(slides),
            "contact_frames": res.get("contact_frames"),
            "sliding_max_m_per_frame": max(slides) if slides else 0.0,
            "opt_cost": res.get("opt_cost"),
            "raw": res,
        }
        if "contact_preservation" in res:
            row["contact_preservation"] = res["contact_preservation"]
        tasks[name] = row
    ok = [t for t in tasks.values() if t]
    all_depths = [d for t in ok for d in t["raw"]["penetration_max_depths"]]
    all_slides = [s for t in ok for s in t["raw"]["max_toe_sliding_velocities"]]
    mean = lambda xs: float(np.mean(xs)) if len(xs) else 0.0  # noqa: E731
    summary = {
        "tasks": len(ok),
        "penetration_fraction_mean": mean([t["penetration_fraction"] for t in ok]),
        "penetration_max_depths_mean_m": mean(all_depths),
        "penetration_max_depth_m": max(all_depths) if all_depths else 0.0,
        "sliding_fraction_mean": mean([t["sliding_fraction"] for t in ok]),
        "max_toe_sliding_mean_m_per_frame": mean(all_slides),
        "frames": sum(t["frames"] for t in ok),
        "penetration_frames": sum(t["penetration_frames"] for t in ok),
        "sliding_frames": sum(t["sliding_frames"] for t in ok),
        "contact_frames": sum(t["contact_frames"] or 0 for t in ok),
    }
    if ok and all("contact_preservation" in t for t in ok):
        summary["contact_preservation_mean"] = mean([t["contact_preservation"] for t in ok])
    return {"evaluator": f"{PEER} {PEER_VERSION} evaluation/eval_retargeting.py", "data_type": data_type,
            "data_format": fmt, "data_dir": str(ddir), "res_dir": str(Path(res_dir).absolute()),
            "tasks": tasks, "summary": summary}


def evaluate_cli(res_dir: str | os.PathLike, data_dir: str | os.PathLike | None = None,
                 data_type: str = "robot_only", *, data_format: str | None = None,
                 venv: str | os.PathLike | None = None) -> dict[str, tuple[float, float]]:
    """The evaluator's own command line, as its README runs it; ``{metric: (mean, std)}`` parsed
    from what it prints (a cross-check of :func:`evaluate`)."""
    v = venv_path(venv)
    ddir = Path(data_dir).absolute() if data_dir else demo_data_dir(v)
    cmd = [str(_python(v)), "evaluation/eval_retargeting.py", "--res-dir", str(Path(res_dir).absolute()),
           "--data-dir", str(ddir), "--data-type", data_type, "--data-format", data_format or _infer_format(ddir)]
    r = subprocess.run(cmd, cwd=package_dir(v), env=_env(1), capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {(r.stdout + r.stderr).strip()[-1500:]}")
    return {m.group(1): (float(m.group(2)), float(m.group(3)))
            for m in re.finditer(r"^(\w+): mean=([-\w.+]+), std=([-\w.+]+)$", r.stdout, re.M)}


# ----------------------------------------------------------------------------- our human as its input

@dataclass
class PeerHuman:
    """A human clip as the peer's world joint positions.

    ``positions (T, 22, 3)``: LAFAN's joints (:data:`LAFAN_NAMES`), metres, human size, z up, the
    clip's ground (retargetkit's, from the feet) at z = 0, at ``fps`` (30); ``height``: the human's
    height (m) that sets the peer's scale ``PEER_ROBOT_HEIGHT / height``."""

    positions: np.ndarray
    height: float
    fps: float = PEER_FPS
    joint_names: tuple[str, ...] = LAFAN_NAMES
    info: dict = field(default_factory=dict)

    @property
    def scale(self) -> float:
        return PEER_ROBOT_HEIGHT / self.height


def leg_height(motion) -> float:
    """The human's height from pose-independent bone lengths: (thigh + shank) / 0.491, the hip to
    ankle share of stature in Drillis and Contini's segment table (hip 0.530, ankle 0.039). On the
    Bandai actor: 0.391 + 0.410 m -> 1.63 m."""
    sk = motion.skeleton
    legs = [sk.chain_length(sk.role_index(f"{side}_upper_leg"), sk.role_index(f"{side}_foot")) * sk.scale_to_m
            for side in ("left", "right")]
    return float(np.mean(legs) / 0.491)


def human_positions_for_peer(motion, *, start: int = 0, stop: int | None = None, height: float | None = None,
                             spine_behind: float = 0.02, center: bool = True) -> PeerHuman:
    """A retargetkit Motion with roles (a profile applied) as the peer's world joint positions.

    The world is turned to z up with the performer's rest facing (the profile's ``forward``) along +x
    and its left along +y, metres, the clip's ground from the feet (``retargeting.contacts``) at z = 0,
    resampled to 30 fps, then frames ``start:stop``. Each LAFAN joint is the joint of one role
    (:data:`LAFAN_JOINTS`), except two the peer reads in its own way:

    * ``Spine1`` is what its LAFAN loader drives the G1 ``pelvis_contour_link`` to (after lowering it
      6 cm): here, the point above the hip joints' midpoint, toward the spine joint, where the G1's
      pelvis is above its hip pitch joints (0.1027 m at robot size);
    * ``Spine``: only its first-frame heading estimate reads it (``Hips - Spine``, horizontal, taken
      as forward, as on LAFAN's skeleton): the spine joint moved ``spine_behind`` m behind the pelvis
      (Bandai's sits 1.5 cm in front, which would start the robot facing backwards, upside down).
    """
    from retargetkit.kinematics.skeleton import axis_vector
    from retargetkit.retargeting.contacts import detect_contacts

    sk = motion.skeleton
    need = [r for _, r in LAFAN_JOINTS if r] + ["spine"]
    missing = [r for r in need if not sk.has_role(r)]
    if missing:
        raise ValueError(f"the motion's skeleton lacks the roles {', '.join(missing)} (apply a human profile)")
    h = float(height) if height else leg_height(motion)
    if abs(motion.fps - PEER_FPS) > 1e-3:
        motion = motion.resample(PEER_FPS)
    ground = detect_contacts(motion).ground  # m along the up axis, over the whole (resampled) clip
    motion = motion.slice(start, stop)
    if motion.n_frames < 2:
        raise ValueError("need at least 2 frames")
    up, fwd = axis_vector(sk.up or "Y"), axis_vector(sk.forward or "Z")
    left = np.cross(up, fwd)
    rot = np.stack([fwd, left, up])  # rows: new x (forward), y (left), z (up)
    p = motion.positions() * sk.scale_to_m @ rot.T
    p[..., 2] -= ground
    J = lambda role: p[:, sk.role_index(role)]  # noqa: E731
    hips = 0.5 * (J("left_upper_leg") + J("right_upper_leg"))
    toward = J("spine") - hips
    toward /= np.linalg.norm(toward, axis=1, keepdims=True)
    pelvis_target = hips + toward * (G1_PELVIS_ABOVE_HIPS / (PEER_ROBOT_HEIGHT / h))
    lr = J("left_upper_leg") - J("right_upper_leg")
    facing = np.cross(lr * [1, 1, 0], [0, 0, 1])
    facing /= np.linalg.norm(facing, axis=1, keepdims=True)
    pelvis, spine = J("pelvis"), J("spine")
    spine = spine - np.sum((spine - pelvis) * facing, axis=1, keepdims=True) * facing - spine_behind * facing
    out = np.empty((motion.n_frames, len(LAFAN_JOINTS), 3))
    for k, (name, role) in enumerate(LAFAN_JOINTS):
        out[:, k] = {"Spine": spine, "Spine1": pelvis_target}[name] if role is None else J(role)
    shift = np.zeros(2)
    if center:  # the middle of the pelvis path's bounding box to x = y = 0
        pxy = out[:, LAFAN_NAMES.index("Hips"), :2]
        shift = -0.5 * (pxy.min(axis=0) + pxy.max(axis=0))
        out[..., :2] += shift
    info = {"fps": PEER_FPS, "start": int(start), "frames": int(motion.n_frames), "height_m": round(h, 4),
            "xy_shift_m": [round(float(x), 4) for x in shift],
            "scale": round(PEER_ROBOT_HEIGHT / h, 4), "ground_m": round(float(ground), 4),
            "axes": f"x = forward ({sk.forward}), y = left, z = up ({sk.up}) of the source"}
    return PeerHuman(out, h, PEER_FPS, LAFAN_NAMES, info)


def write_peer_input(human: PeerHuman, data_dir: str | os.PathLike, task_name: str, **info) -> Path:
    """Save ``human`` as the peer's ``lafan`` input ``<data_dir>/<task_name>.npy`` (and a ``.json``
    beside it saying what it is). Run the peer with ``--data_format lafan`` on ``data_dir`` and
    score with ``evaluate(res_dir, data_dir)``: the evaluator takes the contacts from this file.

    The encoding undoes what the peer's LAFAN loader does, so that what it retargets is the human
    of ``human.positions`` at ``human.scale``: positions times ``scale / (1.27 / 1.7)``, ``Spine1``
    raised 6 cm, axes stored as ``[x, z, y]`` (its ``transform_y_up_to_z_up`` swaps them back)."""
    if "_original" in task_name:
        raise ValueError("the evaluator cuts task names at '_original': choose another name")
    k = human.scale / PEER_LAFAN_SCALE
    p = human.positions * k
    p[:, LAFAN_NAMES.index("Spine1"), 2] += PEER_LAFAN_SPINE1_DROP
    d = Path(data_dir)
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{task_name}.npy"
    np.save(path, p[..., [0, 2, 1]].astype(np.float64))
    meta = {"format": "holosoma-retargeting lafan input: (T, 22, 3), LAFAN joint order, stored [x, z, y]",
            "joints": list(LAFAN_NAMES), "prescale": round(k, 6), **human.info, **info}
    (d / f"{task_name}.json").write_text(json.dumps(meta, indent=1))
    return path


def prepare_clips(clips: Sequence[str], data_dir: str | os.PathLike, *, frames: int | None = 150,
                  start: int = 0) -> dict[str, dict]:
    """Read each BVH (``<shared>/data/human/<clip>`` or a path), apply its profile, write its peer
    input; ``{task_name: info}``. ``frames``: keep the first ``frames`` frames from ``start``."""
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import with_profile

    out = {}
    for clip in clips:
        path = Path(clip) if Path(clip).is_file() else HUMAN / clip
        m = read_bvh(path)
        m = m.with_skeleton(with_profile(m.skeleton))
        human = human_positions_for_peer(m, start=start, stop=None if frames is None else start + frames)
        name = path.stem.replace("dataset-1_", "b1_").replace("dataset-2_", "b2_")
        write_peer_input(human, data_dir, name, source=str(clip), source_frames=int(m.n_frames))
        out[name] = {"clip": str(clip), **human.info, "source_frames": int(m.n_frames)}
    return out


# ----------------------------------------------------------------------------- the benchmark

def _table(rows: list[dict]) -> str:
    head = ("sequence", "frames", "peer fps", "ms/frame", "cpu ms/frame", "penetration", "max depth cm", "sliding",
            "contact fr")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        e = r.get("eval") or {}
        cell = lambda k, f: f.format(e[k]) if e.get(k) is not None else "-"  # noqa: E731
        lines.append("| " + " | ".join([
            r["task"], str(r.get("frames", "-")),
            f"{r['frames_per_s']:.2f}" if r.get("frames_per_s") else "-",
            f"{r['ms_per_frame']:.0f}" if r.get("ms_per_frame") else "-",
            f"{r['cpu_ms_per_frame']:.0f}" if r.get("cpu_ms_per_frame") else "-",
            cell("penetration_fraction", "{:.3f}"),
            f"{100 * e['penetration_max_depth_m']:.1f}" if e else "-",
            cell("sliding_fraction", "{:.3f}"), cell("contact_frames", "{}"),
        ]) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--holosoma-venv", default=None, help="the peer's venv (default $HOLOSOMA_VENV or "
                    f"{DEFAULT_VENV}); created when missing")
    ap.add_argument("--out", default="/tmp/rk/holosoma_peer", help="work folder (inputs, outputs, logs)")
    ap.add_argument("--clips", type=int, default=20, help=f"how many Bandai clips of CLIPS ({len(CLIPS)})")
    ap.add_argument("--frames", type=int, default=150, help="keep each clip's first N frames (0: all)")
    ap.add_argument("--no-demo", action="store_true", help="skip the peer's OMOMO demo sequences")
    ap.add_argument("--json", default=None, help="write the results here (default <out>/holosoma_peer.json)")
    ap.add_argument("--nice", type=int, default=0)
    args = ap.parse_args(argv)

    venv = ensure_venv(args.holosoma_venv)
    names = peer_model_joints(venv)
    if tuple(names) != PEER_G1_JOINTS:
        print(f"warning: the peer's G1 hinges differ from PEER_G1_JOINTS: {names}", file=sys.stderr)
    out = Path(args.out)
    rows, result = [], {"peer": f"{PEER} {PEER_VERSION}", "venv": str(venv), "threads": 1, "sets": {}}

    def one_set(label, tasks, data_dir, res_dir):
        timings = run_peer(tasks, res_dir, data_dir=data_dir, venv=venv, nice=args.nice)
        ev = evaluate(res_dir, data_dir, venv=venv) if any(t.get("ok") for t in timings.values()) else {"tasks": {}}
        for name in tasks:
            t = timings.get(name, {})
            rows.append({"task": name, **{k: t.get(k) for k in ("frames", "frames_per_s", "ms_per_frame",
                                                                "cpu_ms_per_frame")},
                         "eval": (ev["tasks"].get(name) or None)})
        result["sets"][label] = {"timings": timings, "evaluation": ev}

    if not args.no_demo:
        print("holosoma on its OMOMO demo sequences ...", file=sys.stderr)
        one_set("omomo_demo", list(DEMO_TASKS), demo_data_dir(venv), out / "omomo_out")
    clips = [c for c in CLIPS[: args.clips]]
    if clips:
        if not HUMAN.is_dir():
            print(f"skipped the Bandai clips: {HUMAN} is absent", file=sys.stderr)
        else:
            data_dir = out / "bandai_in"
            info = prepare_clips(clips, data_dir, frames=args.frames or None)
            print(f"holosoma on {len(info)} Bandai clips (first {args.frames or 'all'} frames) ...", file=sys.stderr)
            one_set("bandai", list(info), data_dir, out / "bandai_out")
            result["sets"]["bandai"]["inputs"] = info
    print(_table(rows))
    for label, s in result["sets"].items():
        sm = s["evaluation"].get("summary")
        fr = sum(t.get("frames", 0) for t in s["timings"].values() if t.get("ok"))
        lp = sum((t.get("loop_s") or t.get("wall_s", 0)) for t in s["timings"].values() if t.get("ok"))
        if sm:
            print(f"{label}: {sm['tasks']} sequences, {fr} frames, {fr / lp if lp else 0:.2f} frames/s; "
                  f"penetration {sm['penetration_fraction_mean']:.3f} "
                  f"(max {100 * sm['penetration_max_depth_m']:.1f} cm), "
                  f"sliding {sm['sliding_fraction_mean']:.3f} ({sm['sliding_frames']} of {sm['contact_frames']} "
                  f"contact frames)")
    path = Path(args.json) if args.json else out / "holosoma_peer.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1, default=str))
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
