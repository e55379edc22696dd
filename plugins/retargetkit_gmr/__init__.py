"""``gmr``: robot motion in GMR's motion pickle, the format TWIST-style trainers read.

* ``retargetkit batch ... --export gmr``: ``OUT/export/gmr/<retargeter>/<clip>.pkl`` per ok clip;
* ``sinks: [{type: gmr, dir: out/gmr}]``: ``<dir>/<retargeter>.pkl`` per retargeter of ``retargetkit run``.

The dict's keys are in :mod:`retargetkit_gmr.motion`; docs/gmr-export.md. retargetkit writes
these pickles for the tools that expect one and never loads one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from retargetkit.config import PluginConfig
from retargetkit.context import BuildContext
from retargetkit.hookspecs import hookimpl

EXPORT_FOLDER = "gmr"


def export_gmr(ctx) -> list[Path]:
    """One ``ctx.out/export/gmr/<retargeter>/<clip>.pkl`` per ok clip and retargeter."""
    from retargetkit.formats.exports import EXPORT_DIR, clip_trajectory

    from .motion import SUFFIX, gmr_motion, write_motion

    written = []
    for row, name, path in ctx.runs():
        motion = gmr_motion(ctx.robot, clip_trajectory(ctx.robot, path))
        written.append(write_motion(ctx.out / EXPORT_DIR / EXPORT_FOLDER / name / f"{row['clip']}{SUFFIX}", motion))
    return written


@dataclass
class GmrSinkConfig(PluginConfig):
    """``sinks: [{type: gmr, dir: out/gmr}]``."""

    dir: str = "out"  # <dir>/<retargeter>.pkl


def build_gmr_sink(cfg: GmrSinkConfig, context: BuildContext):
    from .sink import GmrSink

    return GmrSink(Path(cfg.dir).expanduser())


@hookimpl
def retargetkit_register_exports(register):
    register("gmr", export_gmr, description="GMR / TWIST motion pickle per clip (root xyzw, dof_pos, local_body_pos)")


@hookimpl
def retargetkit_register_sinks(register):
    register("gmr", build_gmr_sink, config=GmrSinkConfig,
             description="GMR / TWIST motion pickle per retargeter (offline)")
