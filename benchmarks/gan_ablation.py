"""Data-size ablation of the GAN retargeter (the paper's Table II): full / half / quarter of each side.

    python benchmarks/gan_ablation.py [--config examples/gan/train.yaml] [--steps 300] [--max-minutes M]
        [--fractions 1,0.5,0.25] [--batch 32] [--out runs/ablation] [--json]

For every (human fraction, robot fraction) cell a GAN is trained from scratch
for the same budget (``--steps``, and optionally ``--max-minutes`` per cell)
with the trainer's own configuration (``--config``) and seed, on

* human: that fraction of the ``human_train`` clips (the trainer's
  ``human.max_clips``: spread evenly over the sorted names);
* robot: that fraction of the robot clips of each group of the robot data
  folder (``ik/`` and ``random/``, spread evenly over the sorted clip names),
  given to the trainer as a folder of symlinks (``OUT/robot_data/r<f>/``);

and then validated once on the trainer's held-out validation clips: the cycle
error h -> r (executable) -> h in mm at the human's scale (``cycle_mm``, as in
``val.csv``). Prints a table (rows: human data, columns: robot data) and with
``--json`` the cells as JSON. Run folders: ``OUT/h<f>_r<f>/`` (train.csv,
val.csv, model.safetensors). The human-feature cache is the config's
``cache_dir`` (content-keyed, shared with ordinary training).

The default budget is small so that the script runs in minutes on a CPU; the
paper's table needs full-length runs (``--steps 100000`` or ``--max-minutes``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]


def spread(names: list[str], fraction: float) -> list[str]:
    """``round(fraction * len)`` names (at least one) spread evenly over the sorted list."""
    from retargetkit.evaluation.runner import spread as spread_n

    return spread_n(names, max(1, round(fraction * len(names))))


def robot_subset(robot_data: Path, fraction: float, out: Path) -> tuple[Path, int]:
    """A folder of symlinks to ``fraction`` of each group's clip folders; returns (folder, clips)."""
    if fraction >= 1.0:
        return robot_data, len(list(robot_data.glob("*/*/joints.csv")))
    dest = out / "robot_data" / f"r{fraction:g}"
    n = 0
    for group in sorted(p for p in robot_data.iterdir() if p.is_dir()):
        clips = sorted(c.name for c in group.iterdir() if (c / "joints.csv").is_file())
        if not clips:
            continue
        (dest / group.name).mkdir(parents=True, exist_ok=True)
        keep = set(spread(clips, fraction))
        for c in (dest / group.name).iterdir():  # a rerun with other data: start clean
            if c.is_symlink() and c.name not in keep:
                c.unlink()
        for c in keep:
            link = dest / group.name / c
            if not link.exists():
                link.symlink_to((group / c).resolve(), target_is_directory=True)
        n += len(keep)
    return dest, n


