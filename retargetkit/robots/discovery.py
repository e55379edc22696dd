"""Finding a robot bundle: an installed one by name (the registry), or a bundle folder / ``robot.yaml``."""

from __future__ import annotations

import os
from pathlib import Path

from retargetkit.errors import RobotBundleError
from retargetkit.robots.loader import load_robot_bundle
from retargetkit.robots.types import RobotBundle

_bundle_cache: dict[str, RobotBundle] = {}


def is_bundle_path(name: str) -> bool:
    """True where a pipeline's ``robot:`` names a bundle folder or ``robot.yaml`` rather than an installed name."""
    return "/" in name or os.sep in name or name.endswith((".yaml", ".yml")) or Path(name).is_dir()


def find_bundle_yaml(path: str | os.PathLike) -> Path | None:
    """The ``robot.yaml`` at ``path``: the file itself, a bundle folder, or a package folder
    holding one bundle folder (``pyproject.toml`` + ``retargetkit_robot_NAME/``); else None."""
    p = Path(path)
    if p.is_file():
        return p
    if (p / "robot.yaml").is_file():
        return p / "robot.yaml"
    inner = sorted(p.glob("*/robot.yaml")) if p.is_dir() else []
    return inner[0] if len(inner) == 1 else None


def get_robot(name: str) -> RobotBundle:
    """The installed robot bundle ``name``, or the bundle at a path (a folder or its ``robot.yaml``,
    to try a bundle before it is packaged); loaded once. Unknown names list the installed ones."""
    from retargetkit import registry

    key = str(Path(name).resolve()) if is_bundle_path(name) else name
    if key not in _bundle_cache:
        if is_bundle_path(name):
            p = find_bundle_yaml(name)
            if p is None:
                raise RobotBundleError(f"no robot bundle at {name} (expected a folder with robot.yaml, or the robot.yaml)")
            _bundle_cache[key] = load_robot_bundle(p)
        else:
            reg = registry.lookup("robot", name)
            target = reg.target
            _bundle_cache[key] = target if isinstance(target, RobotBundle) else load_robot_bundle(target)
    return _bundle_cache[key]
