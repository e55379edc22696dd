"""``retargetkit teleop PIPELINE.yaml``: a pipeline run live at the command rate, with safety and a recording."""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path
from typing import Any


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _recording_path(args: argparse.Namespace, configured: str | None) -> str:
    """``--record``, else the file's ``teleop.record``, else ``recordings/teleop-<time>.jsonl``."""
    from datetime import datetime

    return args.record or configured or f"recordings/teleop-{datetime.now().strftime('%Y%m%d-%H%M%S')}.jsonl"


def _log_file(spec: Any, record: str | None) -> Path | None:
    """``<output folder>/retargetkit.log``: the first sink's ``dir``, else the recording's folder."""
    from retargetkit.cli.common import output_folder
    from retargetkit.cli.logs import LOG_NAME

    folder = output_folder(spec) or (Path(record).expanduser().parent if record is not None else None)
    return folder / LOG_NAME if folder is not None else None


class StatusLine:
    """One live stats line on stderr, once a second, from its own thread (the tick never waits on the terminal)."""

    def __init__(self, loop: Any, source: Any, every: float = 1.0):
        self.loop, self.source, self.every = loop, source, every
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="teleop-status", daemon=True)

    def line(self) -> str:
        st = self.loop.stats
        lat = sorted(st.latencies_ms[-50:])
        src = self.source.stats() if hasattr(self.source, "stats") else {}
        return (f"commands {st.commands}  inputs {src.get('accepted', st.inputs_used)}  lost {src.get('lost', 0)}  "
                f"latency p50 {lat[len(lat) // 2] if lat else float('nan'):.1f} ms  misses {st.deadline_misses}   ")

    def _run(self) -> None:
        while not self._stop.wait(self.every):
            print("\r" + self.line(), end="", file=sys.stderr, flush=True)

    def __enter__(self) -> "StatusLine":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        print(file=sys.stderr)


def _run_until_stopped(loop, source, duration: float | None, status: bool) -> dict[str, Any]:
    """Run ``loop`` until ``duration``, the end of a file source or Ctrl-C; the source is closed after."""
    import contextlib
    import signal

    finished = getattr(source, "finished", None)
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, lambda *a: loop.stop())
    try:
        with StatusLine(loop, source) if status else contextlib.nullcontext():
            return loop.run(duration=duration, until=(lambda: finished.is_set()) if finished is not None else None)
    finally:
        signal.signal(signal.SIGINT, previous)
        source.close()


def _print_summary(summary: dict[str, Any], rate: float, record: str | None) -> None:
    print(f"teleop: {summary['commands']} commands at {summary['command_rate_hz'] or 0:.2f} Hz "
          f"(target {rate:g}), period p99 {summary['period_ms_p99'] or float('nan'):.1f} ms, "
          f"latency p99 {summary['latency_ms_p99'] or float('nan'):.1f} ms, "
          f"deadline misses {summary['deadline_misses']}"
          + (" (" + ", ".join(f"{n} {v}" for n, v in summary["retargeter_deadline_misses"].items()) + ")"
             if summary["deadline_misses"] else "")
          + (f", overruns {summary['overruns']}" if summary["overruns"] else ""))
    for n, st in summary["safety"].items():
        print(f"  safety[{n}]: " + ", ".join(f"{k} {v}" for k, v in sorted(st.items())))
    if "source" in summary:
        print("  source: " + ", ".join(f"{k} {v}" for k, v in summary["source"].items()))
    for n, st in summary.get("sinks", {}).items():
        print(f"  {n}: {st['done']} commands, {st['dropped']} dropped (queue {st['queue']})"
              + (f", {st['failed']} failed" if st["failed"] else ""))
    if "recorder" in summary and summary["recorder"]["dropped"]:
        print(f"  recording: {summary['recorder']['dropped']} lines dropped (queue {summary['recorder']['queue']})")
    for n, fc in summary["retargeter_failures"].items():
        if fc["failures"]:
            print(f"  retargeter[{n}]: {fc['failures']} failed steps"
                  + (" (held)" if fc["held"] else "") + ": " + "; ".join(fc["first"].values()))
    if record is not None:
        print(f"  recorded to {record}")


def cmd_teleop(args: argparse.Namespace) -> int:
    import json

    from retargetkit.cli import logs
    from retargetkit.live.recording import RecordingWriter
    from retargetkit.live.safety import SafetyConfig, SafetyFilter
    from retargetkit.live.teleop import ReplayAsLive, TeleopConfig, TeleopLoop, wait_for_source
    from retargetkit.pipeline import build_pipeline, load_pipeline

    spec = load_pipeline(args.pipeline, args.set or [])
    cfg = TeleopConfig.from_data(spec.raw.get("teleop"), spec.path, "teleop")
    safety_cfg = SafetyConfig.from_data(spec.raw.get("safety"), spec.path, "safety")
    rate = args.rate or cfg.rate
    record = None if args.no_record else _recording_path(args, cfg.record)
    log_file = _log_file(spec, record)
    if log_file is not None:
        logs.use_file(log_file)  # --log, when given, was taken first
    try:
        built = build_pipeline(spec, mode="live", wait=lambda src: wait_for_source(src, _say))
    except KeyboardInterrupt:
        _say("teleop: stopped before the source delivered a skeleton")
        return 0
    source = built.source if built.source.live else ReplayAsLive(built.source, loop=cfg.loop)  # a file: in real time
    # the header (skeleton) is written with the first input frame
    recorder = None if record is None else RecordingWriter(record, None, built.robot.name, built.robot.joint_names)
    safety = {n: SafetyFilter(built.robot, safety_cfg) for n in built.retargeters}
    loop = TeleopLoop(source, built.robot, built.retargeters, built.sinks, safety, rate=rate, recorder=recorder,
                      max_failures=cfg.max_failures)
    duration = args.duration if args.duration is not None else cfg.duration
    summary = _run_until_stopped(loop, source, duration, status=not args.quiet)
    if record is not None:
        summary["recording"] = str(record)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary, rate, record)
    failed = ([str(loop.held_error(n)) for n in summary["held_retargeters"]] + summary["sink_errors"]
              + [f"retargeter {n!r} was still in its step when the run ended" for n in summary["stuck_retargeters"]])
    for line in failed:
        print(f"error: {line}", file=sys.stderr)
    return 1 if failed else 0