def run_cell(base_cfg, hf: float, rf: float, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """Train one cell for the budget and validate it once."""
    import copy

    from retargetkit_gan.data import DEFAULT_SPLIT, load_split
    from retargetkit_gan.robot_data import resolve_config_path
    from retargetkit_gan.training.trainer import Trainer

    cfg = copy.deepcopy(base_cfg)
    cfg_dir = cfg.base
    hc = cfg.human
    split = load_split(resolve_config_path(hc.split, cfg_dir) if hc.split else DEFAULT_SPLIT)
    n_train = len(split["human_train"])
    hc.max_clips = None if hf >= 1.0 else max(1, round(hf * n_train))
    rdata, n_robot = robot_subset(resolve_config_path(cfg.robot_data, cfg_dir), rf, out)
    cfg.robot_data = str(rdata.resolve())
    cfg.name = f"ablation_h{hf:g}_r{rf:g}"
    cfg.run_dir = str(out / f"h{hf:g}_r{rf:g}")
    cfg.train.steps, cfg.train.max_minutes = args.steps, args.max_minutes
    if args.batch:
        cfg.train.batch = args.batch
    cfg.validate.every = 10 ** 9  # validated once, below, after the budget
    cfg.checkpoint.every = 10 ** 9
    t0 = time.time()
    tr = Trainer(cfg, progress=False)
    t_data = time.time() - t0
    tr.run()
    v = tr.validate()
    return {"human_fraction": hf, "robot_fraction": rf, "human_clips": hc.max_clips or n_train,
            "robot_clips": n_robot, "human_windows": len(tr.human_train), "robot_windows": len(tr.robot_train),
            "steps": tr.step, "cycle_mm": v["cycle_mm"], "cycle_raw_mm": v["cycle_raw_mm"], "ae_mm": v["ae_mm"],
            "limb_cm": v["limb_cm"], "beyond": v["beyond"], "data_s": t_data, "wall_s": time.time() - t0,
            "run_dir": cfg.run_dir}


def table(cells: list[dict[str, Any]], fractions: list[float]) -> str:
    """Rows: human data fraction; columns: robot data fraction; cells: validation cycle_mm."""
    names = {1.0: "full", 0.5: "half", 0.25: "quarter"}
    by = {(c["human_fraction"], c["robot_fraction"]): c for c in cells}
    label = lambda f: names.get(f, f"{f:g}")
    head = "human \\ robot"
    rclips = {c["robot_fraction"]: c["robot_clips"] for c in cells}
    hclips = {c["human_fraction"]: c["human_clips"] for c in cells}
    lines = [f"{head:<18}" + "".join(f"{label(r) + f' ({rclips.get(r, 0)})':>16}" for r in fractions)]
    for h in fractions:
        row = [f"{by[(h, r)]['cycle_mm']:.1f}" if (h, r) in by else "-" for r in fractions]
        lines.append(f"{label(h) + f' ({hclips.get(h, 0)})':<18}" + "".join(f"{x:>16}" for x in row))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default=str(ROOT / "examples" / "gan" / "train.yaml"))
    p.add_argument("--steps", type=int, default=300, help="training steps per cell (default 300)")
    p.add_argument("--max-minutes", type=float, help="also stop each cell after this many minutes")
    p.add_argument("--fractions", default="1,0.5,0.25", help="data fractions of each side (default 1,0.5,0.25)")
    p.add_argument("--batch", type=int, help="windows per domain per step (default: the config's)")
    p.add_argument("--out", default=str(ROOT / "runs" / "ablation"), help="run folders go here")
    p.add_argument("--json", action="store_true", help="print the cells as JSON")
    a = p.parse_args(argv)
    from retargetkit.errors import RetargetkitError
    from retargetkit_gan.training.config import load_config

    fractions = [float(x) for x in a.fractions.split(",") if x.strip()]
    if not fractions or not all(0 < f <= 1 for f in fractions) or a.steps < 1:
        p.error("--fractions must be in (0, 1] and --steps at least 1")
    try:
        from retargetkit_gan.robot_data import resolve_config_path

        cfg = load_config(a.config)
        hdir = resolve_config_path(cfg.human.dirs[0], Path(a.config).parent)
        if not hdir.is_dir():
            print(f"skipped: human clips {hdir} not found (../shared is absent)", file=sys.stderr)
            return 0
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        cells = []
        for h in fractions:
            for r in fractions:
                c = run_cell(cfg, h, r, a, out)
                cells.append(c)
                print(f"human {h:g} ({c['human_clips']} clips) x robot {r:g} ({c['robot_clips']} clips): "
                      f"cycle {c['cycle_mm']:.1f} mm after {c['steps']} steps, {c['wall_s']:.0f} s",
                      file=sys.stderr, flush=True)
    except RetargetkitError as e:
        print(f"error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps({"config": a.config, "steps": a.steps, "max_minutes": a.max_minutes, "cells": cells}, indent=1))
    else:
        print(f"validation cycle error h -> r -> h (mm) after {a.steps} steps per cell")
        print(table(cells, fractions))
    return 0


if __name__ == "__main__":
    sys.exit(main())
