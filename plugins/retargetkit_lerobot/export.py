"""``retargetkit batch --export lerobot``: one LeRobot v3 dataset per retargeter,
``OUT/export/lerobot/<retargeter>/``, one episode per ok clip (sorted by clip name)."""

from __future__ import annotations

from pathlib import Path

from retargetkit.formats.exports import EXPORT_DIR, ExportContext, clip_trajectory

from . import EXTRA
from .dataset import write_dataset
from .episodes import dataset_fps, episode, layout_for, whole_fps

FOLDER = "lerobot"


def export_lerobot(ctx: ExportContext) -> list[Path]:
    """One dataset folder per retargeter over the ok clips; returns the folders written."""
    from retargetkit.registry import require_extra

    require_extra("the lerobot export", *EXTRA)
    by_name: dict[str, list] = {}
    for row, name, path in ctx.runs():
        by_name.setdefault(name, []).append((row, path, clip_trajectory(ctx.robot, path)))
    planned = []  # every dataset checked before any is written
    for name, runs in by_name.items():
        target = ctx.out / EXPORT_DIR / FOLDER / name
        fps = dataset_fps({row["clip"]: whole_fps(traj, str(path)) for row, path, traj in runs}, str(target))
        episodes = [episode(ctx.robot, traj, row["clip"], name, row["path"], row["metrics"][name])
                    for row, path, traj in runs]
        planned.append((target, layout_for(ctx.robot, fps), episodes))
    return [write_dataset(target, layout, episodes) for target, layout, episodes in planned]
