"""The whole body next to a peer: retargetkit's mink and placo and holosoma-retargeting on the same
clips, scored by holosoma's own evaluator and by retargetkit's metrics, timed per frame.

Usage::

    python benchmarks/whole_body.py                          # 20 Bandai clips, first 90 frames each
    python benchmarks/whole_body.py --clips 4 --frames 60    # a quick look
    python benchmarks/whole_body.py --no-peer                # retargetkit only (no peer venv needed)
    python benchmarks/whole_body.py --json out.json

The peer runs in its own venv (``benchmarks/holosoma_peer.py``: created when missing, ``mujoco<4``
pinned, since with MuJoCo 4 its hinges never move). Each clip is read from ``../shared`` (skipped
with a message when absent), cut to its first ``--frames`` frames, written as the peer's input
(world joint positions), retargeted by the peer and by each retargetkit retargeter onto the whole
G1 (``robots/g1``), and every output is written in the peer's result format so that **its**
evaluator scores all of them: penetration (frames with a geom more than 1 cm below the floor) and
foot sliding (contact frames, by its rule from the human toes, whose robot toe moves more than
1 cm in one frame). retargetkit's own metrics (``evaluation/whole_body.py``: toe sliding above
1 cm/s, floating, penetration) are computed on every output too, the peer's included.
The peer's own demo sequences (OMOMO, SMPL-H world joint positions, ``demo_data/OMOMO_new``) go
to retargetkit as a motion of those positions, read as the ``positions`` source reads them (layout
``omomo``, :meth:`retargetkit.kinematics.motion.Motion.from_positions`; no bone rotations, so no hand
orientation task).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from benchmarks import holosoma_peer as peer  # noqa: E402

#: locomotion and gestures, bandai2 and bandai1: every content with the legs or the arms moving
CLIPS = tuple(f"bandai2/dataset-2_{c}.bvh" for c in (
    "walk_active_001", "walk_normal_001", "walk_feminine_001", "run_active_001", "run_normal_001",
    "walk-turn-left_active_001", "walk-turn-left_normal_001", "walk-turn-right_active_001",
    "walk-turn-right_normal_001", "wave-both-hands_normal_001", "wave-left-hand_feminine_001",
    "wave-right-hand_active_001", "raise-up-both-hands_feminine_001", "raise-up-left-hand_normal_001",
    "raise-up-right-hand_active_001")) + tuple(f"bandai1/dataset-1_{c}.bvh" for c in (
        "dash_happy_001", "walk-back_normal_001", "walk-left_normal_001", "walk-right_active_001", "bye_normal_001",
        "slash_normal_001", "respond_normal_001"))
#: clips the whole body's levers were never chosen on: other styles and takes of the same contents,
#: and bandai1 contents outside CLIPS (``--clips-set held-out``)
HELD_OUT = tuple(f"bandai2/dataset-2_{c}.bvh" for c in (
    "walk_elderly_001", "walk_youthful_001", "run_elderly_003", "run_exhausted_006", "walk-turn-left_masculine_001",
    "walk-turn-right_youthful_001")) + tuple(f"bandai1/dataset-1_{c}.bvh" for c in (
        "walk_giant_002", "walk_chimpira_002", "run_angry_001", "dash_old_001", "walk-back_sad_001",
        "walk-right_tired_001", "walk-left_proud_001", "byebye_happy_001"))
#: a second held-out set, kept blind after HELD_OUT was used to set the swing cap and the lag waiver
#: (``--clip-set blind``)
BLIND = tuple(f"bandai2/dataset-2_{c}.bvh" for c in (
    "walk_masculine_001", "walk_exhausted_001", "run_youthful_001", "walk-turn-left_elderly_001",
    "walk-turn-right_exhausted_001")) + tuple(f"bandai1/dataset-1_{c}.bvh" for c in (
        "walk_old_002", "run_sad_001", "walk-left_happy_001", "walk-back_proud_001", "dash_tired_001"))
RETARGETERS = ("mink", "placo")
def demo_motion(path: Path):
    """One of the peer's OMOMO demo sequences (``<task>.pt``: a float tensor, columns 162:318 the 52
    SMPL-H joints in metres, z up, 30 fps) as a retargetkit motion, read by the ``positions`` source's
    reader (layout ``omomo``: its joint order, tree and roles)."""
    from retargetkit_positions.layouts import LAYOUTS
    from retargetkit_positions.source import read_positions

    return read_positions(path, LAYOUTS["omomo"], fps=30.0, units="m", up="Z")


def task_name(clip: str) -> str:
    return Path(clip).stem.replace("dataset-1_", "b1_").replace("dataset-2_", "b2_")


#: ``whole_body`` settings given to every retargetkit retargeter (``--whole-body KEY=VALUE``)
WHOLE_BODY: dict = {}


def retarget(robot, name: str, motion, scale: float | None = None):
    """``(trajectory, ms per frame, retargeter, metrics)`` of one retargetkit retargeter on ``motion``
    (``scale``: the whole body's human-to-robot scale; None: its own, from the leg lengths)."""
    from retargetkit import registry
    from retargetkit.context import BuildContext
    from retargetkit.evaluation.metrics import evaluate

    ctx = BuildContext(robot=robot, human=motion.skeleton, fps=motion.fps, key=name)
    whole_body = dict(WHOLE_BODY, **({} if scale is None else {"scale": float(scale)}))
    config = {"type": name, "whole_body": whole_body} if whole_body else {"type": name}
    rt = registry.build("retargeter", name, config, ctx)
    rt.retarget(motion.slice(0, min(5, motion.n_frames)))  # warm-up
    t0 = time.thread_time()
    traj = rt.retarget(motion)
    ms = 1000.0 * (time.thread_time() - t0) / motion.n_frames
    m = evaluate(robot, traj, rt.targets(motion))
    return traj, ms, rt, m


def our_figures(w: dict) -> dict:
    """The table's figures of retargetkit's whole-body metrics ``w``: the feet on the floor, and how
    far the soles (from their hips) and the root are from their targets (a foot that is stuck,
    or lands far from where the human's does, slides by no rule)."""
    out = {k: w[k] for k in ("foot_sliding_share", "floating_share", "penetration_share", "penetration_max_m")}
    out["foot_error_cm"] = max(v["mean"] for v in w["foot_error_cm"].values())
    out["foot_error_max_cm"] = max(v["max"] for v in w["foot_error_cm"].values())
    out["root_error_cm"] = 100.0 * w["root_error_m"]["mean"]
    return out


def ours_on_peer(robot, traj, rt, motion) -> dict:
    """retargetkit's whole-body figures of a trajectory against ``rt``'s targets of ``motion``."""
    from retargetkit.evaluation.whole_body import whole_body_metrics

    out = our_figures(whole_body_metrics(robot, traj, rt.targets(motion).whole_body))
    out["root_error_cm"] = float("nan")  # the peer places its root from an origin of its own: no common target
    return out


def peer_trajectory(robot, npz: Path, times: np.ndarray):
    """The peer's result as a retargetkit trajectory on ``robot`` (its 29 hinges by name)."""
    from retargetkit.trajectory import JointTrajectory

    d = np.load(npz)
    qpos = d["qpos"][: len(times)]
    q = np.tile(robot.home, (len(qpos), 1))
    for i, n in enumerate(peer.PEER_G1_JOINTS):
        q[:, robot.joint_index(n)] = qpos[:, 7 + i]
    q = np.clip(q, robot.joint_ranges[:, 0], robot.joint_ranges[:, 1])  # its model's ranges are wider
    return JointTrajectory(robot.joint_names, times[: len(qpos)], q, root_pos=qpos[:, :3], root_quat=qpos[:, 3:7])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=20, help=f"how many clips of the set ({len(CLIPS)} in CLIPS)")
    ap.add_argument("--clip-set", choices=("default", "held-out", "blind"), default="default",
                    help=f"CLIPS, HELD_OUT ({len(HELD_OUT)} clips) or BLIND ({len(BLIND)} clips no lever was chosen on)")
    ap.add_argument("--frames", type=int, default=90, help="each clip's first N frames (30 fps)")
    ap.add_argument("--retargeters", default=",".join(RETARGETERS))
    ap.add_argument("--robot", default="g1", help="the whole-body bundle (an installed name or a bundle folder), "
                    "e.g. one drafted by robot init from the peer's own G1 model, so that both are scored on the "
                    "same geometry")
    ap.add_argument("--no-peer", action="store_true", help="retargetkit only")
    ap.add_argument("--peer-eval-only", action="store_true",
                    help="score retargetkit's outputs with the peer's evaluator, without running its retargeter")
    ap.add_argument("--names", default=None, metavar="CLIP,...",
                    help="these clips (paths under ../shared/data/human, e.g. bandai1/dataset-1_run_sad_001.bvh) "
                         "instead of --clip-set")
    ap.add_argument("--demo", action=argparse.BooleanOptionalAction, default=True,
                    help="also the peer's OMOMO demo sequences (default on)")
    ap.add_argument("--demo-scale", choices=("peer", "ours"), default="peer",
                    help="the human-to-robot scale on the peer's demos: its own (1.32 / the subject's height, as "
                         "its evaluator scales the human toes it compares with) or ours (from the leg lengths); "
                         "on the Bandai clips the peer's input is written at ours")
    ap.add_argument("--whole-body", action="append", default=[], metavar="KEY=VALUE",
                    help="a whole_body setting for retargetkit's retargeters (repeatable), e.g. foot_orientation=50")
    ap.add_argument("--holosoma-venv", default=None)
    ap.add_argument("--reuse-peer", default=None, metavar="JSON",
                    help="take the peer's outputs already in --out and their timings from this earlier result "
                         "(the peer runs at about 1 frame/s; its part does not change with retargetkit's)")
    ap.add_argument("--out", default="/tmp/rk/whole_body_bench", help="work folder")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    import yaml

    for item in args.whole_body:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--whole-body {item!r}: expected KEY=VALUE")
        WHOLE_BODY[key.strip()] = yaml.safe_load(value)
    if not peer.HUMAN.is_dir():
        print(f"skipped: ../shared not found ({peer.HUMAN} is absent; the clips live next to the repository)")
        return 0
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import profile_motion
    from retargetkit.robots.bundle import get_robot

    robot = get_robot(args.robot)
    out = Path(args.out)
    data_dir = out / "in"
    chosen = {"default": CLIPS, "held-out": HELD_OUT, "blind": BLIND}[args.clip_set]
    if args.names:
        chosen = tuple(c.strip() for c in args.names.split(",") if c.strip())
        missing = [c for c in chosen if not (peer.HUMAN / c).is_file()]
        if missing:
            ap.error(f"--names: not under {peer.HUMAN}: {', '.join(missing)}")
    clips = [c for c in chosen if (peer.HUMAN / c).is_file()][: args.clips]
    peer.prepare_clips(clips, data_dir, frames=args.frames)
    names = [r.strip() for r in args.retargeters.split(",") if r.strip()]
    run_peer = not (args.no_peer or args.peer_eval_only)
    rows: dict[str, dict] = {n: {} for n in names + (["holosoma"] if run_peer else [])}
    motions = {}
    for clip in clips:
        task = task_name(clip)
        m = profile_motion(read_bvh(peer.HUMAN / clip))
        m = m.resample(peer.PEER_FPS) if abs(m.fps - peer.PEER_FPS) > 1e-3 else m
        motions[task] = m = m.slice(0, min(args.frames, m.n_frames))
        for n in names:
            traj, ms, rt, metrics = retarget(robot, n, m)
            peer.write_peer_format(out / n, task, m.fps, traj.root_pos, traj.root_quat, robot.joint_names, traj.q)
            w = metrics["whole_body"]
            rows[n][task] = {"ms_per_frame": ms, "frames": m.n_frames, "ours": our_figures(w),
                             "joint_limit_violations": metrics["joint_limit_violations"],
                             "ground_fallbacks": traj.info.get("whole_body", {}).get("ground_fallbacks")}
            print(f"{n:9s} {task:40s} {ms:6.2f} ms/frame  sliding {100 * w['foot_sliding_share']:.1f}%  "
                  f"below floor {100 * w['penetration_share']:.1f}%", file=sys.stderr)
    evals = {}
    if not args.no_peer:
        venv = peer.ensure_venv(args.holosoma_venv)
        evals = {n: peer.evaluate(out / n, data_dir, venv=venv) for n in names}
    if run_peer:
        timings = _peer_timings(args.reuse_peer, [task_name(c) for c in clips], out / "holosoma", data_dir, venv)
        evals["holosoma"] = peer.evaluate(out / "holosoma", data_dir, venv=venv)
        from retargetkit_mink.retargeter import MinkRetargeter

        for task, t in timings.items():
            if not t.get("ok"):
                continue
            m = motions[task]
            traj = peer_trajectory(robot, out / "holosoma" / f"{task}.npz", m.times)
            rt = MinkRetargeter(robot, m.skeleton)  # only for the human's contacts and targets
            rows["holosoma"][task] = {"ms_per_frame": t.get("cpu_ms_per_frame") or t.get("ms_per_frame"),
                                      "frames": t["frames"], "ours": ours_on_peer(robot, traj, rt, m)}
    if args.demo and run_peer:
        demo_dir = peer.demo_data_dir(venv)
        tasks = [t for t in peer.DEMO_TASKS if (demo_dir / f"{t}.pt").is_file()]
        scales = peer.demo_scales(tasks, venv) if args.demo_scale == "peer" else {}
        for task in tasks:
            m = motions[task] = demo_motion(demo_dir / f"{task}.pt")
            for n in names:
                traj, ms, rt, metrics = retarget(robot, n, m, scales.get(task))
                peer.write_peer_format(out / f"{n}_demo", task, m.fps, traj.root_pos, traj.root_quat,
                                       robot.joint_names, traj.q)
                w = metrics["whole_body"]
                rows[n][task] = {"ms_per_frame": ms, "frames": m.n_frames, "demo": True,
                                 "scale": traj.info["whole_body"]["scale"], "ours": our_figures(w),
                                 "ground_fallbacks": traj.info["whole_body"]["ground_fallbacks"],
                                 "joint_limit_violations": metrics["joint_limit_violations"]}
                print(f"{n:9s} {task:40s} {ms:6.2f} ms/frame  sliding {100 * w['foot_sliding_share']:.1f}%", file=sys.stderr)
        for n in names:
            for task, e in peer.evaluate(out / f"{n}_demo", demo_dir, venv=venv).get("tasks", {}).items():
                rows[n][task]["holosoma_eval"] = e
        timings = _peer_timings(args.reuse_peer, tasks, out / "holosoma_demo", demo_dir, venv)
        ev = peer.evaluate(out / "holosoma_demo", demo_dir, venv=venv)
        from retargetkit_mink.retargeter import MinkRetargeter

        for task, t in timings.items():
            if t.get("ok"):
                m = motions[task]
                traj = peer_trajectory(robot, out / "holosoma_demo" / f"{task}.npz", m.times)
                rows["holosoma"][task] = {"ms_per_frame": t.get("cpu_ms_per_frame") or t.get("ms_per_frame"),
                                          "frames": t["frames"], "demo": True,
                                          "ours": ours_on_peer(robot, traj, MinkRetargeter(robot, m.skeleton), m),
                                          "holosoma_eval": ev.get("tasks", {}).get(task)}
    for n, ev in evals.items():
        for task, e in ev.get("tasks", {}).items():
            if task in rows[n]:
                rows[n][task]["holosoma_eval"] = e
    summary = {}
    for key, per_all in [(f"{n}", rows[n]) for n in rows]:
        for label, demo in (("clips", False), ("demo", True)):
            per = {t: r for t, r in per_all.items() if bool(r.get("demo")) == demo}
            if per:
                summary[f"{key} ({label})"] = _summary(per, bool(evals))
    print(f"\nwhole body on {robot.name}, {len(clips)} clips x first {args.frames} frames and the peer's demo sequences, "
          "1 thread (CPU ms per frame)")
    _print(summary)
    result = {"clips": clips, "frames": args.frames, "summary": summary, "rows": rows}
    path = Path(args.json) if args.json else out / "whole_body.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1, default=str))
    print(f"wrote {path}", file=sys.stderr)
    return 0


