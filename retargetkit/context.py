"""What a plugin factory gets besides its own config."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from retargetkit.robots.bundle import RobotBundle
    from retargetkit.kinematics.skeleton import Skeleton


@dataclass
class BuildContext:
    """Shared facts for building pipeline stages.

    Attributes:
        robot: the robot bundle the pipeline drives (None for source-only tools).
        human: the human skeleton (with roles) once the source is known.
        fps: the source frame rate.
        config_path: the pipeline file, for resolving relative paths.
        key: the key path of the stage being built (for error messages).
        mode: ``"offline"`` or ``"live"``.
        extra: what a stage declares for the stages built after it; ``positions_only``: set by a
            source whose motion has no bone rotations (a line saying so), refused by retargeters
            that need them.
    """

    robot: "RobotBundle | None" = None
    human: "Skeleton | None" = None
    fps: float = 30.0
    config_path: Path | None = None
    key: str = ""
    mode: str = "offline"
    extra: dict[str, Any] = field(default_factory=dict)

    def resolve(self, path: str | Path) -> Path:
        """An input path: as typed (relative to the current directory), or else
        relative to the pipeline file's folder when only that exists."""
        p = Path(path).expanduser()
        if not p.is_absolute() and not p.exists() and self.config_path is not None:
            alt = Path(self.config_path).parent / p
            if alt.exists():
                return alt
        return p
