"""Import paths from before the core was cut into rooms, kept working for third-party code.

``import retargetkit.robot`` (say) gives the very module ``retargetkit.robots.bundle``: one module object
under two names, so classes, registries and ``isinstance`` checks are shared. New code imports the new
paths; the table is docs/architecture.md's "moved modules".
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import warnings
from types import ModuleType

MOVED: dict[str, str] = {
    "retargetkit.adapter": "retargetkit.humans.adapter",
    "retargetkit.batch": "retargetkit.pipeline.batch",
    "retargetkit.bvh": "retargetkit.formats.bvh",
    "retargetkit.collisions": "retargetkit.robots.collision_pairs",
    "retargetkit.commands": "retargetkit.cli.commands",
    "retargetkit.fk": "retargetkit.kinematics.fk",
    "retargetkit.ik": "retargetkit.retargeting.ik",
    "retargetkit.ik.base": "retargetkit.retargeting.ik.base",
    "retargetkit.ik.collisions": "retargetkit.retargeting.ik.collisions",
    "retargetkit.ik.config": "retargetkit.retargeting.ik.config",
    "retargetkit.ik.model": "retargetkit.retargeting.ik.model",
    "retargetkit.ik.tasks": "retargetkit.retargeting.ik.tasks",
    "retargetkit.limb_error": "retargetkit.evaluation.limb_error",
    "retargetkit.metrics": "retargetkit.evaluation.metrics",
    "retargetkit.motion": "retargetkit.kinematics.motion",
    "retargetkit.profiles": "retargetkit.humans.profiles",
    "retargetkit.recording": "retargetkit.live.recording",
    "retargetkit.rigs": "retargetkit.humans.rigs",
    "retargetkit.robot": "retargetkit.robots.bundle",
    "retargetkit.robot_model": "retargetkit.robots.mujoco_fk",
    "retargetkit.robotgen": "retargetkit.robots.generator",
    "retargetkit.robotgen.bundle": "retargetkit.robots.generator.package",
    "retargetkit.robotgen.model": "retargetkit.robots.generator.model",
    "retargetkit.robotgen.skeleton": "retargetkit.robots.generator.skeleton",
    "retargetkit.robotgen.tree": "retargetkit.robots.generator.tree",
    "retargetkit.rotations": "retargetkit.kinematics.rotations",
    "retargetkit.safety": "retargetkit.live.safety",
    "retargetkit.skeleton": "retargetkit.kinematics.skeleton",
    "retargetkit.splits": "retargetkit.evaluation.splits",
    "retargetkit.targets": "retargetkit.retargeting.targets",
    "retargetkit.teleop": "retargetkit.live.teleop",
    "retargetkit.velocity": "retargetkit.retargeting.velocity",
}
# ``retargetkit.pipeline`` and ``retargetkit.evaluation`` became packages of the same name that export
# what the modules did; ``retargetkit.cli`` became a package whose ``main`` is the same entry point.


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(f"{spec.name} moved to {self.target}", DeprecationWarning, stacklevel=2)
        module = importlib.import_module(self.target)
        self._spec = module.__spec__  # the import system sets the alias spec on it next
        return module

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run (the target is imported); its own spec is put back."""
        module.__spec__ = self._spec

    def get_code(self, fullname: str):
        """The target's code, for ``python -m OLD.PATH`` (runpy runs it as ``__main__``)."""
        spec = importlib.util.find_spec(self.target)
        return spec.loader.get_code(self.target)  # type: ignore[union-attr]


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Resolves an old import path to the module now at its new one."""

    def find_spec(self, fullname: str, path, target=None) -> importlib.machinery.ModuleSpec | None:
        new = MOVED.get(fullname)
        if new is None:
            return None
        is_package = fullname in ("retargetkit.ik", "retargetkit.robotgen")
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(new), is_package=is_package)


def install() -> None:
    """Add the finder once (idempotent)."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedModuleFinder())  # before the path finder, which would load a copy
