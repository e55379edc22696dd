"""Reading a run folder for the report: one :class:`RunEntry` per retargeter folder."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from retargetkit.errors import RetargetkitError
from retargetkit.formats import runfolder
from retargetkit.formats.runfolder import Positions

#: the end-effector roles the report shows, in this order
EE_ROLES = ("head", "left_hand", "right_hand")


@dataclass
class RunEntry:
    name: str
    folder: Path
    metrics: dict[str, Any] = field(default_factory=dict)
    joint_names: list[str] = field(default_factory=list)
    times: np.ndarray | None = None
    q: np.ndarray | None = None
    #: a floating base's root pose from joints.csv: ``(T, 3)`` m and ``(T, 4)`` w x y z, else None
    root_pos: np.ndarray | None = None
    root_quat: np.ndarray | None = None
    targets: Positions | None = None
    ee: Positions | None = None
    contact_sheet: Path | None = None
    video: Path | None = None
    notes: list[str] = field(default_factory=list)


def _positions(path: Path) -> Positions | None:
    return runfolder.read_positions_csv(path) if path.is_file() else None


def load_run(run_dir: str | os.PathLike) -> list[RunEntry]:
    """Every retargeter folder of ``run_dir`` (one holding joints.csv or metrics.json)."""
    root = Path(run_dir)
    if not root.is_dir():
        raise RetargetkitError(f"{run_dir}: no such run directory")
    entries = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        joints, metrics = folder / runfolder.JOINTS_CSV, folder / runfolder.METRICS_JSON
        if not joints.is_file() and not metrics.is_file():
            continue
        e = RunEntry(folder.name, folder)
        if metrics.is_file():
            e.metrics = runfolder.read_metrics(metrics)
        else:
            e.notes.append("no metrics.json")
        if joints.is_file():
            traj = runfolder.read_joints_csv(joints)
            e.joint_names, e.times, e.q = list(traj.joint_names), traj.times, traj.q
            e.root_pos, e.root_quat = traj.root_pos, traj.root_quat
        else:
            e.notes.append("no joints.csv")
        e.targets = _positions(folder / runfolder.TARGETS_CSV)
        e.ee = _positions(folder / runfolder.EE_CSV)
        if e.targets is None or e.ee is None:
            e.notes.append("no targets.csv / ee.csv (offline runs write them, live recordings do not): "
                           "no trajectory plots")
        sheet, video = folder / "contact_sheet.png", folder / "render.mp4"
        e.contact_sheet = sheet if sheet.is_file() else None
        e.video = video if video.is_file() else None
        entries.append(e)
    if not entries:
        raise RetargetkitError(
            f"{run_dir}: no retargeter outputs (expected {run_dir}/<retargeter>/joints.csv and metrics.json, "
            "as the files sink of `retargetkit run PIPELINE.yaml` writes them)")
    return entries


def find_robot(joint_names: list[str], floating: bool | None = None):
    """The installed robot bundle whose joints include every column of joints.csv, or None.

    Of several, the one with the fewest joints besides those (the upper-body G1 for a run of its
    17 joints, not the whole G1 that has them too), a floating base first where ``floating`` says
    the run has root columns (False: a fixed base first).
    """
    from retargetkit import registry
    from retargetkit.robots.bundle import get_robot

    if not joint_names:
        return None
    found = []
    for name in sorted(registry.all_registered("robot")):
        try:
            bundle = get_robot(name)
        except RetargetkitError:
            continue
        if set(joint_names) <= set(bundle.joint_names):
            base = 0 if floating is None or bool(bundle.floating_base) == floating else 1
            found.append((base, len(bundle.joint_names) - len(set(joint_names)), name, bundle))
    return min(found, key=lambda f: f[:3])[3] if found else None
