"""The offline commands: ``run`` (a pipeline), ``batch`` (a folder of clips) and ``eval``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Mapping

from retargetkit.errors import RetargetkitError


def _tracking_text(group: Mapping[str, Any]) -> str:
    """A metric group's physics tracking error, where it has one (a physics sink's)."""
    if group.get("tracking_rms_rad") is None:
        return ""
    txt = f"physics tracking rms {group['tracking_rms_rad']:.3f} rad"
    if group.get("tracking_rms_at_lag_rad") is not None and group.get("tracking_lag_s") is not None:
        txt += f" ({group['tracking_rms_at_lag_rad']:.3f} after the servos' {group['tracking_lag_s']:.2f} s lag)"
    return txt


def _feet_text(wb: dict) -> str:
    """A floating base's feet and floor, for a summary line."""
    return (f"  feet sliding {100 * wb['foot_sliding_share']:.1f}% floating {100 * wb['floating_share']:.1f}% "
            f"below floor {100 * wb['penetration_share']:.1f}%")


def _summary_line(result) -> str:
    from retargetkit.evaluation.metrics import physics_tracking

    m = result.metrics
    short = {"head": "head", "left_hand": "L", "right_hand": "R"}
    limb = m.get("limb_relative_cm", {})
    limb_txt = " / ".join(f"{limb[k]:.1f}" for k in short if k in limb)
    orient = m.get("hand_orientation_error_deg", {})
    orient_txt = " / ".join(f"{orient[k]['mean']:.0f}" for k in ("left_hand", "right_hand") if k in orient)
    parts = [f"{result.name:<8}",
             f"hands cm (head / L / R, limb-relative as eval) {limb_txt}" if limb_txt else "",
             f"hand deg {orient_txt}" if orient_txt else "",
             f"jerk {m['jerk_rms']:.0f}" if "jerk_rms" in m else "",
             f"self-collision frames {m.get('self_collision_frames', 0)}",
             f"limit violations {m.get('joint_limit_violations', 0)}",
             f"velocity violations {m.get('velocity_limit_violations', 0)}"]
    wb = m.get("whole_body")
    if wb:  # a floating base: the feet and the root
        parts.append(_feet_text(wb).strip() + f"  root {wb['root_travel_m']:.2f} m (target "
                     f"{wb['root_target_travel_m']:.2f}, error {100 * wb['root_error_m']['mean']:.1f} cm)")
    if "compute_fps" in m:
        parts.append(f"{m['compute_fps']:.0f} frames/s")
    parts.append(_tracking_text(physics_tracking(m)))  # a physics sink's declared group
    return "  ".join(p for p in parts if p)


def cmd_run(args: argparse.Namespace) -> int:
    from retargetkit.pipeline import build_pipeline, load_pipeline, run_offline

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


def cmd_eval(args: argparse.Namespace) -> int:
    from retargetkit.evaluation.runner import format_table, load_eval, run_evaluation, to_json

    spec = load_eval(args.config, args.set or [], human_dir=args.human_dir, n_clips=args.clips)
    show = not args.quiet and sys.stderr.isatty() or args.progress
    total = len(spec.clips) * len(spec.retargeters)
    done = [0]

    def progress(what: str) -> None:
        done[0] += 1
        print(f"\r[{done[0]}/{total}] {what[:70]:<70}", end="", file=sys.stderr, flush=True)

    result = run_evaluation(spec, progress=progress if show else None)
    if show:
        print(file=sys.stderr)
    text = to_json(result)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text + "\n", encoding="utf-8")
    if args.json:
        print(text)
    else:
        print(format_table(result))
        print(f"wall time {result['wall_s']:.1f} s" + (f"; JSON in {args.out}" if args.out else ""))
    return 0


def cmd_batch(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from retargetkit.pipeline.batch import all_rows, find_clips, run_batch, summary_table
    from retargetkit.config import apply_overrides, load_yaml
    from retargetkit.pipeline import parse_pipeline

    if args.workers < 1:
        raise RetargetkitError(f"--workers: expected a positive integer, got {args.workers}")
    data = apply_overrides(load_yaml(args.pipeline), args.set or [])
    source = data.get("source") if isinstance(data, dict) else None
    if isinstance(source, str):  # a stage given by its type alone
        source = {"type": source}
    probe = {**data, "source": {**source, "path": "<clip>"}} if isinstance(source, dict) else data
    spec = parse_pipeline(probe, args.pipeline)  # fail fast on a bad pipeline (a source that is not a stage included)
    if args.export:
        from retargetkit.formats.exports import find_exports

        find_exports(args.export)  # an unknown export or a missing extra, before any clip runs
    clips = find_clips(args.inputs)
    out = Path(args.out)
    show = not args.quiet and (sys.stderr.isatty() or args.progress)
    bar = tqdm(total=len(clips), unit="clip", disable=not show, dynamic_ncols=True, desc="batch")
    frames = [0]
    t0 = [None]

    def progress(row: dict, i: int, n: int) -> None:
        import time

        if t0[0] is None:
            t0[0] = time.perf_counter() - row["seconds"]
        frames[0] += row["frames"]
        dt = max(time.perf_counter() - t0[0], 1e-9)
        bar.update(1)
        bar.set_postfix_str(f"{i / dt:.2f} clips/s, {frames[0] / dt:.0f} frames/s, failed "
                            f"{sum(1 for r in result_rows if r['status'] != 'ok') + (row['status'] != 'ok')}")
        result_rows.append(row)

    result_rows: list[dict] = []
    ray = False if args.ray is None else (args.ray or None)
    result = run_batch(data, args.pipeline, clips, out, workers=args.workers, ray_address=ray, progress=progress)
    bar.update(result.skipped)
    bar.close()
    done_frames = sum(r["frames"] for r in result.done)
    workers = "Ray actor" if ray is not False else "worker process"
    if args.workers > 1:
        workers += "es" if workers.endswith("s") else "s"
    print(f"batch: {len(result.done)} clips retargeted ({done_frames} frames) in {result.seconds:.1f} s"
          f" = {len(result.done) / max(result.seconds, 1e-9):.2f} clips/s, {done_frames / max(result.seconds, 1e-9):.0f}"
          f" frames/s on {args.workers} {workers}; "
          f"{result.skipped} already done; {len(result.failed)} failed")
    table = summary_table(all_rows(out))
    for name, s in table.items():
        limb = s.get("limb_relative_cm") or {}
        ee = " / ".join(f"{limb[k]:.1f}" for k in ("head", "left_hand", "right_hand") if k in limb)
        print(f"  {name:<8} {s['clips']} clips, {s['frames']} frames  hands cm (head / L / R, limb-relative as eval) "
              f"{ee}  limit violations "
              f"{s['joint_limit_violations']}  velocity violations {s['velocity_limit_violations']}  "
              f"self-collision frames {s['self_collision_frames']}"
              + (f"  {s['compute_fps']:.0f} frames/s per worker" if "compute_fps" in s else "")
              + (_feet_text(s["whole_body"]) if "whole_body" in s else ""))
    if args.export:
        from retargetkit.formats.exports import ExportContext, run_exports

        for name, paths in run_exports(args.export, ExportContext(out, all_rows(out), spec.robot)).items():
            print(f"  exported {name}: " + ("nothing (no ok clips)" if not paths else
                                           ", ".join(map(str, paths)) if len(paths) <= 3 else
                                           f"{len(paths)} files under {out / 'export'}"))
    print(f"manifest: {out / 'manifest.jsonl'}")
    for r in result.failed:
        print(f"failed: {r['path']}: {r['error']}", file=sys.stderr)
    return 1 if result.failed else 0
