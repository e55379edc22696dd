"""``retargetkit eval CONFIG.yaml``: retargeters compared on a set of held-out human clips.

An evaluation file names a robot, a set of human BVH clips and retargeters::

    robot: torobo
    human:
      dir: ../shared/data/human/bandai2
      profile: bandai                 # default: detected from the joints
      split: plugins/retargetkit_gan/splits/bandai2.json   # JSON: subset name -> file names
      subset: eval                    # which list of the split (default eval)
      # subsets: [test, unseen]       # or several lists, each summarised on its own (side by side)
      clips: 20                       # that many, spread evenly over the sorted names
      # names: [a.bvh, b.bvh]         # or an explicit list (instead of split)
      # heading: per_frame            # the yaw removed from the human reference (default per_frame;
                                      # low_pass keeps a hip twist in it, see TargetBuilder)
    retargeters: [{type: gan, checkpoint: runs/gan/torobo_bandai2/best.safetensors}, {type: mink}, {type: placo}]

``dir`` may be a list of folders, searched in order for each clip (e.g. both
Bandai datasets for the leave-content-out split, whose ``test`` list is the
in-distribution report and ``unseen`` the motion contents never trained on).
Without ``split`` and ``names`` every ``*.bvh`` of ``dir`` is used. Paths are
taken as typed (relative to the current directory), else relative to the
evaluation file's folder or a folder above it. Retargeters are built through
the registry exactly as in a pipeline (``type`` plus the plugin's own keys,
optional ``name``); they are rebuilt whenever a clip's skeleton differs from
the previous clip's.

Metrics per retargeter and clip (:func:`evaluate_clip`):

* ``ee_error_cm`` per role (head, left_hand, right_hand): limb-relative
  end-effector error against the human (:mod:`retargetkit.evaluation.limb_error`: each
  end effector relative to its limb base, human vectors scaled by the
  limb-length ratio, one Kabsch rotation, RMS cm at the robot's scale);
* ``ee_target_error_cm`` per role: RMS distance (cm) of the robot's head and
  hand (palm) frames to the IK target builder's targets
  (:class:`retargetkit.retargeting.targets.TargetBuilder`: root-relative, no alignment;
  what the IK retargeters minimise);
* ``cycle_error_mm``: for a retargeter that can map its robot motion back to
  the human (an optional method ``cycle_error_mm(motion, trajectory) -> float``,
  see :class:`Reconstructs`): human -> robot (its output trajectory, as
  executed) -> human, mean over the human's non-root joints, root at the
  origin, mm at the human's scale; ``None`` for the others;
* ``joint_limit_violations`` (joint-frames outside the range),
  ``velocity_limit_violations``, ``jerk_rms`` (rad/s^3), ``self_collision_frames``,
  ``ms_per_frame`` (wall time of the offline retarget call).

Summaries (:func:`summarise`), overall, per subset (``subsets``) and per motion
content (``contents``, from the file names: :func:`retargetkit.evaluation.splits.clip_content`):
per-clip errors averaged over clips, except
``cycle_error_mm``, which is averaged over all frames (clips weighted by their
length, as the GAN trainer's validation does) and ``jerk_rms`` (RMS over all
frames); violation counts are summed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from retargetkit import registry
from retargetkit.config import Checker, apply_overrides, load_yaml
from retargetkit.context import BuildContext
from retargetkit.errors import ConfigError, RetargetkitError
from retargetkit.evaluation.limb_error import EE_ROLES, human_limbs, limb_relative_errors_cm, robot_limbs, robot_positions_m
from retargetkit.kinematics.motion import Motion
from retargetkit.pipeline.spec import StageSpec, _stage
from retargetkit.retargeter import Retargeter
from retargetkit.evaluation.splits import clip_content, find_clip, spread

TOP_KEYS = ("robot", "human", "retargeters", "name", "description")
HUMAN_KEYS = ("dir", "profile", "split", "subset", "subsets", "clips", "names", "heading")


@runtime_checkable
class Reconstructs(Protocol):
    """A retargeter that can map its robot motion back onto the human (e.g. the GAN)."""

    def cycle_error_mm(self, motion: Motion, trajectory: Any = None) -> float:
        """Human -> robot -> human error of ``motion`` through ``trajectory`` (the
        retargeter's output for it, as the robot executes it): mean over the human's
        non-root joints, root at the origin, mm at the human's scale."""


@dataclass
class EvalSpec:
    """A validated evaluation file (retargeters not yet built)."""

    path: Path | None
    robot: str
    human_dir: Path
    profile: str | None
    clips: list[str]
    retargeters: list[StageSpec]
    name: str = "eval"
    raw: dict[str, Any] = field(default_factory=dict)
    #: subset name -> its clips, when the file asks for several subsets (``human.subsets``)
    subsets: dict[str, list[str]] = field(default_factory=dict)
    #: every folder searched for a clip (``human_dir`` first)
    human_dirs: list[Path] = field(default_factory=list)
    #: the heading removed from the human reference (``human.heading``, see TargetBuilder)
    heading: str = "per_frame"

    def clip_path(self, name: str) -> Path:
        return find_clip(name, self.human_dirs or [self.human_dir]) or self.human_dir / name


def _resolve(p: str, base: Path | None) -> Path:
    """A path as typed (relative to the current directory), else relative to the
    evaluation file's folder or a folder above it (as the GAN's config files resolve)."""
    q = Path(p).expanduser()
    if q.is_absolute() or q.exists() or base is None:
        return q
    for b in [base.parent, *base.resolve().parent.parents]:
        if (b / q).exists():
            return b / q
    return q


def _split_names(c: Checker, base: Path | None, subset: str | None = None) -> list[str]:
    import json

    path = _resolve(c.get("split", types=str), base)
    if subset is None:
        subset = c.get("subset", "eval", types=str)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise c.error(f"split file {path} not found", "human.split") from None
    except (OSError, ValueError) as e:
        raise c.error(f"cannot read split file {path}: {e}", "human.split") from None
    lists = {k: v for k, v in data.items() if isinstance(v, list)} if isinstance(data, dict) else {}
    if subset not in lists:
        raise c.error(f"split {path} has no list {subset!r} (lists: {', '.join(lists) or 'none'})", "human.subset")
    return [str(n) for n in lists[subset]]


def _clip_names(c: Checker, hdirs: list[Path], base: Path | None, all_files: bool, n_clips: int | None,
                subset: str | None = None) -> list[str]:
    m = c.mapping()
    if not all_files and "names" in m and "split" in m:
        raise c.error("give either names or split, not both", "human.names")
    if not all_files and "names" in m:
        names = c.get("names", types=list)
        if not names or not all(isinstance(n, str) for n in names):
            raise c.error("expected a non-empty list of BVH file names", "human.names")
    elif not all_files and "split" in m:
        names = _split_names(c, base, subset)
    else:
        names = sorted({p.name for d in hdirs for p in d.glob("*.bvh")})
        if not names:
            raise c.error(f"no *.bvh files in {', '.join(map(str, hdirs))}", "human.dir")
    if n_clips is None and not all_files:
        n = c.number("clips", None, minimum=1)
        n_clips = None if n is None else int(n)
    names = spread(names, n_clips)
    for n in names:
        if find_clip(n, hdirs) is None:
            raise c.error(f"clip {n} not found in {', '.join(map(str, hdirs))}",
                          "human.names" if "names" in m else "human.split")
    return names


def parse_eval(data: Any, path: str | Path | None = None, human_dir: str | None = None,
               n_clips: int | None = None) -> EvalSpec:
    """Validate an evaluation mapping; ``human_dir`` replaces ``human.dir`` and selects
    all of its BVH files (``n_clips`` then spreads a subset)."""
    p = str(path) if path is not None else None
    if data is None:
        raise ConfigError("evaluation file is empty", p)
    if n_clips is not None and n_clips < 1:
        raise ConfigError(f"--clips {n_clips}: expected at least 1")
    c = Checker(data, p, "")
    c.mapping()
    c.only(TOP_KEYS)
    robot = c.get("robot", types=str)
    available = sorted(registry.all_registered("robot"))
    if robot not in available:
        raise ConfigError(f"unknown robot {robot!r} (installed: {', '.join(available) or 'none'})", p, "robot")
    hc = c.sub("human", {})
    hc.mapping()
    hc.only(HUMAN_KEYS)
    base = Path(p) if p else None
    if human_dir is not None:
        hdirs = [Path(human_dir).expanduser()]
        if not hdirs[0].is_dir():
            raise ConfigError(f"--human-dir {hdirs[0]}: not a folder")
    else:
        d = hc.get("dir", types=(str, list))
        if isinstance(d, list) and (not d or not all(isinstance(x, str) for x in d)):
            raise hc.error("expected a folder or a non-empty list of folders", "human.dir")
        hdirs = [_resolve(x, base) for x in ([d] if isinstance(d, str) else d)]
        for x in hdirs:
            if not x.is_dir():
                raise hc.error(f"human clip folder {x} not found", "human.dir")
    from retargetkit.retargeting.targets import HEADINGS

    heading = hc.choice("heading", HEADINGS, "per_frame")
    profile = hc.get("profile", None, types=str)
    if profile is not None:
        from retargetkit.humans.profiles import is_profile_path

        if is_profile_path(profile):  # a profile YAML next to the evaluation file
            profile = str(_resolve(profile, base))
    subsets: dict[str, list[str]] = {}
    if human_dir is None and "subsets" in hc.mapping():
        if "subset" in hc.mapping():
            raise hc.error("give either subset or subsets, not both", "human.subsets")
        want = hc.get("subsets", types=list)
        if not want or not all(isinstance(x, str) for x in want) or "split" not in hc.mapping():
            raise hc.error("expected a non-empty list of the split's list names (needs split:)", "human.subsets")
        for sub in want:
            subsets[sub] = _clip_names(hc, hdirs, base, False, n_clips, sub)
        clips = list(dict.fromkeys(n for v in subsets.values() for n in v))
    else:
        clips = _clip_names(hc, hdirs, base, human_dir is not None, n_clips)
    rts = c.get("retargeters", types=list)
    if not rts:
        raise ConfigError(f"needs at least one retargeter (installed: "
                          f"{', '.join(sorted(registry.all_registered('retargeter')))})", p, "retargeters")
    stages = [_stage("retargeter", r, f"retargeters[{i}]", p) for i, r in enumerate(rts)]
    seen: set[str] = set()
    for s in stages:
        if s.name in seen:
            raise ConfigError(f"two retargeters named {s.name!r}; give one a 'name:'", p, f"{s.key}.name")
        seen.add(s.name)
    name = c.get("name", Path(p).stem if p else "eval", types=str)
    return EvalSpec(Path(p) if p else None, robot, hdirs[0], profile, clips, stages, name, dict(data), subsets, hdirs,
                    heading)


def load_eval(path: str | Path, overrides: Sequence[str] = (), human_dir: str | None = None,
              n_clips: int | None = None) -> EvalSpec:
    """Read, override (``key=value``) and validate an evaluation file."""
    data = apply_overrides(load_yaml(path), overrides)
    return parse_eval(data, path, human_dir, n_clips)


# -- metrics ------------------------------------------------------------------------------
def cycle_error(retargeter: Any, motion: Motion, trajectory: Any = None) -> float | None:
    """The retargeter's own cycle error of ``motion`` (mm) through its output ``trajectory``,
    or None when it cannot reconstruct."""
    if not isinstance(retargeter, Reconstructs):
        return None
    v = retargeter.cycle_error_mm(motion, trajectory)
    return float(v) if v is not None and math.isfinite(float(v)) else None


def evaluate_clip(robot, retargeter: Any, motion: Motion, targets, human_pos: np.ndarray) -> dict[str, Any]:
    """Every metric of one retargeter on one clip (see the module docstring)."""
    from retargetkit.evaluation.metrics import (end_effector_errors_cm, hand_orientation_errors_deg, jerk, limit_violations, self_collisions,
                          velocity_feasible_share)

    t0 = time.perf_counter()
    traj = retargeter.retarget(motion)
    wall = time.perf_counter() - t0
    r_pos = robot_positions_m(robot, traj)
    ee = limb_relative_errors_cm(human_pos, human_limbs(motion.skeleton), r_pos, robot_limbs(robot))
    own = retargeter.targets(motion) if isinstance(retargeter, Retargeter) else None
    tgt = end_effector_errors_cm(robot, traj, own if own is not None else targets, EE_ROLES)
    lim = limit_violations(robot, traj)
    row: dict[str, Any] = {
        "frames": traj.n_frames,
        "ee_error_cm": ee,
        "ee_target_error_cm": {k: v["rms"] for k, v in tgt.items()},
        "hand_orientation_error_deg": {k: v["mean"] for k, v in hand_orientation_errors_deg(robot, traj, targets).items()},
        "velocity_feasible_share": velocity_feasible_share(robot, traj),
        "cycle_error_mm": cycle_error(retargeter, motion, traj),
        "joint_limit_violations": lim["joint_limit_violations"],
        "velocity_limit_violations": lim["velocity_limit_violations"],
        "nan_values": lim["nan_values"],
        "jerk_rms": jerk(traj)["jerk_rms"],
        "self_collision_frames": self_collisions(robot, traj)["self_collision_frames"],
        "ms_per_frame": 1000.0 * wall / max(traj.n_frames, 1),
    }
    raw = traj.info.get("beyond_limits_before_clamp")
    if isinstance(raw, (int, float)):
        row["beyond_limits_before_clamp"] = int(raw)
    return row


def summarise(rows: list[dict[str, Any]], n_joints: int) -> dict[str, Any]:
    """One retargeter's summary over its clip rows."""
    frames = np.array([r["frames"] for r in rows], float)
    out: dict[str, Any] = {"clips": len(rows), "frames": int(frames.sum())}
    for key in ("ee_error_cm", "ee_target_error_cm", "hand_orientation_error_deg"):
        roles = rows[0].get(key, {}) if rows else {}
        out[key] = {k: float(np.mean([r[key][k] for r in rows if k in r.get(key, {})])) for k in roles}
    if rows and all("velocity_feasible_share" in r for r in rows):
        out["velocity_feasible_share"] = float(np.sum([r["velocity_feasible_share"] * r["frames"] for r in rows])
                                               / max(frames.sum(), 1))
    cyc = [r["cycle_error_mm"] for r in rows]
    out["cycle_error_mm"] = (float(np.sum(np.array(cyc) * frames) / frames.sum())
                             if rows and all(v is not None for v in cyc) else None)
    for key in ("joint_limit_violations", "velocity_limit_violations", "nan_values", "self_collision_frames"):
        out[key] = int(sum(r[key] for r in rows))
    out["joint_limit_violation_fraction"] = out["joint_limit_violations"] / max(frames.sum() * n_joints, 1.0)
    jerks = np.array([r["jerk_rms"] for r in rows])
    out["jerk_rms"] = float(np.sqrt(np.sum(frames * jerks ** 2) / max(frames.sum(), 1)))
    out["ms_per_frame"] = float(np.sum([r["ms_per_frame"] * r["frames"] for r in rows]) / max(frames.sum(), 1))
    if rows and all("beyond_limits_before_clamp" in r for r in rows):
        out["beyond_limits_before_clamp_fraction"] = (sum(r["beyond_limits_before_clamp"] for r in rows)
                                                      / max(frames.sum() * n_joints, 1.0))
    return out


# -- runner -------------------------------------------------------------------------------
def _read_clip(spec: EvalSpec, name: str) -> Motion:
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import profile_motion

    m = read_bvh(str(spec.clip_path(name)))
    return profile_motion(m, spec.profile)


def run_evaluation(spec: EvalSpec, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run every retargeter on every clip; returns the JSON-ready result."""
    from retargetkit.robots.bundle import get_robot
    from retargetkit.retargeting.targets import TargetBuilder

    t_start = time.perf_counter()
    robot = get_robot(spec.robot)
    rows: dict[str, list[dict[str, Any]]] = {s.name: [] for s in spec.retargeters}
    built: dict[str, Any] = {}
    skeleton = builder = None
    for clip in spec.clips:
        motion = _read_clip(spec, clip)
        if skeleton is None or motion.skeleton != skeleton:
            skeleton = motion.skeleton
            ctx = BuildContext(robot=robot, human=skeleton, fps=motion.fps, config_path=spec.path)
            for s in spec.retargeters:
                ctx.key = s.key
                built[s.name] = registry.build("retargeter", s.type, s.config, ctx)
            builder = TargetBuilder(robot, skeleton, heading=spec.heading)
        targets = builder.build(motion)
        human_pos = builder.human_world(motion)
        for s in spec.retargeters:
            if progress:
                progress(f"{s.name} {clip}")
            row = evaluate_clip(robot, built[s.name], motion, targets, human_pos)
            rows[s.name].append({"clip": clip, **row})
    result: dict[str, Any] = {
        "name": spec.name,
        "config": str(spec.path) if spec.path else None,
        "robot": robot.name,
        "human": {"dir": str(spec.human_dir), "dirs": [str(d) for d in spec.human_dirs or [spec.human_dir]],
                  "profile": spec.profile, "clips": list(spec.clips),
                  **({"subsets": {k: list(v) for k, v in spec.subsets.items()}} if spec.subsets else {})},
        "retargeters": {},
    }
    for s in spec.retargeters:
        cfg = {k: v for k, v in s.config.items() if k != "type"}
        entry = {"type": s.type, "config": cfg, "summary": summarise(rows[s.name], robot.n_joints),
                 "clips": rows[s.name]}
        if spec.subsets:
            entry["subsets"] = {sub: summarise([r for r in rows[s.name] if r["clip"] in set(names)], robot.n_joints)
                                for sub, names in spec.subsets.items()}
        by_content: dict[str, list[dict[str, Any]]] = {}
        for r in rows[s.name]:
            by_content.setdefault(clip_content(r["clip"]), []).append(r)
        entry["contents"] = {c: summarise(v, robot.n_joints) for c, v in sorted(by_content.items())}
        result["retargeters"][s.name] = entry
    result["wall_s"] = time.perf_counter() - t_start
    return result


def to_json(result: Mapping[str, Any]) -> str:
    """The result as strict JSON: non-finite numbers (a retargeter that produced NaN) become null."""
    import json

    def clean(v: Any) -> Any:
        if isinstance(v, float):
            return v if math.isfinite(v) else None
        if isinstance(v, Mapping):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(result), indent=1, allow_nan=False)


# -- table --------------------------------------------------------------------------------
def _f(v: float | None, fmt: str = "{:.1f}") -> str:
    return "-" if v is None else fmt.format(v)


def format_table(result: Mapping[str, Any]) -> str:
    """The paper's Table I layout: rows = retargeters, columns = head / L hand / R hand, plus the rest;
    with several subsets, one block per subset (e.g. in-distribution ``test`` next to ``unseen``)."""
    h = result["human"]
    blocks: list[tuple[str, int, dict[str, Mapping[str, Any]]]] = []
    if h.get("subsets"):
        for sub, names in h["subsets"].items():
            blocks.append((f"subset {sub}: {len(names)} clips", len(names),
                           {n: r["subsets"][sub] for n, r in result["retargeters"].items()}))
    else:
        blocks.append((f"{len(h['clips'])} clips", len(h["clips"]),
                       {n: r["summary"] for n, r in result["retargeters"].items()}))
    lines: list[str] = []
    for title, _, sums in blocks:
        frames = next(iter(sums.values()))["frames"] if sums else 0
        lines += [f"{title} ({frames} frames) from {', '.join(h.get('dirs') or [h['dir']])} onto {result['robot']}",
                  f"{'':<12} {'ee error vs human (cm)':^22}  {'ee vs IK targets (cm)':^22}  {'hand deg':^11}"
                  f"  {'cycle':>6}  {'limit':>6}  {'vel.':>6}  {'vel.':>5}  {'self-':>6}  {'jerk':>8}  {'ms per':>6}",
                  f"{'retargeter':<12} {'head':>6} {'L hand':>7} {'R hand':>7}  {'head':>6} {'L hand':>7} {'R hand':>7}"
                  f"  {'L':>5} {'R':>5}  {'mm':>6}  {'viol.':>6}  {'viol.':>6}  {'feas.':>5}  {'coll.':>6}"
                  f"  {'rad/s^3':>8}  {'frame':>6}"]
        for name, s in sums.items():
            ee, tg, ori = s["ee_error_cm"], s["ee_target_error_cm"], s.get("hand_orientation_error_deg", {})
            feas = s.get("velocity_feasible_share")
            lines.append(
                f"{name:<12} {_f(ee.get('head')):>6} {_f(ee.get('left_hand')):>7} {_f(ee.get('right_hand')):>7}"
                f"  {_f(tg.get('head')):>6} {_f(tg.get('left_hand')):>7} {_f(tg.get('right_hand')):>7}"
                f"  {_f(ori.get('left_hand'), '{:.0f}'):>5} {_f(ori.get('right_hand'), '{:.0f}'):>5}"
                f"  {_f(s['cycle_error_mm']):>6}  {s['joint_limit_violations']:>6}  {s['velocity_limit_violations']:>6}"
                f"  {_f(None if feas is None else 100 * feas, '{:.0f}%'):>5}"
                f"  {s['self_collision_frames']:>6}  {s['jerk_rms']:>8.0f}"
                f"  {s['ms_per_frame']:>6.2f}")
        lines.append("")
    lines.append("ee error: limb-relative (each end effector from its limb base, limb-length scaled, one rotation);"
                 " ee vs IK targets: head/palm frames vs each retargeter's own targets (else the scaled-human ones);"
                 " hand deg: hand orientation vs the human hand's (mean); cycle: human -> robot -> human"
                 " (retargeters that can reconstruct); violations in joint-frames; vel. feas.: frames with no joint"
                 " at its velocity limit; self-coll. in frames")
    return "\n".join(lines)


__all__ = ["EvalSpec", "Reconstructs", "load_eval", "parse_eval", "run_evaluation", "evaluate_clip", "summarise",
           "format_table", "to_json", "spread", "cycle_error", "RetargetkitError"]
