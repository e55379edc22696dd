"""``recording`` source: replays the human input of a teleop recording offline."""

from __future__ import annotations

from typing import Any, Mapping

from retargetkit.config import Checker
from retargetkit.context import BuildContext
from retargetkit.errors import RetargetkitError
from retargetkit.hookspecs import hookimpl
from retargetkit.motion import Motion
from retargetkit.profiles import with_profile
from retargetkit.recording import read_recording
from retargetkit.skeleton import Skeleton
from retargetkit.source import MotionSource


class RecordingSource(MotionSource):
    """The input frames of a recording (up to its last whole line), resampled to ``fps``."""

    def __init__(self, path: str, profile: str | None = None, fps: float | None = None):
        header, motion, _ = read_recording(path)
        if motion is None:
            raise RetargetkitError(f"{path}: the recording holds no input frames")
        motion = motion.with_skeleton(with_profile(motion.skeleton, profile or motion.skeleton.profile))
        self._motion = motion.resample(fps) if fps else motion
        self.header = header

    @property
    def skeleton(self) -> Skeleton:
        return self._motion.skeleton

    def read(self) -> Motion:
        return self._motion


def build_recording_source(config: Mapping[str, Any], context: BuildContext) -> RecordingSource:
    c = Checker(dict(config), str(context.config_path) if context.config_path else None, context.key)
    c.only(("type", "path", "profile", "fps"))
    return RecordingSource(str(context.resolve(c.get("path", types=str))), c.get("profile", None),
                           c.number("fps", None, minimum=1.0))


@hookimpl
def retargetkit_register_sources(register):
    register("recording", build_recording_source, description="replay a teleop recording (.jsonl)")
