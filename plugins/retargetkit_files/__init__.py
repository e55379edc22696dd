"""The ``files`` sink: one folder per retargeter with joints.csv, motion.bvh and metrics.json.

Offline runs also write ``targets.csv`` (``time``, then ``<frame>_x/_y/_z``
per scaled-human target frame, metres, robot world) and ``ee.csv``
(``time``, then ``<role>_x/_y/_z`` per robot end effector, metres, robot
world), which ``retargetkit report`` plots.

These file names and the CSV columns (``time`` in seconds, then one column
per robot joint in radians, named as in the robot model) are a public
contract, read and written by the core's :mod:`retargetkit.formats.runfolder`.
Offline results (``metrics.json`` included: the runner has merged every
sink's declared metrics before ``write_result``) are written into a hidden
staging folder and moved into place when the run succeeds, so a failed run
never leaves a half-written result where a finished one is expected.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from retargetkit.config import PluginConfig
from retargetkit.context import BuildContext
from retargetkit.formats import runfolder
# re-exported for code that imports them from this plugin; their home is retargetkit.formats.runfolder
from retargetkit.formats.runfolder import read_joints_csv, write_joints_csv, write_positions_csv  # noqa: F401
from retargetkit.hookspecs import hookimpl
from retargetkit.robots.bundle import RobotBundle
from retargetkit.sink import RetargetResult, RobotSink
from retargetkit.trajectory import JointCommand


class FilesSink(RobotSink):
    """Writes each retargeter's result into ``dir/<retargeter>/``."""

    def __init__(self, directory: Path, bvh: bool = True):
        self.dir = directory
        self.bvh = bvh
        self._staging = self.dir / ".retargetkit-partial"
        self._results: list[str] = []
        self._written: list[str] = []
        self._live: dict[str, runfolder.LiveJointsWriter] = {}

    def open(self, robot: RobotBundle, retargeters: list[str]) -> None:
        self.robot = robot
        if self._staging.exists():
            shutil.rmtree(self._staging)
        self._staging.mkdir(parents=True)

    def write_result(self, result: RetargetResult) -> None:
        runfolder.write_result(self._staging / result.name, result, bvh=self.bvh)
        self._results.append(result.name)

    # -- live -------------------------------------------------------------------
    def send(self, name: str, command: JointCommand) -> None:
        writer = self._live.get(name)
        if writer is None:
            folder = self.dir / name
            folder.mkdir(parents=True, exist_ok=True)
            writer = self._live[name] = runfolder.LiveJointsWriter(folder / runfolder.JOINTS_CSV, command.joint_names)
            self._written.append(str(writer.path))
        writer.write(command)

    def close(self, error: BaseException | None = None) -> None:
        for writer in self._live.values():
            writer.close()
        self._live.clear()
        if not self._staging.exists():
            return
        if error is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            return
        for name in self._results:
            folder = self._staging / name
            final = self.dir / name
            final.mkdir(parents=True, exist_ok=True)  # other sinks may write there too
            for item in sorted(folder.iterdir()):
                os.replace(item, final / item.name)
                self._written.append(str(final / item.name))
        shutil.rmtree(self._staging, ignore_errors=True)

    def outputs(self) -> list[str]:
        return list(self._written)


@dataclass
class FilesSinkConfig(PluginConfig):
    """``sinks: [{type: files, dir: out, bvh: true}]``."""

    dir: str = "out"
    bvh: bool = True     # also write motion.bvh (the robot's intermediate skeleton)


def build_files_sink(cfg: FilesSinkConfig, context: BuildContext) -> FilesSink:
    return FilesSink(Path(cfg.dir).expanduser(), cfg.bvh)


@hookimpl
def retargetkit_register_exports(register):
    from retargetkit.formats.exports import EXPORTS

    descriptions = {"npz": "one NPZ per retargeter over the library",
                    "beyondmimic": "BeyondMimic / mjlab motion NPZ per clip (joint and body states)",
                    "csv": "36-column G1-style CSV per clip (root xyz, quaternion xyzw, joints)"}
    for name, write in EXPORTS.items():
        register(name, write, description=descriptions.get(name, ""))


@hookimpl
def retargetkit_register_sinks(register):
    register("files", build_files_sink, description="joints.csv, motion.bvh, metrics.json per retargeter",
             config=FilesSinkConfig)
