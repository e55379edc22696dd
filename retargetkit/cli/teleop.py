"""``retargetkit teleop PIPELINE.yaml``: a pipeline run live at the command rate, with safety and a recording."""

from __future__ import annotations

import argparse
import sys
from typing import Any, Callable


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _recording_path(args: argparse.Namespace, configured: str | None) -> str:
    """``--record``, else the file's ``teleop.record``, else ``recordings/teleop-<time>.jsonl``."""
    from datetime import datetime

    return args.record or configured or f"recordings/teleop-{datetime.now().strftime('%Y%m%d-%H%M%S')}.jsonl"


def _status_printer(args: argparse.Namespace, source: Any) -> Callable[[Any], None]:
    """The loop's ``on_tick``: one live stats line on stderr, at most once a second (none with --quiet)."""
    import time

    last_print = [time.monotonic()]

    def on_tick(lp) -> None:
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

    return on_tick


def _run_until_stopped(loop, source, duration: float | None, on_tick) -> dict[str, Any]:
    """Run ``loop`` until ``duration``, the end of a file source or Ctrl-C; the source is closed after."""
    import signal

    finished = getattr(source, "finished", None)
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, lambda *a: loop.stop())
    try:
        return loop.run(duration=duration, on_tick=on_tick,
                        until=(lambda: finished.is_set()) if finished is not None else None)
    finally:
        signal.signal(signal.SIGINT, previous)
        source.close()


def _print_summary(summary: dict[str, Any], rate: float, record: str | None) -> None:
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
    if record is not None:
        print(f"  recorded to {record}")


def cmd_teleop(args: argparse.Namespace) -> int:
    import json

    from retargetkit.live.recording import RecordingWriter
    from retargetkit.live.safety import SafetyConfig, SafetyFilter
    from retargetkit.live.teleop import ReplayAsLive, TeleopConfig, TeleopLoop, wait_for_source
    from retargetkit.pipeline import build_pipeline, load_pipeline

    spec = load_pipeline(args.pipeline, args.set or [])
    cfg = TeleopConfig.from_data(spec.raw.get("teleop"), spec.path, "teleop")
    safety_cfg = SafetyConfig.from_data(spec.raw.get("safety"), spec.path, "safety")
    rate = args.rate or cfg.rate
    try:
        built = build_pipeline(spec, mode="live", wait=lambda src: wait_for_source(src, _say))
    except KeyboardInterrupt:
        _say("teleop: stopped before the source delivered a skeleton")
        return 0
    source = built.source if built.source.live else ReplayAsLive(built.source, loop=cfg.loop)  # a file: in real time
    record = None if args.no_record else _recording_path(args, cfg.record)
    # the header (skeleton) is written with the first input frame
    recorder = None if record is None else RecordingWriter(record, None, built.robot.name, built.robot.joint_names)
    safety = {n: SafetyFilter(built.robot, safety_cfg) for n in built.retargeters}
    loop = TeleopLoop(source, built.robot, built.retargeters, built.sinks, safety, rate=rate, recorder=recorder,
                      max_failures=cfg.max_failures)
    duration = args.duration if args.duration is not None else cfg.duration
    summary = _run_until_stopped(loop, source, duration, _status_printer(args, source))
    if not args.quiet:
        print(file=sys.stderr)
    if record is not None:
        summary["recording"] = str(record)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary, rate, record)
    failed = [str(loop.held_error(n)) for n in summary["held_retargeters"]] + summary["sink_errors"]
    for line in failed:
        print(f"error: {line}", file=sys.stderr)
    return 1 if failed else 0
