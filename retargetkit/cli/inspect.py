"""Inspection commands: ``plugins``, ``robots``, ``info``, ``fk`` and ``profile init``."""

from __future__ import annotations

import argparse
import sys

from retargetkit.cli.common import command_group, print_json
from retargetkit.errors import RetargetkitError


def cmd_plugins(args: argparse.Namespace) -> int:
    from retargetkit import registry
    from retargetkit.plugins import plugin_infos

    infos = plugin_infos()
    dist_of = {i.name: (i.distribution, i.version) for i in infos if i.loaded}
    by_kind: dict[str, list[dict[str, str]]] = {}
    for kind in registry.KINDS:
        for name, reg in sorted(registry.all_registered(kind).items()):
            dist, version = dist_of.get(reg.plugin, ("?", "?"))
            by_kind.setdefault(kind, []).append(
                {"name": name, "plugin": reg.plugin, "distribution": dist, "version": version, "description": reg.description,
                 "config_keys": list(reg.config.keys()) if reg.config is not None else None,
                 "extra": reg.extra[0] if reg.extra else None, "missing": reg.missing_modules()}
            )
    failed = [{"plugin": i.name, "distribution": i.distribution, "error": i.error} for i in infos if not i.loaded]
    problems = registry.problems()
    if args.json:
        print_json({
            "plugins": [i.__dict__ | {"traceback": None} for i in infos],
            "registered": by_kind,
            "failed": failed,
            "problems": problems,
        })
        return 0
    titles = {"source": "sources", "retargeter": "retargeters", "sink": "sinks", "export": "batch exports",
              "robot": "robots",
              "robot_section": "robot.yaml plugin sections", "human_profile": "human profiles"}
    for kind in registry.KINDS:
        entries = by_kind.get(kind, [])
        print(f"{titles[kind]}:")
        if not entries:
            print("  (none)")
        for e in entries:
            desc = f"  {e['description']}" if e["description"] else ""
            extra = ""
            if e["extra"]:
                extra = (f"  [extra {e['extra']}: installed]" if not e["missing"] else
                         f"  [extra {e['extra']}: missing {', '.join(e['missing'])}; pip install 'retargetkit[{e['extra']}]']")
            print(f"  {e['name']:<12} {e['distribution']} {e['version']}{desc}{extra}")
    if failed:
        print("failed to load:")
        for f in failed:
            print(f"  {f['plugin']} ({f['distribution']}): {f['error']}")
    for p in problems:
        print(f"warning: {p}")
    return 0


def cmd_robots(args: argparse.Namespace) -> int:
    from retargetkit import registry
    from retargetkit.robots.bundle import get_robot

    rows = []
    for name, reg in sorted(registry.all_registered("robot").items()):
        try:
            b = get_robot(name)
            rows.append({"name": name, "distribution": reg.distribution, "joints": b.n_joints, "height_m": b.height,
                         "model": str(b.model_path), "end_effectors": sorted(b.end_effectors), "error": None})
        except RetargetkitError as e:
            rows.append({"name": name, "distribution": reg.distribution, "error": str(e)})
    if args.json:
        print_json({"robots": rows})
        return 0
    if not rows:
        print("no robot bundles installed (pip install retargetkit-robot-<name>)")
    for r in rows:
        if r["error"]:
            print(f"{r['name']:<10} {r['distribution']}  BROKEN: {r['error']}")
        else:
            print(f"{r['name']:<10} {r['distribution']}  {r['joints']} joints, height {r['height_m']} m, "
                  f"end effectors: {', '.join(r['end_effectors'])}")
    return 0


def _describe_bvh(path: str, profile: str | None) -> dict:
    """What ``info`` reports: the profile (asked for, installed, or matched), roles, units, height and axes."""
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.errors import ProfileError
    from retargetkit.humans.profiles import AUTO_PREFIX, detect_profile, is_profile_path, profile_motion
    from retargetkit.humans.rigs import detect_axes_and_units, match_rig, sample_positions
    from retargetkit.kinematics.skeleton import UNIT_SCALE

    motion = read_bvh(path)
    sk = motion.skeleton
    match = None
    try:
        profiled = profile_motion(motion, profile)
    except ProfileError as e:
        if profile is not None:  # a profile asked for must fit
            raise ProfileError(f"{path}: {e}") from None
        profiled = None
    if profiled is None or (profiled.skeleton.profile or "").startswith(AUTO_PREFIX):
        match = match_rig(sk)
    out: dict = {"file": path, "profile": None, "profile_from": None, "joints": list(sk.names), "n_joints": sk.n_joints,
                 "frames": motion.n_frames, "fps": round(motion.fps, 6), "duration_s": round(motion.duration, 6),
                 "roles": {}, "end_effectors": {}}
    if profiled is not None:
        ps = profiled.skeleton
        out["profile"] = ps.profile
        out["profile_from"] = ("file" if profile and is_profile_path(profile) else
                               "matched" if ps.profile.startswith(AUTO_PREFIX) else
                               "named" if profile else "installed" if detect_profile(sk) else "matched")
        out["roles"], out["end_effectors"] = dict(ps.roles), dict(ps.end_effectors)
        roles = dict(ps.roles)
        units, up, forward = ps.units, ps.up or "Y", ps.forward or "Z"
    else:
        roles = dict(match.roles)
    axes = detect_axes_and_units(sk, roles, sample_positions(motion))
    if profiled is None:
        units, up, forward = axes.units, axes.up, axes.forward
    out["units"], out["up"], out["forward"] = units, up, forward
    out["height_m"] = round(axes.height_units * UNIT_SCALE[units], 3)
    chain = profiled.skeleton.bone_chain_height() if profiled is not None else None
    if chain is not None:  # pose-independent: hip-knee-ankle plus pelvis-to-head bone lengths
        out["bone_chain_height_m"] = round(chain * UNIT_SCALE[units], 3)
    if profiled is not None and all(profiled.skeleton.has_role(f"{side}_foot") for side in ("left", "right")):
        from retargetkit.retargeting.contacts import detect_contacts

        c = detect_contacts(motion.with_skeleton(profiled.skeleton))
        out["foot_contacts"] = {"ground_m": round(c.ground, 4), **{
            side: {"share": round(float(f.mean()), 3), "contacts": int((f[1:] & ~f[:-1]).sum()) + int(f[0])}
            for side, f in c.contact.items()}}
    if match is not None:
        out["match"] = {"family": match.family, "confidence": match.confidence, "missing": match.missing,
                        "by_tree": match.by_tree, "notes": match.notes + axes.notes,
                        **({} if profiled is not None else {"roles": match.roles})}
    return out