def _peer_timings(reuse: str | None, tasks: list[str], res_dir: Path, data_dir: Path, venv) -> dict:
    """The peer's per-task timings: its outputs already in ``res_dir`` with their timings from an
    earlier result JSON (``reuse``), the other tasks run now."""
    old = json.loads(Path(reuse).read_text())["rows"].get("holosoma", {}) if reuse else {}
    out = {t: {"ok": True, "frames": old[t]["frames"], "cpu_ms_per_frame": old[t]["ms_per_frame"]}
           for t in tasks if t in old and (res_dir / f"{t}.npz").is_file()}
    todo = [t for t in tasks if t not in out]
    if todo:
        out.update(peer.run_peer(todo, res_dir, data_dir=data_dir, venv=venv))
    return out


def _summary(per: dict, scored: bool) -> dict:
    """Means over clips (the holosoma evaluator's figures and ours); CPU ms per frame weighted by frames."""
    done = [r for r in per.values() if r.get("holosoma_eval")]
    frames = sum(r["frames"] for r in per.values())
    s = {"clips": len(per), "frames": frames,
         "ms_per_frame": float(sum(r["ms_per_frame"] * r["frames"] for r in per.values()) / frames),
         # means over clips; the worst of each clip's worst for the maxima
         "ours": {k: float((np.max if "max" in k else np.mean)([r["ours"][k] for r in per.values()]))
                  for k in next(iter(per.values()))["ours"]},
         "joint_limit_violations": int(sum(r.get("joint_limit_violations", 0) for r in per.values()))}
    if done and scored:
        e = [r["holosoma_eval"] for r in done]
        s["holosoma_eval"] = {
            "penetration_fraction": float(np.mean([x["penetration_fraction"] for x in e])),
            "penetration_max_depth_m": float(max(x["penetration_max_depth_m"] for x in e)),
            "sliding_fraction": float(np.mean([x["sliding_fraction"] for x in e])),
            "sliding_frames": int(sum(x["sliding_frames"] for x in e)),
            "contact_frames": int(sum(x["contact_frames"] for x in e))}
    return s


