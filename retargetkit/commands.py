"""Core sub-commands beyond inspection: the pipeline runner."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _summary_line(result) -> str:
    m = result.metrics
    ee = m.get("ee_error_cm", {})
    ee_txt = " ".join(f"{k}={v['mean']:.1f}" for k, v in ee.items())
    parts = [f"{result.name:<8}", f"ee error cm (mean) {ee_txt}" if ee_txt else "",
             f"limit violations {m.get('joint_limit_violations', 0)}",
             f"velocity violations {m.get('velocity_limit_violations', 0)}"]
    if "compute_fps" in m:
        parts.append(f"{m['compute_fps']:.0f} frames/s")
    mj = m.get("mujoco", {})
    if "tracking_rms_rad" in mj:
        parts.append(f"physics tracking rms {mj['tracking_rms_rad']:.3f} rad")
    return "  ".join(p for p in parts if p)


def cmd_run(args: argparse.Namespace) -> int:
    from .pipeline import build_pipeline, load_pipeline, run_offline

    spec = load_pipeline(args.pipeline, args.set or [])
    built = build_pipeline(spec)
    show = not args.quiet and sys.stderr.isatty() or args.progress
    results = run_offline(built, show_progress=show)
    print(f"retargeted {results[0].human.n_frames} frames ({results[0].human.duration:.1f} s) onto {built.robot.name}")
    for r in results:
        print("  " + _summary_line(r))
    outputs = [o for s in built.sinks for o in s.outputs()]
    if outputs:
        print("outputs:")
        for o in outputs:
            print(f"  {o}")
        sheets = [o for o in outputs if o.endswith(".png")]
        videos = [o for o in outputs if o.endswith(".mp4")]
        if sheets or videos:
            print("open " + " or ".join(x for x in (sheets[:1] + videos[:1])) + " to see the robot next to the human")
    return 0


def add_core_commands(sub: "argparse._SubParsersAction") -> None:
    """Add the pipeline commands to the CLI."""
    p = sub.add_parser("run", help="run a pipeline file offline (source -> retargeters -> sinks)")
    p.add_argument("pipeline", help="pipeline YAML, e.g. examples/quickstart.yaml")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a key, e.g. --set source.path=clip.bvh --set retargeters[0].iterations=4")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="progress bar even when not on a terminal")
    p.set_defaults(func=cmd_run)
