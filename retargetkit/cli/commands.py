"""Core sub-commands beyond inspection: the pipeline runner, teleoperation and evaluation."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from retargetkit.errors import RetargetkitError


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
    if mj.get("tracking_rms_rad") is not None:
        txt = f"physics tracking rms {mj['tracking_rms_rad']:.3f} rad"
        if mj.get("tracking_rms_at_lag_rad") is not None and mj.get("tracking_lag_s") is not None:
            txt += f" ({mj['tracking_rms_at_lag_rad']:.3f} after the servos' {mj['tracking_lag_s']:.2f} s lag)"
        parts.append(txt)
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


TELEOP_KEYS = ("rate", "record", "duration", "loop", "max_failures")


def cmd_teleop(args: argparse.Namespace) -> int:
    import json
    import signal
    import time
    from datetime import datetime

    from retargetkit.config import Checker
    from retargetkit.pipeline import build_pipeline, load_pipeline
    from retargetkit.live.recording import RecordingWriter
    from retargetkit.live.safety import SafetyConfig, SafetyFilter
    from retargetkit.live.teleop import ReplayAsLive, TeleopLoop, wait_for_source

    spec = load_pipeline(args.pipeline, args.set or [])
    path = str(spec.path) if spec.path else None
    tc = Checker(spec.raw.get("teleop") or {}, path, "teleop")
    tc.only(TELEOP_KEYS)
    rate = args.rate or tc.number("rate", 25.0, minimum=1.0, maximum=1000.0)
    max_failures = tc.get("max_failures", 10, types=int)
    if max_failures < 1:
        raise tc.error(f"expected a positive integer, got {max_failures}", "teleop.max_failures")
    safety_cfg = SafetyConfig.from_mapping(spec.raw.get("safety"), path)

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    try:
        built = build_pipeline(spec, mode="live", wait=lambda src: wait_for_source(src, say))
    except KeyboardInterrupt:
        say("teleop: stopped before the source delivered a skeleton")
        return 0
    source = built.source
    if not source.live:  # a file: played in real time
        source = ReplayAsLive(source, loop=bool(tc.get("loop", False, types=bool)))
    record = args.record or tc.get("record", None)
    if record is None:
        record = f"recordings/teleop-{datetime.now().strftime('%Y%m%d-%H%M%S')}.jsonl"
    # the header (skeleton) is written with the first input frame
    recorder = None if args.no_record else RecordingWriter(record, None, built.robot.name, built.robot.joint_names)
    safety = {n: SafetyFilter(built.robot, safety_cfg) for n in built.retargeters}
    loop = TeleopLoop(source, built.robot, built.retargeters, built.sinks, safety, rate=rate, recorder=recorder,
                      max_failures=max_failures)
    duration = args.duration if args.duration is not None else tc.get("duration", None)
    last_print = [time.monotonic()]

    def on_tick(lp: TeleopLoop) -> None:
        now = time.monotonic()
        if args.quiet or now - last_print[0] < 1.0:
            return
        last_print[0] = now
        st = lp.stats
        lat = sorted(st.latencies_ms[-50:])
        src = source.stats() if hasattr(source, "stats") else {}
        print(f"\rcommands {st.commands}  inputs {src.get('accepted', st.inputs_used)}  lost {src.get('lost', 0)}  "
              f"latency p50 {lat[len(lat) // 2] if lat else float('nan'):.1f} ms  misses {st.deadline_misses}   ",
              end="", file=sys.stderr, flush=True)

    finished = getattr(source, "finished", None)
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, lambda *a: loop.stop())
    try:
        summary = loop.run(duration=duration, on_tick=on_tick,
                           until=(lambda: finished.is_set()) if finished is not None else None)
    finally:
        signal.signal(signal.SIGINT, previous)
        source.close()
    if not args.quiet:
        print(file=sys.stderr)
    if recorder is not None:
        summary["recording"] = str(record)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"teleop: {summary['commands']} commands at {summary['command_rate_hz'] or 0:.2f} Hz "
              f"(target {rate:g}), latency p99 {summary['latency_ms_p99'] or float('nan'):.1f} ms, "
              f"deadline misses {summary['deadline_misses']}")
        for n, st in summary["safety"].items():
            print(f"  safety[{n}]: " + ", ".join(f"{k} {v}" for k, v in sorted(st.items())))
        if "source" in summary:
            print("  source: " + ", ".join(f"{k} {v}" for k, v in summary["source"].items()))
        for n, fc in summary["retargeter_failures"].items():
            if fc["failures"]:
                print(f"  retargeter[{n}]: {fc['failures']} failed steps"
                      + (" (held)" if fc["held"] else "") + ": " + "; ".join(fc["first"].values()))
        if recorder is not None:
            print(f"  recorded to {record}")
    failed = [str(loop.held_error(n)) for n in summary["held_retargeters"]] + summary["sink_errors"]
    for line in failed:
        print(f"error: {line}", file=sys.stderr)
    return 1 if failed else 0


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

    from retargetkit.pipeline.batch import all_rows, export_npz, find_clips, run_batch, summary_table
    from retargetkit.config import apply_overrides, load_yaml
    from retargetkit.pipeline import parse_pipeline

    if args.workers < 1:
        raise RetargetkitError(f"--workers: expected a positive integer, got {args.workers}")
    data = apply_overrides(load_yaml(args.pipeline), args.set or [])
    parse_pipeline({**data, "source": {**(data.get("source") or {}), "path": "<clip>"}} if isinstance(data, dict)
                   else data, args.pipeline)  # fail fast on a bad pipeline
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
        ee = " ".join(f"{k}={v:.1f}" for k, v in s["ee_error_cm"].items())
        print(f"  {name:<8} {s['clips']} clips, {s['frames']} frames  ee error cm (mean) {ee}  limit violations "
              f"{s['joint_limit_violations']}  velocity violations {s['velocity_limit_violations']}  "
              f"self-collision frames {s['self_collision_frames']}"
              + (f"  {s['compute_fps']:.0f} frames/s per worker" if "compute_fps" in s else ""))
    if args.export == "npz":
        for p in export_npz(out, all_rows(out)):
            print(f"  exported {p}")
    print(f"manifest: {out / 'manifest.jsonl'}")
    for r in result.failed:
        print(f"failed: {r['path']}: {r['error']}", file=sys.stderr)
    return 1 if result.failed else 0


def add_core_commands(sub: "argparse._SubParsersAction") -> None:
    """Add the pipeline commands to the CLI."""
    p = sub.add_parser("batch", help="retarget a folder of clips: resumable, in parallel (processes or Ray), "
                                     "with a manifest and an NPZ export (docs/batch.md)")
    p.add_argument("pipeline", help="pipeline YAML; its source.path is replaced per clip, its sinks by a files sink")
    p.add_argument("--inputs", required=True, metavar="DIR_OR_GLOB", help="a folder (searched recursively) or a glob")
    p.add_argument("--out", required=True, metavar="DIR", help="DIR/<clip stem>/<retargeter>/, DIR/manifest.jsonl")
    p.add_argument("--workers", type=int, default=1, help="worker processes (or Ray actors), one thread each")
    p.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="run on Ray: a local one without ADDRESS, else the cluster at ADDRESS (pip install 'retargetkit[ray]')")
    p.add_argument("--export", choices=["npz"], help="also write DIR/export/<retargeter>.npz (layout: docs/batch.md)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key of the pipeline")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="progress bar even when not on a terminal")
    p.set_defaults(func=cmd_batch)
    p = sub.add_parser("teleop", help="run a pipeline live: source -> retargeters -> safety -> sinks at the command rate")
    p.add_argument("pipeline")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key of the pipeline")
    p.add_argument("--rate", type=float, help="command rate in Hz (default: teleop.rate or 25)")
    p.add_argument("--duration", type=float, help="stop after this many seconds (default: until Ctrl-C)")
    p.add_argument("--record", help="recording file (default recordings/teleop-<time>.jsonl)")
    p.add_argument("--no-record", action="store_true", help="do not record")
    p.add_argument("--quiet", action="store_true", help="no live stats line")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_teleop)
    p = sub.add_parser("run", help="run a pipeline file offline (source -> retargeters -> sinks)")
    p.add_argument("pipeline", help="pipeline YAML, e.g. examples/quickstart.yaml")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a key, e.g. --set source.path=clip.bvh --set retargeters[0].iterations=4")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="progress bar even when not on a terminal")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("eval", help="compare retargeters on held-out human clips (end-effector, cycle, limits, jerk)")
    p.add_argument("config", help="evaluation YAML, e.g. examples/gan/eval.yaml (docs/evaluation.md)")
    p.add_argument("--human-dir", metavar="DIR", help="evaluate every *.bvh of DIR instead of the file's clip set")
    p.add_argument("--clips", type=int, metavar="N", help="only N clips, spread evenly over the sorted names")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a key, e.g. --set retargeters[0].checkpoint=runs/gan/x/best.safetensors")
    p.add_argument("--json", action="store_true", help="print the full result as JSON on stdout (instead of the table)")
    p.add_argument("--out", metavar="FILE", help="also write the JSON result to FILE")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--progress", action="store_true", help="progress line even when not on a terminal")
    p.set_defaults(func=cmd_eval)
