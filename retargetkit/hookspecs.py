"""Hook specifications: how plugins add sources, retargeters, sinks, robots, robot.yaml sections,
profiles and commands.

Every hook receives a ``register`` callback owned by the core; plugins never
touch a registry directly. A plugin module implements any subset::

    from retargetkit.hookspecs import hookimpl

    @hookimpl
    def retargetkit_register_retargeters(register):
        register("mine", MyRetargeter, description="my method")
"""

from __future__ import annotations

from typing import Any, Callable

import pluggy

PROJECT = "retargetkit"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)

Register = Callable[..., None]


@hookspec
def retargetkit_register_sources(register: Register) -> None:
    """Register motion sources: ``register(name, factory, description=...)``.

    ``factory(config, context)`` returns a :class:`retargetkit.source.MotionSource`.
    """


@hookspec
def retargetkit_register_retargeters(register: Register) -> None:
    """Register retargeters: ``register(name, factory, description=...)``.

    ``factory(config, context)`` returns a :class:`retargetkit.retargeter.Retargeter`.
    """


@hookspec
def retargetkit_register_sinks(register: Register) -> None:
    """Register robot sinks: ``register(name, factory, description=...)``.

    ``factory(config, context)`` returns a :class:`retargetkit.sink.RobotSink`.
    """


@hookspec
def retargetkit_register_exports(register: Register) -> None:
    """Register dataset exports of a batch folder: ``register(name, write, description=...)``.

    ``write(ctx)`` gets a :class:`retargetkit.formats.exports.ExportContext` (the folder, its
    manifest rows, the robot) and returns the paths it wrote under ``ctx.out / "export"``;
    ``retargetkit batch --export NAME`` runs it.
    """


@hookspec
def retargetkit_register_robots(register: Register) -> None:
    """Register robot bundles: ``register(name, path_to_robot_yaml, description=...)``.

    The bundle is loaded lazily, only when a pipeline or command names it.
    """


@hookspec
def retargetkit_register_robot_sections(register: Register) -> None:
    """Register the plugin sections of robot.yaml: ``register(name, validate, description=...)``.

    A bundle's ``plugins: {name: {...}}`` section belongs to the plugin that registers
    ``name``; ``validate(section, where)`` returns the checked mapping or raises
    :class:`retargetkit.errors.ConfigError` with the key path (``where`` is the file).
    """


@hookspec
def retargetkit_register_human_profiles(register: Register) -> None:
    """Register human skeleton profiles: ``register(name, path_to_profile_yaml)``."""


@hookspec
def retargetkit_register_commands(subparsers: Any) -> None:
    """Add CLI sub-commands to the ``retargetkit`` argparse ``subparsers``.

    A command sets ``func=callable(args) -> int`` with ``set_defaults``.
    """
