"""CLI commands: ``retargetkit robot-data CONFIG.yaml`` and ``retargetkit train CONFIG.yaml [--resume]``."""

from __future__ import annotations

import argparse


def cmd_robot_data(args: argparse.Namespace) -> int:
    from .robot_data import build_robot_data, parse_config

    cfg = parse_config(args.config, args.set or [])
    if args.out:
        cfg.out = args.out
    s = build_robot_data(cfg, progress=not args.quiet)
    ik = s.get("ik", {})
    print(f"robot data for {s['robot']} in {cfg.out}: {s['random']['clips']} random clips "
          f"({s['random']['frames']} frames), {ik.get('clips', 0)} IK clips"
          + (f" ({ik['new_frames']} new frames, {ik['ms_per_frame']:.1f} ms/frame)" if ik.get("ms_per_frame") else ""))
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from .train import train_from_config

    train_from_config(args.config, resume=args.resume, overrides=args.set or [], progress=not args.quiet)
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("robot-data", help="build a robot motion set (IK of human clips + random motions) for GAN training")
    p.add_argument("config", help="YAML, e.g. examples/gan/robot_data.yaml")
    p.add_argument("--out", help="override the output folder")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key, e.g. --set robot=g1_upper")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_robot_data)

    p = sub.add_parser("train", help="train the GAN retargeter (CycleGAN of skeleton-aware networks)")
    p.add_argument("config", help="YAML, e.g. examples/gan/train.yaml")
    p.add_argument("--resume", action="store_true", help="continue from the run folder's last checkpoint")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key, e.g. --set train.steps=100")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)
