"""``retargetkit batch`` throughput: a motion library with mink on 1 and 2 local workers and on Ray local with 2.

    python benchmarks/batch.py [--inputs ../shared/data/human/bandai2] [--clips N] [--json]

Runs ``retargetkit batch`` (the real CLI, each configuration into a fresh
folder, so nothing is skipped) on every clip of ``--inputs`` (or ``--clips``
spread over them) and reports wall time, clips/s and frames/s: the
process pool with 1 and 2 workers and Ray local mode with 2 actors, in the same
run. Then the speed-up from 1 to 2 workers and Ray's overhead against the pool.
Wall time includes starting the workers (and Ray).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", default=str(ROOT.parent / "shared" / "data" / "human" / "bandai2"))
    ap.add_argument("--clips", type=int, default=None, help="only N clips, spread over the sorted names")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    src = Path(args.inputs)
    if not src.is_dir():
        print(f"skipped: {src} is absent (the shared data)", file=sys.stderr)
        return 0
    from retargetkit.evaluation.splits import spread

    files = spread(sorted(p.name for p in src.glob("*.bvh")), args.clips)
    tmp = Path(tempfile.mkdtemp(prefix="rk-batch-"))
    try:
        clips = tmp / "clips"
        clips.mkdir()
        for f in files:
            os.symlink(src / f, clips / f)
        pipe = tmp / "p.yaml"
        pipe.write_text("source: {type: bvh, path: x.bvh, profile: bandai}\nrobot: torobo\nretargeters: [{type: mink}]\n")
        runs = {}
        for name, extra in (("pool, 1 worker", ["--workers", "1"]), ("pool, 2 workers", ["--workers", "2"]),
                            ("Ray local, 2 actors", ["--workers", "2", "--ray"])):
            out = tmp / re.sub(r"\W+", "_", name)
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "retargetkit.cli", "batch", str(pipe), "--inputs", str(clips),
                                "--out", str(out), "--quiet", *extra], capture_output=True, text=True,
                               env={**os.environ, "OMP_NUM_THREADS": "1"})
            wall = time.perf_counter() - t0
            if r.returncode != 0:
                print(r.stdout + r.stderr, file=sys.stderr)
                return 1
            rows = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]
            frames = sum(row["frames"] for row in rows)
            runs[name] = {"clips": len(rows), "frames": frames, "wall_s": wall, "clips_per_s": len(rows) / wall,
                          "frames_per_s": frames / wall}
            if not args.json:
                print(f"{name:<22} {len(rows)} clips, {frames} frames in {wall:7.1f} s: {len(rows) / wall:6.2f} clips/s, "
                      f"{frames / wall:7.0f} frames/s", flush=True)
        one, two, ray = (runs[k]["wall_s"] for k in runs)
        result = {"runs": runs, "speedup_1_to_2": one / two, "ray_overhead_vs_pool": ray / two - 1.0}
        if args.json:
            print(json.dumps(result, indent=2))
        else:
            print(f"speed-up 1 -> 2 workers: {one / two:.2f}x; Ray local vs the pool (2 each): {100 * (ray / two - 1):+.1f} %")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
