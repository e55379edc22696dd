"""BVH file source: reads a BVH clip (mocopi, Bandai or any profiled skeleton)."""

from __future__ import annotations

from dataclasses import dataclass, field

from retargetkit.formats.bvh import read_bvh
from retargetkit.config import PluginConfig, join_key
from retargetkit.errors import ConfigError, ProfileError
from retargetkit.context import BuildContext
from retargetkit.hookspecs import hookimpl
from retargetkit.humans.profiles import is_profile_path, profile_motion
from retargetkit.source import ClipSource


class BVHFileSource(ClipSource):
    """A BVH file, optionally cut (``start``/``stop`` seconds) and resampled (``fps``)."""

    def __init__(self, path: str, profile: str | None = None, start: float = 0.0, stop: float | None = None,
                 fps: float | None = None):
        motion = read_bvh(path)
        motion = profile_motion(motion, profile)
        if fps:
            motion = motion.resample(fps)
        a = int(round(start * motion.fps))
        b = None if stop is None else int(round(stop * motion.fps))
        super().__init__(motion.slice(a, b))
        self.path = path
        self.clip_seconds = motion.duration  # before the cut


@dataclass
class BVHSourceConfig(PluginConfig):
    """``source: {type: bvh, path: clip.bvh, profile: bandai, start: 0, stop: null, fps: null}``."""

    path: str
    profile: str | None = None              # a profile name, a profile YAML, or None: detected
    start: float = field(default=0.0, metadata={"minimum": 0.0})   # s
    stop: float | None = field(default=None, metadata={"minimum": 0.0})
    fps: float | None = field(default=None, metadata={"minimum": 1.0, "maximum": 1000.0})  # resample to this rate


def build_bvh_source(cfg: BVHSourceConfig, context: BuildContext) -> BVHFileSource:
    profile = cfg.profile
    if profile is not None and is_profile_path(profile):  # a profile YAML next to the pipeline file
        profile = str(context.resolve(profile))
    where = str(context.config_path) if context.config_path else None
    try:
        source = BVHFileSource(str(context.resolve(cfg.path)), profile=profile, start=cfg.start, stop=cfg.stop,
                               fps=cfg.fps)
    except ProfileError as e:
        raise ConfigError(f"{cfg.path}: {e}", where, join_key(context.key, "profile")) from None
    if source.read().n_frames == 0:
        cut = f"start {cfg.start:g} s" + (" leaves" if cfg.stop is None else f" and stop {cfg.stop:g} s leave")
        raise ConfigError(f"{cut} no frames of {cfg.path} ({source.clip_seconds:.3f} s long)", where,
                          join_key(context.key, "start" if cfg.stop is None or cfg.stop > cfg.start else "stop"))
    return source


@hookimpl
def retargetkit_register_sources(register):
    register("bvh", build_bvh_source, description="BVH motion file (profile: a name, a YAML path, or detected)",
             config=BVHSourceConfig)
