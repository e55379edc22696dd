"""IK retargeter speed on Torobo: per-frame solve time (p50/p99) and offline frames/s, one thread.

Usage::

    python benchmarks/ik.py                 # plain-text table
    python benchmarks/ik.py --json          # one JSON document
    python benchmarks/ik.py --pin 1         # also pin the process to CPU 1
    python benchmarks/ik.py --backends mink --repeat 3
    python benchmarks/ik.py --robot g1 --clips ten   # the whole G1 (floating base) on 10 bandai2 clips

Clips: a few real Bandai and mocopi clips from ``../shared/data/human``
next to the repository (the benchmark prints a skip message and exits 0
when that folder is absent); ``--clips ten``: ten bandai2 clips of every
content (walks, runs, turns, waves, raises), the set GMR's figure on this
machine is compared with. The robot is an installed bundle (``--robot``,
default ``torobo``); for a floating base the table adds the feet (toe sliding
while the human's foot is in contact, floating, geoms below the floor).

* per-frame: ``JointTrajectory.compute_s`` of :meth:`retarget` (the IK
  iterations of one frame, plus its share of the batched target building and,
  with ``offline_velocity: nearest``, of the velocity-feasible post-pass);
  the first frame after ``reset`` (converged from home, up to
  ``first_frame_iterations``) is reported on its own as ``first_ms``;
* cpu: the same per-frame figures in thread CPU time (``time.thread_time``),
  which time slices lost to other processes on a busy machine do not inflate;
* offline fps: frames / wall time of the whole ``retarget`` call;
* live: wall time of each :meth:`step` call after ``reset`` (the teleop path:
  targets from one frame, causal velocity limit), p50 / p99;
* ee error: each end effector against the retargeter's own targets (hands
  relative to the robot's shoulders), mean cm.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
             "VECLIB_MAXIMUM_THREADS", "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
HUMAN = SHARED / "data" / "human"
CLIPS = (
    "bandai2/dataset-2_wave-both-hands_normal_001.bvh",
    "bandai2/dataset-2_raise-up-both-hands_feminine_001.bvh",
    "bandai2/dataset-2_wave-left-hand_feminine_001.bvh",
    "bandai2/dataset-2_walk_active_001.bvh",
    "mocopi/chair.bvh",
)
#: ten bandai2 clips, two of each content with legs or arms moving
TEN = tuple(f"bandai2/dataset-2_{c}.bvh" for c in (
    "walk_active_001", "walk_normal_001", "run_active_001", "run_normal_001", "walk-turn-left_active_001",
    "walk-turn-right_normal_001", "wave-both-hands_normal_001", "wave-left-hand_feminine_001",
    "raise-up-both-hands_feminine_001", "raise-up-right-hand_normal_001"))
BACKENDS = ("mink", "placo")
EE = ("head", "left_hand", "right_hand")


def cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return platform.processor() or platform.machine()


def load_clips(clips):
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import with_profile

    out = []
    for rel in clips:
        m = read_bvh(HUMAN / rel)
        out.append((rel, m.with_skeleton(with_profile(m.skeleton))))
    return out


def run_backend(name: str, robot, motions, config: dict, repeat: int) -> dict:
    from retargetkit import registry
    from retargetkit.context import BuildContext

    from retargetkit.evaluation.metrics import end_effector_errors_cm

    steady, steady_cpu, first, walls, frames, per_clip, live = [], [], [], 0.0, 0, [], []
    for rel, motion in motions:
        ctx = BuildContext(robot=robot, human=motion.skeleton, fps=motion.fps, key=name)
        rt = registry.build("retargeter", name, {"type": name, **config}, ctx)
        rt.retarget(motion.slice(0, min(10, motion.n_frames)))  # warm-up (imports, caches)
        best = None
        for _ in range(repeat):
            t0 = time.perf_counter()
            traj = rt.retarget(motion)
            wall = time.perf_counter() - t0
            if best is None or wall < best[0]:
                best = (wall, traj)
        wall, traj = best
        c = np.asarray(traj.compute_s)
        cpu = np.asarray(traj.info.get("compute_cpu_s", c))
        steady.append(c[1:])
        steady_cpu.append(cpu[1:])
        first.append(c[0])
        walls += wall
        frames += motion.n_frames
        targets = rt.targets(motion)
        err = {r: v["mean"] for r, v in end_effector_errors_cm(robot, traj, targets, EE).items()}
        feet = {}
        if traj.has_root and targets.whole_body is not None:
            from retargetkit.evaluation.whole_body import whole_body_metrics

            w = whole_body_metrics(robot, traj, targets.whole_body)
            feet = {k: w[k] for k in ("foot_sliding_share", "floating_share", "penetration_share")}
            feet["contact_frames"] = sum(f["contact_frames"] for f in w["feet"].values())
        rt.reset()
        for t in range(motion.n_frames):
            t1 = time.perf_counter()
            rt.step(motion.slice(t, t + 1))
            live.append(time.perf_counter() - t1)
        vel = np.abs(np.diff(traj.q, axis=0)) * motion.fps / robot.velocity_limits
        per_clip.append({
            "clip": rel, "frames": motion.n_frames, "fps": motion.fps,
            "frame_ms_p50": float(np.percentile(c[1:], 50) * 1e3), "frame_ms_p99": float(np.percentile(c[1:], 99) * 1e3),
            "cpu_ms_p50": float(np.percentile(cpu[1:], 50) * 1e3), "cpu_ms_p99": float(np.percentile(cpu[1:], 99) * 1e3),
            "first_ms": float(c[0] * 1e3), "offline_fps": motion.n_frames / wall,
            "ee_error_cm": err, "max_velocity_ratio": float(vel.max()) if vel.size else 0.0,
            "solver_failures": int(traj.info.get("solver_failures", 0)), "feet": feet,
        })
    s = np.concatenate(steady)
    sc = np.concatenate(steady_cpu)
    return {
        "retargeter": name, "frames": frames,
        "frame_ms_p50": float(np.percentile(s, 50) * 1e3), "frame_ms_p99": float(np.percentile(s, 99) * 1e3),
        "cpu_ms_p50": float(np.percentile(sc, 50) * 1e3), "cpu_ms_p99": float(np.percentile(sc, 99) * 1e3),
        "frame_ms_max": float(s.max() * 1e3), "first_ms_max": float(max(first) * 1e3),
        "offline_fps": frames / walls, "live_ms_p50": float(np.percentile(live, 50) * 1e3),
        "live_ms_p99": float(np.percentile(live, 99) * 1e3), "clips": per_clip,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--backends", default=",".join(BACKENDS), help="comma-separated retargeters (default: mink,placo)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per clip; the fastest is kept (default 1)")
    ap.add_argument("--pin", type=int, default=None, metavar="CPU", help="pin the process to one CPU")
    ap.add_argument("--config", default="{}", help="JSON retargeter config applied to every back end")
    ap.add_argument("--robot", default="torobo", help="an installed robot bundle (default torobo)")
    ap.add_argument("--clips", default="default", choices=("default", "ten"),
                    help="default: the clips above; ten: ten bandai2 clips of every content")
    args = ap.parse_args(argv)
    if not HUMAN.is_dir():
        print(f"skipped: ../shared not found ({HUMAN} is absent; the benchmark clips live next to the repository)")
        return 0
    if args.pin is not None:
        os.sched_setaffinity(0, {args.pin})
    sys.path.insert(0, str(REPO))
    from retargetkit.robots.bundle import get_robot

    try:
        robot = get_robot(args.robot)
    except Exception as e:  # noqa: BLE001
        print(f"skipped: robot bundle {args.robot} not installed ({e})")
        return 0
    if "torch" in sys.modules:
        import torch

        torch.set_num_threads(1)
    motions = load_clips([c for c in (TEN if args.clips == "ten" else CLIPS) if (HUMAN / c).is_file()])
    config = json.loads(args.config)
    results = [run_backend(b.strip(), robot, motions, config, max(1, args.repeat)) for b in args.backends.split(",")]
    meta = {
        "robot": robot.name, "joints": robot.n_joints, "cpu": cpu_model(), "cpus": os.cpu_count(),
        "threads": 1, "pinned_cpu": args.pin, "load_average": os.getloadavg(), "python": platform.python_version(),
        "config": config,
    }
    from importlib import metadata

    versions = {}
    for dist in ("mujoco", "mink", "placo", "daqp", "qpsolvers", "numpy"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    meta["versions"] = versions
    if args.json:
        print(json.dumps({"meta": meta, "results": results}, indent=2))
        return 0
    print(f"IK retargeters on {robot.name} ({robot.n_joints} joints), 1 thread, {meta['cpu']}, "
          f"load average {meta['load_average'][0]:.2f}")
    print(f"{'retargeter':10s} {'frames':>7s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s} {'cpu p50':>8s} {'cpu p99':>8s} "
          f"{'first ms':>9s} {'offline fps':>12s} {'live p50':>9s} {'live p99':>9s}")
    for r in results:
        print(f"{r['retargeter']:10s} {r['frames']:7d} {r['frame_ms_p50']:8.2f} {r['frame_ms_p99']:8.2f} "
              f"{r['frame_ms_max']:8.2f} {r['cpu_ms_p50']:8.2f} {r['cpu_ms_p99']:8.2f} {r['first_ms_max']:9.1f} "
              f"{r['offline_fps']:12.0f} {r['live_ms_p50']:9.2f} {r['live_ms_p99']:9.2f}")
    print()
    print(f"{'retargeter':10s} {'clip':44s} {'frames':>6s} {'p50':>6s} {'p99':>6s} {'fps':>6s}  ee error cm (head/L/R)  vmax ratio")
    for r in results:
        for c in r["clips"]:
            e = c["ee_error_cm"]
            print(f"{r['retargeter']:10s} {c['clip'][-44:]:44s} {c['frames']:6d} {c['frame_ms_p50']:6.2f} {c['frame_ms_p99']:6.2f} "
                  f"{c['offline_fps']:6.0f}  {e['head']:5.2f} {e['left_hand']:5.2f} {e['right_hand']:5.2f}        "
                  f"{c['max_velocity_ratio']:.3f}")
    if any(c["feet"] for r in results for c in r["clips"]):
        print()
        print(f"{'retargeter':10s} {'feet (frames weighted by contact)':44s} {'sliding':>8s} {'floating':>9s} {'below floor':>12s}")
        for r in results:
            cs = [c["feet"] for c in r["clips"] if c["feet"]]
            n = sum(f["contact_frames"] for f in cs)
            w = lambda k: sum(f[k] * f["contact_frames"] for f in cs) / max(n, 1)
            below = float(np.mean([f["penetration_share"] for f in cs]))
            print(f"{r['retargeter']:10s} {f'{len(cs)} clips, {n} contact frames':44s} {100 * w('foot_sliding_share'):7.1f}% "
                  f"{100 * w('floating_share'):8.1f}% {100 * below:11.1f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
