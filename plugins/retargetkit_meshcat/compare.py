"""``retargetkit compare``: every retargeter of a pipeline on one source, side by side in meshcat."""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import time
from pathlib import Path

from retargetkit.errors import RetargetkitError


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def compute(pipeline: str, overrides=(), quiet: bool = False):
    """Run the pipeline's retargeters on its source (its sinks are not built); a :class:`CompareData`."""
    from retargetkit.pipeline import build_pipeline, load_pipeline
    from retargetkit.retargeting.targets import TargetBuilder

    from .scene import CompareData

    spec = load_pipeline(pipeline, overrides)
    spec = dataclasses.replace(spec, sinks=[])
    built = build_pipeline(spec)  # bad pipelines fail here, before anything is printed
    if not quiet:
        _say(f"retargeting {pipeline} with {', '.join(built.retargeters)} ...")
    try:
        motion = built.source.read()
        builder = TargetBuilder(built.robot, motion.skeleton)
        targets = builder.build(motion)
        world = builder.human_world(motion)
        trajectories = {}
        for name, rt in built.retargeters.items():
            t0 = time.perf_counter()
            trajectories[name] = rt.retarget(motion)
            if not quiet:
                _say(f"  {name}: {motion.n_frames} frames in {time.perf_counter() - t0:.1f} s")
        robot_targets = {}
        if built.robot.floating_base:  # world targets: the root travels, the upper body's go with it
            robot_targets = {name: _whole_body_targets(built.robot, motion, rt)
                             for name, rt in built.retargeters.items()}
            targets = next(iter(robot_targets.values()), targets)
    finally:
        built.source.close()
    return CompareData(built.robot, motion, targets, trajectories, world,
                       info={"pipeline": str(pipeline), "robot": built.robot.name}, robot_targets=robot_targets)


def _whole_body_targets(robot, motion, retargeter):
    """A floating base's world targets of ``retargeter`` (``whole_body`` holds the root, the scale and
    the ground): its own where it has them, else the default whole-body builder's."""
    from retargetkit.retargeting.targets import TargetBuilder
    from retargetkit.retargeting.whole_body import WholeBodyTargetBuilder

    tg = retargeter.targets(motion)
    if tg is not None and getattr(tg, "whole_body", None) is not None:
        return tg
    skeleton = motion.skeleton
    upper = TargetBuilder(robot, skeleton, heading="per_frame")
    return WholeBodyTargetBuilder(robot, skeleton, upper).build(motion).upper


def _scene(args, data):
    from .scene import CompareScene

    return CompareScene(data, traces=args.traces, max_fps=args.fps)


def write_static(scene, path: Path, repetitions: int = 1) -> Path:
    import meshcat

    from .static import RecordingWindow, static_html

    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    # playing from the start also lets the time scrubber move the figures right away (meshcat
    # only applies clips that have been played)
    scene.draw(vis, play=True, repetitions=repetitions)
    d = scene.data
    caption = (f"{d.robot.name}: human + {', '.join(scene.names)} | {scene.summary()['duration_s']:.1f} s at "
               f"{scene.fps:g} fps | Controls > Animations: play / pause / time")
    info = scene.summary() | {"robot": d.robot.name}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(static_html(window, f"retargetkit compare: {', '.join(scene.names)}", caption, info),
                    encoding="utf-8")
    return path


def _check_ports(server, verbose: bool) -> None:
    from .server import is_loopback

    socks = server.listening()
    bad = [f"{a}:{p}" for a, p in socks if not is_loopback(a)]
    if verbose:
        listing = ", ".join(f"{a}:{p}" for a, p in socks) or "none found"
        print(f"meshcat server pid {server.pid} listens on: {listing}", flush=True)
    if bad:
        raise RetargetkitError(f"the meshcat server listens beyond localhost ({', '.join(bad)}); stopped it")
    if verbose:
        if not socks:
            raise RetargetkitError("--port-check: found no listening socket of the meshcat server")
        print(f"port check ok: all {len(socks)} listening sockets are on 127.0.0.1", flush=True)


