"""``rosbag`` sink: the robot's motion as a ROS 2 bag (MCAP storage), for ``ros2 bag play``.

``sinks: [{type: rosbag, path: out/run.mcap}]`` writes one retargeter's motion (``retargeter:``,
default the pipeline's first) to that file; a ``path`` not ending in ``.mcap`` is a folder that gets
``<retargeter>.mcap`` per retargeter. Topics ``/joint_states`` (``sensor_msgs/msg/JointState``) and,
for a floating base, ``/tf`` (``world -> <base body>``). Needs the ``rosbag`` extra (``mcap``,
``mcap-ros2-support``). docs/rosbag.md.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from retargetkit.config import PluginConfig
from retargetkit.context import BuildContext
from retargetkit.hookspecs import hookimpl
from retargetkit.registry import require_extra

EXTRA = ("rosbag", ("mcap", "mcap_ros2"))


def unwritable_reason(path: Path) -> str | None:
    """Why ``path`` (a file or folder to create) cannot be written, or None: the nearest existing
    folder above it must be a writable folder, and ``path`` itself not of the other kind."""
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe == path and path.exists():
        if path.suffix == ".mcap" and path.is_dir():
            return f"{path} is a folder"
        if path.suffix != ".mcap" and not path.is_dir():
            return f"{path} is not a folder"
        probe = path if path.is_dir() else path.parent
    if not probe.is_dir():
        return f"{probe} is not a folder"
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"{probe} is not writable"
    return None


@dataclass
class RosbagSinkConfig(PluginConfig):
    """``sinks: [{type: rosbag, path: out/run.mcap, retargeter: null, world_frame: world}]``."""

    path: str = "out/run.mcap"     # a .mcap file (one retargeter), or a folder: <path>/<retargeter>.mcap
    retargeter: str | None = None  # with a .mcap path: whose motion (default: the pipeline's first)
    world_frame: str = "world"     # the parent frame of the floating base's /tf transform

    def check(self, c, context=None) -> None:
        reason = unwritable_reason(Path(self.path).expanduser())
        if reason is not None:
            raise c.error(f"cannot write the bag {self.path}: {reason}", c.key_of("path"))
        if not self.world_frame:
            raise c.error("expected a frame name", c.key_of("world_frame"))


def build_rosbag_sink(cfg: RosbagSinkConfig, context: BuildContext):
    require_extra("the rosbag sink", *EXTRA)
    from .sink import RosbagSink

    config_path = str(context.config_path) if context.config_path is not None else None
    return RosbagSink(Path(cfg.path).expanduser(), cfg.retargeter, cfg.world_frame, config_path, context.key)


@hookimpl
def retargetkit_register_sinks(register):
    register("rosbag", build_rosbag_sink, config=RosbagSinkConfig, extra=EXTRA,
             description="ROS 2 bag (MCAP): /joint_states and the floating base's /tf, offline and live")
