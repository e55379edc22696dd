"""Configuration of the ``mujoco`` sink (validated with :class:`retargetkit.config.Checker`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Mapping

from retargetkit.config import Checker, PluginConfig
from retargetkit.context import BuildContext

KEYS = ("render", "contact_sheet", "frames", "width", "height", "fps", "mode", "command_rate",
        "show_human", "viewer")
MODES = ("kinematic", "physics", "both")
#: Where ``render: true`` / ``contact_sheet: true`` put their files (``out/<retargeter>/...``).
DEFAULT_DIR = Path("out")
DEFAULT_VIDEO = "render.mp4"
DEFAULT_SHEET = "contact_sheet.png"
MAX_DEFAULT_FPS = 30.0


@dataclass(frozen=True)
class MujocoSinkConfig(PluginConfig):
    """Parsed settings (the sink's registered config class; YAML keys :data:`KEYS`).

    ``video`` / ``sheet`` are template paths (None = not written); the file a
    retargeter gets is ``template.parent / <retargeter> / template.name``.
    """

    YAML_KEYS: ClassVar[tuple[str, ...] | None] = KEYS

    video: Path | None = None
    sheet: Path | None = None
    frames: int = 8
    width: int = 640
    height: int = 480
    fps: float | None = None
    mode: str = "both"
    command_rate: float = 25.0
    show_human: bool = True
    viewer: bool = False

    @classmethod
    def from_checker(cls, c: Checker, context: Any = None) -> "MujocoSinkConfig":
        context = context or BuildContext()
        video = _path_or_flag(c, "render", DEFAULT_VIDEO, False, context, (".mp4",))
        sheet = _path_or_flag(c, "contact_sheet", DEFAULT_SHEET, video is not None, context, (".png",))
        if video is not None and c.get("contact_sheet", True) is True:
            sheet = video.parent / DEFAULT_SHEET  # ``true`` (or the default): next to the video
        fps = c.number("fps", None, minimum=0.1, maximum=240.0)
        return cls(
            video=video,
            sheet=sheet,
            frames=_int(c, "frames", 8, 1, 100),
            width=_int(c, "width", 640, 16, 4096, even=True),
            height=_int(c, "height", 480, 16, 4096, even=True),
            fps=None if fps is None else float(fps),
            mode=c.choice("mode", MODES, "both"),
            command_rate=float(c.number("command_rate", 25.0, minimum=0.1, maximum=10000.0)),
            show_human=c.get("show_human", True, types=bool),
            viewer=c.get("viewer", False, types=bool),
        )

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


def _path_or_flag(c: Checker, key: str, default_name: str, default: bool, context: BuildContext,
                  suffixes: tuple[str, ...]) -> Path | None:
    value = c.get(key, default, types=(str, bool))
    if value is False:
        return None
    if value is True:
        return DEFAULT_DIR / default_name
    if not value.strip():
        raise c.error("expected a file path or true/false, got an empty string", f"{c.key}.{key}" if c.key else key)
    p = context.resolve(value)
    if p.suffix.lower() not in suffixes:
        raise c.error(f"expected a {' or '.join(suffixes)} file name, got {value!r}", f"{c.key}.{key}" if c.key else key)
    return p


def _int(c: Checker, key: str, default: int, minimum: int, maximum: int, even: bool = False) -> int:
    v = c.number(key, default, minimum=minimum, maximum=maximum)
    full = f"{c.key}.{key}" if c.key else key
    if int(v) != v:
        raise c.error(f"expected a whole number, got {v!r}", full)
    if even and int(v) % 2:
        raise c.error(f"expected an even number (H.264 video), got {int(v)}", full)
    return int(v)


def parse_config(config: Mapping[str, Any], context: BuildContext) -> MujocoSinkConfig:
    """Validate the sink's mapping as the registry does; unknown or ill-typed keys raise ConfigError
    with their key path."""
    c = Checker(dict(config or {}), str(context.config_path) if context.config_path else None, context.key)
    return MujocoSinkConfig.parse(c, context)


def build_mujoco_sink(cfg: MujocoSinkConfig, context: BuildContext):
    """Factory registered as sink ``mujoco`` (with :class:`MujocoSinkConfig`)."""
    from .sink import MujocoSink  # imports mujoco: only when a pipeline uses the sink

    return MujocoSink(cfg, robot=context.robot)
