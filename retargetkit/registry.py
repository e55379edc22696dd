"""Registries of named things that plugins provide, filled through the hooks.

Each kind (source, retargeter, sink, robot, human profile) has one registry.
A name registered twice is an error reported against the second plugin.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from .errors import UnknownNameError

KINDS = {
    "source": "retargetkit_register_sources",
    "retargeter": "retargetkit_register_retargeters",
    "sink": "retargetkit_register_sinks",
    "robot": "retargetkit_register_robots",
    "human_profile": "retargetkit_register_human_profiles",
}


@dataclass(frozen=True)
class Registration:
    """One registered thing: its name, what builds it, and who provided it."""

    kind: str
    name: str
    target: Any
    plugin: str
    distribution: str
    description: str = ""


_registries: dict[str, dict[str, Registration]] = {}
_conflicts: list[str] = []


def reset() -> None:
    _registries.clear()
    _conflicts.clear()


def _collect(kind: str) -> dict[str, Registration]:
    from .plugins import get_plugin_manager, plugin_infos

    if kind in _registries:
        return _registries[kind]
    pm = get_plugin_manager()
    dists = {i.name: i.distribution for i in plugin_infos()}
    table: dict[str, Registration] = {}
    hook = getattr(pm.hook, KINDS[kind])
    for impl in hook.get_hookimpls():  # registration order: the first plugin to register a name keeps it
        plugin = impl.plugin_name

        def register(name: str, target: Any, description: str = "", *, _plugin: str = plugin) -> None:
            if name in table:
                _conflicts.append(
                    f"{kind} {name!r} from plugin {_plugin!r} ignored: already registered by {table[name].plugin!r}"
                )
                return
            table[name] = Registration(kind, name, target, _plugin, dists.get(_plugin, "?"), description)

        try:
            impl.function(register=register)
        except Exception as e:  # isolate a broken plugin
            _conflicts.append(f"plugin {plugin!r} failed to register {kind}s: {type(e).__name__}: {e}")
    _registries[kind] = table
    return table


def all_registered(kind: str) -> dict[str, Registration]:
    """Every registration of ``kind`` by name."""
    return dict(_collect(kind))


def lookup(kind: str, name: str) -> Registration:
    """The registration of ``name``; :class:`UnknownNameError` lists the installed ones."""
    table = _collect(kind)
    if name not in table:
        raise UnknownNameError(kind.replace("_", " "), name, list(table))
    return table[name]


def problems() -> list[str]:
    """Duplicate names and failed registrations seen so far."""
    for kind in KINDS:
        _collect(kind)
    return list(_conflicts)


def build(kind: str, name: str, *args: Any, **kwargs: Any) -> Any:
    """Call the registered factory of ``name``."""
    factory: Callable[..., Any] = lookup(kind, name).target
    return factory(*args, **kwargs)
