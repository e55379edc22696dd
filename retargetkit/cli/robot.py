"""Robot bundle commands: ``robot fk``, ``robot init`` and ``robot check``."""

from __future__ import annotations

import argparse
import json

import numpy as np

from retargetkit.cli.common import command_group, print_json
from retargetkit.errors import RetargetkitError


def _parse_q(text: str) -> dict[str, float]:
    try:
        q = json.loads(text)
    except json.JSONDecodeError as e:
        raise RetargetkitError(f"--q: invalid JSON ({e.msg} at column {e.colno}); expected e.g. '{{\"torso/joint_1\": 0.3}}'") from None
    if not isinstance(q, dict) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in q.values()):
        raise RetargetkitError("--q: expected a JSON object of joint name -> number")
    return {str(k): float(v) for k, v in q.items()}


def cmd_robot_fk(args: argparse.Namespace) -> int:
    from retargetkit.robots.bundle import get_robot

    bundle = get_robot(args.name)
    values = _parse_q(args.q) if args.q else {}
    try:
        q = bundle.q_from_mapping(values)
    except KeyError as e:
        raise RetargetkitError(f"--q: {e.args[0]}") from None
    if not np.all(np.isfinite(q)):
        raise RetargetkitError("--q: joint values must be finite")
    kin = bundle.kinematics
    bodies = kin.body_positions(q)
    ee = kin.end_effector_positions(q)
    out = {"robot": bundle.name, "q": {n: float(v) for n, v in zip(bundle.joint_names, q)},
           "bodies": {k: [float(x) for x in v] for k, v in bodies.items()},
           "end_effectors": {k: [float(x) for x in v] for k, v in ee.items()}}
    if args.json:
        print_json(out)
    else:
        for k, v in out["bodies"].items():
            print(f"{k:<36} {v[0]:8.4f} {v[1]:8.4f} {v[2]:8.4f}")
        for k, v in out["end_effectors"].items():
            print(f"end effector {k:<23} {v[0]:8.4f} {v[1]:8.4f} {v[2]:8.4f}")
    return 0


def cmd_robot_init(args: argparse.Namespace) -> int:
    from retargetkit.robots.generator.package import draft_bundle, write_bundle

    draft = draft_bundle(args.model, args.name, upper_body=args.upper_body)
    out = write_bundle(draft, args.out, force=args.force)
    print(f"drafted robot bundle {draft.name!r} from {draft.source.name} in {out}")
    print("guessed (confirm):")
    for line in draft.plan_text:
        print(f"  {line}")
    for note in draft.notes:
        print(f"  - {note}")
    print(f"next: retargetkit robot check {out}   then: pip install {out}")
    return 0


def cmd_robot_check(args: argparse.Namespace) -> int:
    from retargetkit.testing import check_robot_bundle

    report = check_robot_bundle(args.bundle, retargeters=() if args.no_ik else None, strict=False)
    if args.json:
        print_json({"subject": report.subject, "ok": report.ok, "numbers": report.numbers,
                     "checks": [{"name": c.name, "ok": c.ok, "detail": c.detail} for c in report.checks]})
    else:
        print("\n".join(report.lines()))
    return 0 if report.ok else 1


def add_robot_commands(sub: "argparse._SubParsersAction") -> None:
    rsub = command_group(sub, "robot", "robot bundle tools", "robot_command", "ROBOT_COMMAND")
    rp = rsub.add_parser("fk", help="body and end-effector positions for joint values")
    rp.add_argument("name")
    rp.add_argument("--q", help='joint values as JSON, e.g. \'{"torso/joint_1": 0.3}\' (missing joints 0)')
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=cmd_robot_fk)
    rp = rsub.add_parser("init", help="draft a pip-installable robot bundle from an MJCF or URDF")
    rp.add_argument("model", help="MODEL.xml (MJCF) or MODEL.urdf")
    rp.add_argument("--name", required=True, help="robot name (a Python identifier, e.g. g1)")
    rp.add_argument("--out", required=True, metavar="DIR", help="package folder to write")
    rp.add_argument("--force", action="store_true", help="overwrite a non-empty --out folder")
    rp.add_argument("--upper-body", action="store_true",
                    help="draft the upper body on a fixed base, legs frozen (default for a legged model: the whole body "
                         "on a floating base)")
    rp.set_defaults(func=cmd_robot_init)
    rp = rsub.add_parser("check", help="run the bundle contract suite (retargetkit.testing) on a bundle")
    rp.add_argument("bundle", help="an installed robot name, a bundle folder or its robot.yaml")
    rp.add_argument("--no-ik", action="store_true", help="skip the IK retargeters on the demo clip")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=cmd_robot_check)