def _print(summary: dict) -> None:
    print(f"{'':18s} {'':>9s}  {'holosoma evaluator':^36s}  {'retargetkit metrics':^36s}  {'cm from targets':^22s}")
    print(f"{'':18s} {'ms/frame':>9s}  {'penetration':>11s} {'max cm':>7s} {'sliding':>8s} {'(frames)':>8s}  "
          f"{'sliding':>8s} {'floating':>8s} {'below':>8s} {'max cm':>8s}  {'feet':>6s} {'worst':>6s} {'root':>6s}")
    for n, s in summary.items():
        e, o = s.get("holosoma_eval"), s["ours"]
        ev = (f"{e['penetration_fraction']:11.3f} {100 * e['penetration_max_depth_m']:7.1f} {e['sliding_fraction']:8.3f} "
              f"{e['sliding_frames']:>3d}/{e['contact_frames']:<4d}") if e else f"{'-':>11s} {'-':>7s} {'-':>8s} {'-':>8s}"
        print(f"{n:18s} {s['ms_per_frame']:9.2f}  {ev}  {o['foot_sliding_share']:8.3f} {o['floating_share']:8.3f} "
              f"{o['penetration_share']:8.3f} {100 * o['penetration_max_m']:8.1f}  {o['foot_error_cm']:6.1f} "
              f"{o['foot_error_max_cm']:6.1f} {o['root_error_cm']:6.1f}")


if __name__ == "__main__":
    sys.exit(main())
