"""Configuration of the ``mujoco`` sink (read by :class:`retargetkit.config.PluginConfig`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from retargetkit.config import Checker, PluginConfig, bounds
from retargetkit.context import BuildContext

MODES = ("kinematic", "physics", "both")
#: Where ``render: true`` / ``contact_sheet: true`` put their files (``out/<retargeter>/...``).
DEFAULT_DIR = Path("out")
DEFAULT_VIDEO = "render.mp4"
DEFAULT_SHEET = "contact_sheet.png"
MAX_DEFAULT_FPS = 30.0


@dataclass(frozen=True)
class MujocoSinkConfig(PluginConfig):
    """Parsed settings (the sink's registered config class).

    ``render``: a ``.mp4`` path, or true (``out/render.mp4``); ``contact_sheet``: a ``.png`` path,
    or true (next to the video, else ``out/contact_sheet.png``); by default there is a sheet when
    there is a video. ``video`` / ``sheet`` are the template paths they give (None = not
    written); the file a retargeter gets is ``template.parent / <retargeter> / template.name``.
    """

    render: str | bool = False
    contact_sheet: str | bool = False
    frames: int = field(default=8, metadata=bounds(1, 100))
    width: int = field(default=640, metadata=bounds(16, 4096))
    height: int = field(default=480, metadata=bounds(16, 4096))
    fps: float | None = field(default=None, metadata=bounds(0.1, 240.0))
    mode: str = field(default="both", metadata={"choices": MODES})
    command_rate: float = field(default=25.0, metadata=bounds(0.1, 10000.0))
    show_human: bool = True
    viewer: bool = False
    video: Path | None = field(default=None, init=False)
    sheet: Path | None = field(default=None, init=False)

    def check(self, c: Checker, context: Any = None) -> None:
        context = context or BuildContext()
        for key in ("width", "height"):
            if getattr(self, key) % 2:
                raise c.error(f"expected an even number (H.264 video), got {getattr(self, key)}", c.key_of(key))
        video = _path_or_flag(c, "render", self.render, DEFAULT_VIDEO, context, (".mp4",))
        sheet_flag = self.contact_sheet if "contact_sheet" in c.mapping() else video is not None
        sheet = _path_or_flag(c, "contact_sheet", sheet_flag, DEFAULT_SHEET, context, (".png",))
        if video is not None and sheet_flag is True:
            sheet = video.parent / DEFAULT_SHEET  # ``true`` (or the default): next to the video
        object.__setattr__(self, "video", video)
        object.__setattr__(self, "sheet", sheet)

    @property
    def kinematic(self) -> bool:
        return self.mode in ("kinematic", "both")

    @property
    def physics(self) -> bool:
        return self.mode in ("physics", "both")

    def video_path(self, retargeter: str) -> Path | None:
        return None if self.video is None else self.video.parent / retargeter / self.video.name

    def sheet_path(self, retargeter: str) -> Path | None:
        return None if self.sheet is None else self.sheet.parent / retargeter / self.sheet.name

    def video_fps(self, trajectory_fps: float) -> float:
        if self.fps is not None:
            return self.fps
        if trajectory_fps <= 0:
            return MAX_DEFAULT_FPS
        return min(trajectory_fps, MAX_DEFAULT_FPS)


def _path_or_flag(c: Checker, key: str, value: str | bool, default_name: str, context: BuildContext,
                  suffixes: tuple[str, ...]) -> Path | None:
    if value is False:
        return None
    if value is True:
        return DEFAULT_DIR / default_name
    if not value.strip():
        raise c.error("expected a file path or true/false, got an empty string", c.key_of(key))
    p = context.resolve(value)
    if p.suffix.lower() not in suffixes:
        raise c.error(f"expected a {' or '.join(suffixes)} file name, got {value!r}", c.key_of(key))
    return p


def parse_config(config: Mapping[str, Any], context: BuildContext) -> MujocoSinkConfig:
    """Validate the sink's mapping as the registry does; unknown or ill-typed keys raise ConfigError
    with their key path."""
    return MujocoSinkConfig.from_data(config, context.config_path, context.key, context)


def build_mujoco_sink(cfg: MujocoSinkConfig, context: BuildContext):
    """Factory registered as sink ``mujoco`` (with :class:`MujocoSinkConfig`)."""
    from .sink import MujocoSink  # imports mujoco: only when a pipeline uses the sink

    return MujocoSink(cfg, robot=context.robot)
