"""CLI commands: ``retargetkit robot-data CONFIG.yaml``, ``retargetkit train CONFIG.yaml [--resume]`` and
``retargetkit gan-folds CONFIG.yaml`` (the family k-fold protocol, :mod:`.folds.runner`)."""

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


def cmd_gan_folds(args: argparse.Namespace) -> int:
    from .folds.runner import run_protocol

    run_protocol(args.config, folds=args.fold or [], stages=args.stage or [], overrides=args.set or [],
                 progress=not args.quiet)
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

    from .folds import STAGES

    p = sub.add_parser("gan-folds", help="the gan's family k-fold protocol: per fold robot data, training, "
                                         "evaluation, then the report (resumable; docs/evaluation.md)")
    p.add_argument("config", help="YAML, e.g. examples/gan/folds.yaml")
    p.add_argument("--fold", action="append", metavar="NAME", help="only this fold (repeatable; 'all': every content)")
    p.add_argument("--stage", action="append", choices=STAGES, help="only this stage (repeatable; default: all, in order)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a key of the protocol file, e.g. --set training.overrides.train.steps=20")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_gan_folds)
