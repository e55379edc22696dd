"""BVH file source: reads a BVH clip (mocopi, Bandai or any profiled skeleton)."""

from __future__ import annotations

from typing import Any, Mapping

from retargetkit.bvh import read_bvh
from retargetkit.config import Checker, join_key
from retargetkit.errors import ProfileError
from retargetkit.context import BuildContext
from retargetkit.hookspecs import hookimpl
from retargetkit.motion import Motion
from retargetkit.profiles import is_profile_path, profile_motion
from retargetkit.skeleton import Skeleton
from retargetkit.source import MotionSource


class BVHFileSource(MotionSource):
    """A BVH file, optionally cut (``start``/``stop`` seconds) and resampled (``fps``)."""

    def __init__(self, path: str, profile: str | None = None, start: float = 0.0, stop: float | None = None,
                 fps: float | None = None):
        motion = read_bvh(path)
        motion = profile_motion(motion, profile)
        if fps:
            motion = motion.resample(fps)
        a = int(round(start * motion.fps))
        b = None if stop is None else int(round(stop * motion.fps))
        self._motion = motion.slice(a, b)
        self.path = path

    @property
    def skeleton(self) -> Skeleton:
        return self._motion.skeleton

    def read(self) -> Motion:
        return self._motion


def build_bvh_source(config: Mapping[str, Any], context: BuildContext) -> BVHFileSource:
    c = Checker(dict(config), str(context.config_path) if context.config_path else None, context.key)
    c.only(("type", "path", "profile", "start", "stop", "fps"))
    path = c.get("path", types=str)
    profile = c.get("profile", None, types=str)
    if profile is not None and is_profile_path(profile):  # a profile YAML next to the pipeline file
        profile = str(context.resolve(profile))
    try:
        return BVHFileSource(
            str(context.resolve(path)),
            profile=profile,
            start=c.number("start", 0.0, minimum=0.0),
            stop=c.number("stop", None, minimum=0.0),
            fps=c.number("fps", None, minimum=1.0),
        )
    except ProfileError as e:
        raise c.error(f"{path}: {e}", join_key(c.key, "profile")) from None


@hookimpl
def retargetkit_register_sources(register):
    register("bvh", build_bvh_source, description="BVH motion file (profile: a name, a YAML path, or detected)")
