"""``recording`` source: replays the human input of a teleop recording offline."""

from __future__ import annotations

from dataclasses import dataclass, field

from retargetkit.config import PluginConfig
from retargetkit.context import BuildContext
from retargetkit.errors import RetargetkitError
from retargetkit.hookspecs import hookimpl
from retargetkit.humans.profiles import with_profile
from retargetkit.live.recording import read_recording
from retargetkit.source import ClipSource


class RecordingSource(ClipSource):
    """The input frames of a recording (up to its last whole line), resampled to ``fps``."""

    def __init__(self, path: str, profile: str | None = None, fps: float | None = None):
        header, motion, _ = read_recording(path)
        if motion is None:
            raise RetargetkitError(f"{path}: the recording holds no input frames")
        motion = motion.with_skeleton(with_profile(motion.skeleton, profile or motion.skeleton.profile))
        super().__init__(motion.resample(fps) if fps else motion)
        self.header = header


@dataclass
class RecordingSourceConfig(PluginConfig):
    """``source: {type: recording, path: recordings/x.jsonl, profile: null, fps: null}``."""

    path: str
    profile: str | None = None   # default: the recording's own
    fps: float | None = field(default=None, metadata={"minimum": 1.0, "maximum": 1000.0})  # resample to this rate


def build_recording_source(cfg: RecordingSourceConfig, context: BuildContext) -> RecordingSource:
    return RecordingSource(str(context.resolve(cfg.path)), cfg.profile, cfg.fps)


@hookimpl
def retargetkit_register_sources(register):
    register("recording", build_recording_source, description="replay a teleop recording (.jsonl)",
             config=RecordingSourceConfig)