def cmd_info(args: argparse.Namespace) -> int:
    info = _describe_bvh(args.file, args.profile)
    if args.json:
        print_json(info)
        return 0
    print(f"{args.file}")
    match = info.get("match")
    if info["profile"]:
        how = {"matched": f"matched by names and tree, confidence {match['confidence']:.2f}" if match else "matched",
               "installed": "installed", "named": "named", "file": "from file"}[info["profile_from"]]
        print(f"  profile:  {info['profile']} ({how})")
    else:
        print(f"  profile:  none (could not find {', '.join(match['missing'])}; "
              f"'retargetkit profile init {args.file}' drafts one)")
    print(f"  joints:   {info['n_joints']}  ({', '.join(info['joints'])})")
    print(f"  frames:   {info['frames']} at {info['fps']:.3f} fps = {info['duration_s']:.2f} s")
    chain = f", bone chains {info['bone_chain_height_m']:.2f} m (ankle to head joint)" if "bone_chain_height_m" in info else ""
    print(f"  units:    {info['units']}, up {info['up']}, forward {info['forward']}, height {info['height_m']:.2f} m{chain}")
    if info["end_effectors"]:
        print("  end effectors: " + ", ".join(f"{k}={v}" for k, v in info["end_effectors"].items()))
    feet = info.get("foot_contacts")
    if feet:
        print("  feet:     " + ", ".join(f"{side} down {feet[side]['share']:.0%} of frames in {feet[side]['contacts']} contact(s)"
                                         for side in ("left", "right")) + f"; ground at {feet['ground_m']:.3f} m")
    return 0


def cmd_profile_init(args: argparse.Namespace) -> int:
    from pathlib import Path

    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.rigs import draft_profile_yaml

    motion = read_bvh(args.file)
    text, summary = draft_profile_yaml(motion, Path(args.file).stem if args.name is None else args.name, args.file)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text, encoding="utf-8")
        print(f"wrote {args.out}: {summary}")
        print(f"use it with 'profile: {args.out}' in a pipeline source or --profile {args.out}")
    else:
        sys.stdout.write(text)
        print(f"# {summary}", file=sys.stderr)
    return 0


def cmd_fk(args: argparse.Namespace) -> int:
    from retargetkit.formats.bvh import read_bvh

    motion = read_bvh(args.file)
    n = motion.n_frames
    if not -n <= args.frame < n:
        raise RetargetkitError(f"{args.file}: --frame {args.frame} out of range (the file has {n} frames: 0..{n - 1})")
    pos = motion.slice(args.frame % n, args.frame % n + 1).positions()[0]
    out = {"file": args.file, "frame": args.frame % n, "units": motion.skeleton.units,
           "positions": {name: [float(v) for v in pos[j]] for j, name in enumerate(motion.skeleton.names)}}
    if args.json:
        print_json(out)
    else:
        for name, p in out["positions"].items():
            print(f"{name:<16} {p[0]:10.4f} {p[1]:10.4f} {p[2]:10.4f}")
    return 0


def add_inspect_commands(sub: "argparse._SubParsersAction") -> None:
    p = sub.add_parser("plugins", help="list installed plugins by kind")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_plugins)

    p = sub.add_parser("robots", help="list installed robot bundles")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser("info", help="describe a BVH file (profile, joints, frames, fps)")
    p.add_argument("file")
    p.add_argument("--profile", help="human profile to apply (default: detect)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("fk", help="world joint positions of one frame of a BVH file")
    p.add_argument("file")
    p.add_argument("--frame", type=int, default=0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_fk)

    psub = command_group(sub, "profile", "human skeleton profiles", "profile_command", "PROFILE_COMMAND")
    pp = psub.add_parser("init", help="draft a profile YAML for a BVH file's rig (roles matched by names and tree)")
    pp.add_argument("file", help="a BVH file of the rig")
    pp.add_argument("--out", metavar="P.yaml", help="write the draft here (default: print it)")
    pp.add_argument("--name", help="profile name (default: the file's stem)")
    pp.set_defaults(func=cmd_profile_init)
