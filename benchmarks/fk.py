"""Batched forward-kinematics throughput (frames/s), numpy and torch (CPU).

Usage::

    python benchmarks/fk.py            # plain-text table
    python benchmarks/fk.py --json     # one JSON document

Skeleton: mocopi (27 joints) from ``../shared/data/human/mocopi/chair.bvh``
next to the repository, or a synthetic 27-joint tree when that is absent.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
CHAIR = SHARED / "data" / "human" / "mocopi" / "chair.bvh"
BATCHES = (1, 64, 4096)


def synthetic_skeleton(n_joints: int = 27, seed: int = 0):
    """A mocopi-like tree: a spine of 11 joints and four 4-joint limbs."""
    parents = [-1] + list(range(10))  # root + 10 spine/neck/head joints
    for attach in (7, 7, 0, 0):  # arms on the chest, legs on the pelvis
        parents += [attach] + [len(parents) + k for k in range(3)]
    parents = parents[:n_joints]
    rng = np.random.default_rng(seed)
    offsets = rng.normal(scale=10.0, size=(len(parents), 3))
    return parents, offsets


def load_case(frames: int = 4096, seed: int = 0):
    """``(source, parents, translations (T, J, 3), rotations (T, J, 4))``."""
    if CHAIR.is_file():
        sys.path.insert(0, str(REPO))
        from retargetkit.formats.bvh import read_bvh

        m = read_bvh(CHAIR)
        parents = list(m.skeleton.parents)
        trans, rots = m.local_translations(), m.rotations
        idx = np.arange(frames) % m.n_frames
        return f"mocopi ({CHAIR.name}, {m.skeleton.n_joints} joints)", parents, trans[idx], rots[idx]
    parents, offsets = synthetic_skeleton()
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(frames, len(parents), 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    trans = np.broadcast_to(offsets, (frames, len(parents), 3)).copy()
    return f"synthetic ({len(parents)} joints; {CHAIR} not found)", parents, trans, q


def _time(fn, batch: int, min_time: float, repeat: int = 1) -> float:
    """Frames per second of ``fn()`` processing ``batch`` frames per call: the best of
    ``repeat`` windows of at least ``min_time`` seconds (least disturbed by other load)."""
    fn()  # warm-up
    best = 0.0
    for _ in range(repeat):
        calls, start = 0, time.perf_counter()
        while True:
            fn()
            calls += 1
            elapsed = time.perf_counter() - start
            if elapsed >= min_time and calls >= 3:
                break
        best = max(best, batch * calls / elapsed)
    return best


def run(min_time: float = 0.5, repeat: int = 1) -> dict:
    from retargetkit.kinematics.fk import forward_kinematics, forward_kinematics_torch

    import torch

    source, parents, trans, rots = load_case(max(BATCHES))
    default_threads = torch.get_num_threads()
    rows = []
    for batch in BATCHES:
        t_np, r_np = trans[:batch], rots[:batch]
        rows.append({"backend": "numpy", "threads": None, "batch": batch,
                     "frames_per_s": _time(lambda: forward_kinematics(parents, t_np, r_np), batch, min_time, repeat)})
        t_t = torch.from_numpy(np.ascontiguousarray(t_np))
        r_t = torch.from_numpy(np.ascontiguousarray(r_np))
        for threads in (1, default_threads):
            torch.set_num_threads(threads)
            with torch.no_grad():
                fps = _time(lambda: forward_kinematics_torch(parents, t_t, r_t), batch, min_time, repeat)
            rows.append({"backend": "torch-cpu", "threads": threads, "batch": batch, "frames_per_s": fps})
            if threads == default_threads:
                break
        torch.set_num_threads(default_threads)
    return {
        "skeleton": source,
        "dtype": "float64",
        "machine": _cpu_model(),
        "logical_cpus": _n_cpus(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "torch_default_threads": default_threads,
        "timing": f"best of {repeat} windows of >= {min_time} s per case, after one warm-up call",
        "results": rows,
    }


def _cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return platform.processor() or "unknown"


def _n_cpus() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def format_table(res: dict) -> str:
    lines = [
        f"FK throughput, {res['skeleton']}, {res['dtype']}",
        f"machine: {res['machine']} ({res['logical_cpus']} logical CPUs); "
        f"numpy {res['numpy']}, torch {res['torch']} (default {res['torch_default_threads']} threads); {res['timing']}",
        "",
        f"{'backend':<12} {'threads':>8} {'batch':>6} {'frames/s':>14}",
    ]
    for r in res["results"]:
        threads = "-" if r["threads"] is None else str(r["threads"])
        lines.append(f"{r['backend']:<12} {threads:>8} {r['batch']:>6} {r['frames_per_s']:>14,.0f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ap.add_argument("--min-time", type=float, default=0.5, help="seconds per timing window (default 0.5)")
    ap.add_argument("--repeat", type=int, default=3, help="timing windows per case; the best is kept (default 3)")
    args = ap.parse_args(argv)
    res = run(args.min_time, args.repeat)
    if args.json:
        json.dump(res, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(format_table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
