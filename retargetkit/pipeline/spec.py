"""Pipeline files: parsed, validated and built (source, robot, retargeters, sinks).

A pipeline is YAML::

    source: {type: bvh, path: retargetkit/data/demo.bvh}
    robot: torobo
    retargeters: [{type: mink}, {type: placo}]
    sinks: [{type: files, dir: out/}, {type: mujoco, render: out/render.mp4}]

Every stage is a registered plugin chosen by ``type``; the rest of its
mapping is the plugin's own configuration. All stages are built (and their
configs validated) before any work starts, so a bad pipeline fails fast.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from retargetkit import registry
from retargetkit.config import Config, apply_overrides, join_key, load_yaml
from retargetkit.context import BuildContext
from retargetkit.errors import ConfigError, PluginConflictError, UnknownNameError
from retargetkit.retargeter import Retargeter
from retargetkit.robots.bundle import RobotBundle, find_bundle_yaml, get_robot, is_bundle_path
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.sink import RobotSink
from retargetkit.source import MotionSource


@dataclass(kw_only=True)
class PipelineFile(Config):
    """The top level of a pipeline file; each stage is checked by its plugin's config class when
    it is built, ``safety`` and ``teleop`` by ``retargetkit teleop``
    (:class:`~retargetkit.live.safety.SafetyConfig`, :class:`~retargetkit.live.teleop.TeleopConfig`)."""

    source: Any  # a stage: ``{type: ..., ...}`` or just the type
    robot: str  # an installed robot, or a bundle folder / robot.yaml
    retargeters: list[Any]
    sinks: list[Any] = field(default_factory=list)
    safety: Any = None
    teleop: Any = None
    name: str | None = None
    description: str | None = None


@dataclass
class StageSpec:
    """One stage of a pipeline: its plugin type, display name, config and key path."""

    kind: str
    type: str
    name: str
    config: dict[str, Any]
    key: str


@dataclass
class PipelineSpec:
    """A validated pipeline file (plugins not yet built)."""

    path: Path | None
    robot: str
    source: StageSpec
    retargeters: list[StageSpec]
    sinks: list[StageSpec]
    raw: dict[str, Any] = field(default_factory=dict)


def _check_name(kind: str, name: Any, path: str | None, key: str) -> None:
    """A one-line error at ``key`` unless exactly one plugin provides ``name``."""
    try:
        registry.lookup(kind, name)
    except PluginConflictError as e:
        raise ConfigError(str(e), path, key) from None
    except (UnknownNameError, TypeError):
        available = sorted(registry.all_registered(kind))
        hint = "; pip install retargetkit-robot-<name>" if kind == "robot" else ""
        raise ConfigError(f"unknown {kind} {name!r} (installed: {', '.join(available) or 'none'}{hint})", path, key) from None


def parse_stage(kind: str, item: Any, key: str, path: str | None) -> StageSpec:
    """One stage of a file (a ``kind`` plugin's ``type``, optional ``name``, its own keys) at ``key``."""
    if isinstance(item, str):
        item = {"type": item}
    if not isinstance(item, dict):
        raise ConfigError(f"expected a mapping, got {type(item).__name__}", path, key)
    available = sorted(registry.all_registered(kind))
    if "type" not in item:
        raise ConfigError(f"missing 'type' (installed {kind}s: {', '.join(available) or 'none'})", path, f"{key}.type")
    t = item["type"]
    _check_name(kind, t, path, f"{key}.type")
    name = item.get("name", t)
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise ConfigError("name must be a plain folder-safe string", path, f"{key}.name")
    config = {k: v for k, v in item.items() if k != "name"}
    return StageSpec(kind, t, name, config, key)


def parse_retargeters(items: list[Any], path: str | None, key: str = "retargeters") -> list[StageSpec]:
    """A file's retargeter stages: at least one, their names distinct."""
    if not items:
        raise ConfigError(f"needs at least one retargeter (installed: {', '.join(sorted(registry.all_registered('retargeter')))})",
                          path, key)
    stages = [parse_stage("retargeter", r, f"{key}[{i}]", path) for i, r in enumerate(items)]
    seen: set[str] = set()
    for r in stages:
        if r.name in seen:
            raise ConfigError(f"two retargeters named {r.name!r}; give one a 'name:'", path, f"{r.key}.name")
        seen.add(r.name)
    return stages


def check_string_keys(data: Any, path: str | None) -> None:
    """Every mapping key in ``data`` is a string: YAML reads an unquoted ``null``, ``true``, ``1`` or ``1.5``
    key as another type, which no stage's config names (and which batch cannot hash)."""
    stack: list[tuple[Any, str]] = [(data, "")]
    while stack:
        node, key = stack.pop()
        if isinstance(node, dict):
            for k, v in node.items():
                if not isinstance(k, str):
                    raise ConfigError(f"key {k!r} is not a string (quote it: YAML reads an unquoted null, true or 1 "
                                      "as another type)", path, key or None)
                stack.append((v, join_key(key, k)))
        elif isinstance(node, list):
            stack.extend((v, join_key(key, i)) for i, v in enumerate(node))


def parse_pipeline(data: Any, path: str | os.PathLike | None = None) -> PipelineSpec:
    """Validate the structure of a pipeline mapping and its plugin types."""
    p = str(path) if path is not None else None
    if data is None:
        raise ConfigError("pipeline file is empty", p)
    check_string_keys(data, p)
    f = PipelineFile.from_data(data, p)
    robot = f.robot
    if is_bundle_path(robot):  # a bundle folder or robot.yaml, tried before it is packaged
        found = BuildContext(robot=None, config_path=Path(p) if p else None).resolve(robot)
        if find_bundle_yaml(found) is None:
            raise ConfigError(f"no robot bundle at {robot} (expected a folder with robot.yaml, or the robot.yaml)", p, "robot")
        robot = str(found)
    else:
        _check_name("robot", robot, p, "robot")
    source = parse_stage("source", f.source, "source", p)
    retargeters = parse_retargeters(f.retargeters, p)
    sinks = [parse_stage("sink", s, f"sinks[{i}]", p) for i, s in enumerate(f.sinks)]
    return PipelineSpec(Path(p) if p else None, robot, source, retargeters, sinks, dict(data))


def load_pipeline(path: str | os.PathLike, overrides: Sequence[str] = ()) -> PipelineSpec:
    """Read, override and validate a pipeline file."""
    data = load_yaml(path)
    data = apply_overrides(data, overrides)
    return parse_pipeline(data, path)


@dataclass
class BuiltPipeline:
    """A pipeline with every stage constructed."""

    spec: PipelineSpec
    robot: RobotBundle
    source: MotionSource
    retargeters: dict[str, Retargeter]
    sinks: list[RobotSink]
    context: BuildContext


def _build(kind: str, stage: StageSpec, context: BuildContext) -> Any:
    context.key = stage.key
    return registry.build(kind, stage.type, stage.config, context)


def build_pipeline(spec: PipelineSpec, mode: str = "offline",
                   wait: Callable[[MotionSource], Skeleton] | None = None) -> BuiltPipeline:
    """Construct source, retargeters and sinks (validating each plugin's config).

    The retargeters are built for the source's skeleton, so a live source is
    waited for first: through ``wait`` (teleop's status lines) when given.
    """
    robot = get_robot(spec.robot)
    ctx = BuildContext(robot=robot, config_path=spec.path, mode=mode)
    source = _build("source", spec.source, ctx)
    retargeters = {}
    try:
        ctx.human = wait(source) if wait is not None else source.skeleton
        for r in spec.retargeters:
            retargeters[r.name] = _build("retargeter", r, ctx)
        sinks = [_build("sink", s, ctx) for s in spec.sinks]
    except BaseException:  # Ctrl-C while waiting for the device included
        source.close()
        raise
    return BuiltPipeline(spec, robot, source, retargeters, sinks, ctx)


__all__ = ["BuiltPipeline", "PipelineFile", "PipelineSpec", "StageSpec", "build_pipeline", "load_pipeline",
           "parse_pipeline", "parse_retargeters", "parse_stage"]
