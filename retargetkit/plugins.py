"""Plugin discovery through the ``retargetkit`` entry-point group.

Built-in plugins register through the same entry points as third-party
ones; the core never imports a plugin by name. A plugin that fails to
import is recorded and reported by ``retargetkit plugins``; other commands
keep working (set ``RETARGETKIT_STRICT_PLUGINS=1`` to make it fatal).
``RETARGETKIT_LOAD_PLUGINS`` (comma-separated distribution or entry-point
names; empty = none) limits what is loaded.
"""

from __future__ import annotations

import os
import traceback
from dataclasses import dataclass, field
from importlib.metadata import entry_points

import pluggy

from retargetkit import hookspecs
from retargetkit.errors import RetargetkitError

ENTRY_POINT_GROUP = "retargetkit"
BUILTIN_DISTRIBUTION = "retargetkit"  # its entry points keep their names against any other distribution


@dataclass
class PluginInfo:
    """What was found for one entry point."""

    name: str
    distribution: str
    version: str
    module: str
    loaded: bool = False
    error: str | None = None
    hooks: list[str] = field(default_factory=list)


_pm: pluggy.PluginManager | None = None
_infos: list[PluginInfo] = []


def _allowed() -> set[str] | None:
    value = os.environ.get("RETARGETKIT_LOAD_PLUGINS")
    if value is None:
        return None
    return {v.strip() for v in value.split(",") if v.strip()}


def get_plugin_manager() -> pluggy.PluginManager:
    """The plugin manager, with every allowed entry-point plugin loaded (idempotent)."""
    global _pm
    if _pm is not None:
        return _pm
    _infos.clear()  # (re)loading: a strict-mode failure before must not leave duplicates
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    allowed = _allowed()
    strict = os.environ.get("RETARGETKIT_STRICT_PLUGINS") == "1"
    seen: dict[str, tuple[str, str]] = {}  # entry-point name -> (distribution, module)
    def order(ep) -> tuple[str, bool, str]:  # by name; for a name taken twice, the built-in first
        d = ep.dist.name if ep.dist is not None else "?"
        return ep.name, d != BUILTIN_DISTRIBUTION, d

    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=order):
        dist = ep.dist.name if ep.dist is not None else "?"
        version = ep.dist.version if ep.dist is not None else "?"
        if ep.name in seen:
            if seen[ep.name] != (dist, ep.value):  # the same plugin seen twice on the path is not a duplicate
                first_dist, first_module = seen[ep.name]
                _infos.append(PluginInfo(ep.name, dist, version, ep.value, error=(
                    f"duplicate entry-point name {ep.name!r}: already taken by {first_dist} ({first_module}); "
                    "not loaded")))
            continue
        seen[ep.name] = (dist, ep.value)
        info = PluginInfo(ep.name, dist, version, ep.value)
        _infos.append(info)
        if allowed is not None and ep.name not in allowed and dist not in allowed:
            info.error = "not loaded (RETARGETKIT_LOAD_PLUGINS)"
            continue
        module = None
        try:
            module = ep.load()
            pm.register(module, name=ep.name)
            try:
                pm.check_pending()  # a hook that no spec declares (a typo) is this plugin's fault
            except pluggy.PluginValidationError as e:
                pm.unregister(module)
                raise pluggy.PluginValidationError(module, f"invalid hook: {e}") from None
            info.loaded = True
            info.hooks = sorted(h.name for h in pm.get_hookcallers(module) or [])
        except Exception as e:  # a broken plugin must not take the CLI down
            if strict:
                raise RetargetkitError(f"plugin {ep.name!r} ({dist}) failed to load: {type(e).__name__}: {e}") from e
            info.error = f"{type(e).__name__}: {e}"
            info.traceback = traceback.format_exc()  # type: ignore[attr-defined]
    _pm = pm
    return pm


def plugin_infos() -> list[PluginInfo]:
    """What was found and loaded, in entry-point name order."""
    get_plugin_manager()
    return list(_infos)


def forget_plugins() -> None:
    """Forget the plugin manager and what was found (``registry.reset_plugins`` also clears the registries)."""
    global _pm
    _pm = None
    _infos.clear()