def serve(scene, args) -> int:
    from .server import LocalMeshcatServer

    server = LocalMeshcatServer()
    stop = {"why": None}

    def on_signal(signum, frame):
        stop["why"] = signal.Signals(signum).name
        raise KeyboardInterrupt

    previous = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    for s in previous:
        signal.signal(s, on_signal)
    try:
        server.start()
        _check_ports(server, args.port_check)
        scene.draw(server.vis, play=True, repetitions=args.repeat)
        url = server.web_url
        print(f"meshcat viewer: {url}  (server pid {server.pid}; Ctrl-C to stop)", flush=True)
        if not args.no_open:
            import webbrowser

            try:
                webbrowser.open(url, new=2)
            except Exception:
                pass
        deadline = None if args.duration is None else time.monotonic() + args.duration
        while deadline is None or time.monotonic() < deadline:
            if not server.alive():
                raise RetargetkitError(f"the meshcat server (pid {server.pid}) exited: {' | '.join(server.log[-3:])}")
            time.sleep(0.1)
    except KeyboardInterrupt:
        stop["why"] = stop["why"] or "Ctrl-C"
    finally:
        pid = server.pid
        server.stop()
        for s, h in previous.items():
            signal.signal(s, h)
        if pid is not None:
            why = f" ({stop['why']})" if stop["why"] else ""
            print(f"meshcat server (pid {pid}) stopped{why}", flush=True)
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    if args.duration is not None and args.duration < 0:
        raise RetargetkitError("--duration must be >= 0 seconds")
    if args.fps <= 0:
        raise RetargetkitError("--fps must be > 0")
    if args.repeat < 1:
        raise RetargetkitError("--repeat must be >= 1")
    data = compute(args.pipeline, args.set or [], quiet=args.quiet)
    scene = _scene(args, data)
    summary = scene.summary()
    if summary["skipped_geoms"]:
        _say("note: geoms not drawn (no meshcat primitive): "
             + ", ".join(f"{k} x{v}" for k, v in summary["skipped_geoms"].items()))
    if args.static:
        path = write_static(scene, Path(args.static), args.repeat)
        size = path.stat().st_size / 1e6
        walk = ""
        if summary["walking"]:
            walk = "; the robots walk (root travel " + ", ".join(
                f"{n} {m:.2f} m" for n, m in summary["root_travel_m"].items()) + ")"
        print(f"wrote {path} ({size:.1f} MB): human + {', '.join(scene.names)}, {summary['frames']} frames "
              f"at {scene.fps:g} fps{walk}; open it in a browser (works offline)")
        return 0
    return serve(scene, args)


def add_parser(sub) -> None:
    p = sub.add_parser("compare", help="show every retargeter of a pipeline side by side with the human (meshcat)",
                       description="Run the pipeline's retargeters on its source and show the human and one robot "
                                   "per retargeter side by side in meshcat, with synchronized playback (meshcat's "
                                   "Animations panel: play, pause, time). The server listens on 127.0.0.1 only.")
    p.add_argument("pipeline", help="pipeline YAML (its sinks are ignored)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a pipeline key, e.g. source.stop=3")
    p.add_argument("--static", metavar="FILE.html", help="write one self-contained offline HTML file instead of serving")
    p.add_argument("--traces", action="store_true", help="draw the head and hand paths (robots, targets, human)")
    p.add_argument("--no-open", action="store_true", help="do not open a browser")
    p.add_argument("--port-check", action="store_true",
                   help="print the server's listening sockets and fail unless all are on 127.0.0.1")
    p.add_argument("--duration", type=float, metavar="S", help="serve for S seconds, then stop (default: until Ctrl-C)")
    p.add_argument("--fps", type=float, default=30.0, help="animation keyframe rate cap (default 30)")
    p.add_argument("--repeat", type=int, default=1, metavar="N", help="play the clip N times when the page opens")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_compare)
