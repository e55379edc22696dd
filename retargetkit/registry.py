"""Registries of named things that plugins provide, filled through the hooks.

Each kind (source, retargeter, sink, export, robot, human profile) has one registry.
A registration may name the optional extra (``pip install 'retargetkit[EXTRA]'``) and the
modules it needs (``extra=("vmc", ("pythonosc",))``): ``retargetkit plugins`` lists it with
the extra and whether it is installed, and :func:`require_extra` says what to install.
No plugin can take over another's name:

- a name that a built-in plugin (the ``retargetkit`` distribution) registers
  stays the built-in's; another plugin registering it is refused, with a
  one-line error naming both;
- a name that two other plugins register is an error naming both whenever
  it is used (``lookup``), until one is uninstalled;
- either can be overridden only explicitly: ``RETARGETKIT_OVERRIDE`` lists
  ``kind:name=plugin`` entries (comma-separated) that pick the plugin
  (entry-point name) that gets the name, e.g. ``source:bvh=my_bvh``.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from typing import Any, Mapping

from retargetkit.errors import ConfigError, PluginConflictError, UnknownNameError
from retargetkit.plugins import BUILTIN_DISTRIBUTION, forget_plugins, get_plugin_manager, plugin_infos

log = logging.getLogger("retargetkit.plugins")

KINDS = {
    "source": "retargetkit_register_sources",
    "retargeter": "retargetkit_register_retargeters",
    "sink": "retargetkit_register_sinks",
    "export": "retargetkit_register_exports",
    "robot": "retargetkit_register_robots",
    "robot_section": "retargetkit_register_robot_sections",
    "human_profile": "retargetkit_register_human_profiles",
}

OVERRIDE_ENV = "RETARGETKIT_OVERRIDE"


@dataclass(frozen=True)
class Registration:
    """One registered thing: its name, what builds it, and who provided it."""

    kind: str
    name: str
    target: Any
    plugin: str
    distribution: str
    description: str = ""
    config: Any = None  #: the factory's :class:`~retargetkit.config.PluginConfig` class (None: the raw mapping)
    #: the optional extra it needs and the modules that extra installs (None: only the core's dependencies)
    extra: tuple[str, tuple[str, ...]] | None = None

    def missing_modules(self) -> list[str]:
        """The modules of its extra that are not installed (found without importing them)."""
        import importlib.util

        if self.extra is None:
            return []
        return [m for m in self.extra[1] if importlib.util.find_spec(m) is None]

    @property
    def builtin(self) -> bool:
        return self.distribution == BUILTIN_DISTRIBUTION

    def who(self) -> str:
        return f"plugin {self.plugin!r} ({self.distribution})"


_registries: dict[str, dict[str, Registration]] = {}
_conflicts: dict[str, dict[str, str]] = {}  # kind -> name -> why it cannot be used
_refused: dict[str, dict[str, list[str]]] = {}  # kind -> name -> refused takeovers of a built-in's name
_problems: list[str] = []
_told: set[str] = set()


def reset() -> None:
    """Forget what was collected (the plugins stay loaded)."""
    for d in (_registries, _conflicts, _refused):
        d.clear()
    _problems.clear()
    _told.clear()


def reset_plugins() -> None:
    """Forget loaded plugins and the registries (tests; a later call loads them again)."""
    forget_plugins()
    reset()


def overrides() -> dict[tuple[str, str], str]:
    """``RETARGETKIT_OVERRIDE`` as ``{(kind, name): plugin}``."""
    out: dict[tuple[str, str], str] = {}
    for item in (os.environ.get(OVERRIDE_ENV) or "").split(","):
        item = item.strip()
        if not item:
            continue
        kind, sep, rest = item.partition(":")
        name, sep2, plugin = rest.partition("=")
        if not (sep and sep2 and kind in KINDS and name and plugin):
            raise ConfigError(f"{item!r}: expected kind:name=plugin with kind one of {', '.join(KINDS)}",
                              None, OVERRIDE_ENV)
        out[(kind, name.strip())] = plugin.strip()
    return out


def _resolve(kind: str, name: str, regs: list[Registration], chosen: str | None) -> Registration | None:
    """The registration that gets ``name`` (None: a conflict, recorded)."""
    if len(regs) == 1 and chosen is None:
        return regs[0]
    if chosen is not None:
        pick = [r for r in regs if r.plugin == chosen]
        if pick:
            for r in regs:
                if r is not pick[0]:
                    _problems.append(f"{kind} {name!r}: {r.who()} overridden by {pick[0].who()} ({OVERRIDE_ENV})")
            return pick[0]
        _problems.append(f"{OVERRIDE_ENV} names plugin {chosen!r} for {kind} {name!r}, which it does not register")
        if len(regs) == 1:
            return regs[0]
    builtins = [r for r in regs if r.builtin]
    if len(builtins) == 1:
        others = [r for r in regs if r is not builtins[0]]
        for r in others:
            msg = (f"{r.who()} may not register {kind} {name!r}, the built-in {builtins[0].who()}'s name: refused "
                   f"(to let it override, set {OVERRIDE_ENV}={kind}:{name}={r.plugin})")
            _refused.setdefault(kind, {}).setdefault(name, []).append(msg)
            _problems.append(msg)
        return builtins[0]
    names = " and ".join(r.who() for r in regs)
    msg = (f"{kind} {name!r} is registered by {names}: uninstall one, or choose with "
           f"{OVERRIDE_ENV}={kind}:{name}={regs[-1].plugin}")
    _conflicts.setdefault(kind, {})[name] = msg
    _problems.append(msg)
    return None


def _collect(kind: str) -> dict[str, Registration]:
    if kind in _registries:
        return _registries[kind]
    pm = get_plugin_manager()
    dists = {i.name: i.distribution for i in plugin_infos() if i.loaded}
    found: dict[str, list[Registration]] = {}
    hook = getattr(pm.hook, KINDS[kind])
    for impl in hook.get_hookimpls():
        plugin = impl.plugin_name

        def register(name: str, target: Any, description: str = "", *, config: Any = None,
                     extra: tuple[str, tuple[str, ...] | list[str]] | None = None, _plugin: str = plugin) -> None:
            extra_t = None if extra is None else (str(extra[0]), tuple(extra[1]))
            found.setdefault(name, []).append(
                Registration(kind, name, target, _plugin, dists.get(_plugin, "?"), description, config, extra_t))

        try:
            impl.function(register=register)
        except Exception as e:  # isolate a broken plugin
            _problems.append(f"plugin {plugin!r} failed to register {kind}s: {type(e).__name__}: {e}")
    chosen = overrides()
    table: dict[str, Registration] = {}
    for name, regs in found.items():
        reg = _resolve(kind, name, regs, chosen.get((kind, name)))
        if reg is not None:
            table[name] = reg
    _registries[kind] = table
    return table


def all_registered(kind: str) -> dict[str, Registration]:
    """Every usable registration of ``kind`` by name (conflicting names left out)."""
    return dict(_collect(kind))


def lookup(kind: str, name: str) -> Registration:
    """The registration of ``name``.

    :class:`UnknownNameError` lists the installed names; a name two plugins
    register raises :class:`PluginConflictError` naming both. A refused
    takeover of a built-in's name is logged (once) as an error.
    """
    table = _collect(kind)
    if name in _conflicts.get(kind, {}):
        raise PluginConflictError(_conflicts[kind][name])
    if name not in table:
        raise UnknownNameError(kind.replace("_", " "), name, list(table))
    for msg in _refused.get(kind, {}).get(name, []):
        if msg not in _told:
            _told.add(msg)
            log.error("%s", msg)
    return table[name]


def require_extra(what: str, extra: str, modules: tuple[str, ...] | list[str]) -> None:
    """Raise :class:`~retargetkit.errors.RetargetkitError` naming the pip command when one of
    ``modules`` (what the optional ``extra`` installs) is missing; ``what`` says who needs it
    (``"the vmc source"``)."""
    import importlib.util

    from retargetkit.errors import RetargetkitError

    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise RetargetkitError(f"{what} needs {', '.join(missing)}: pip install 'retargetkit[{extra}]'")


def problems() -> list[str]:
    """Conflicting names, refused takeovers, overrides and failed registrations seen so far."""
    for kind in KINDS:
        _collect(kind)
    return list(_problems)


def build(kind: str, name: str, config: Mapping[str, Any] | None, context: Any) -> Any:
    """Build ``name`` from a stage's mapping: its registered config class (if any) checks the mapping
    (unknown keys, types, bounds, with the key path ``context.key`` in the file ``context.config_path``)
    and the factory gets the parsed config; a factory registered without one gets the mapping."""
    from retargetkit.config import Checker

    reg = lookup(kind, name)
    if reg.config is None:
        return reg.target(config, context)
    path = getattr(context, "config_path", None)
    c = Checker(dict(config or {}), str(path) if path else None, getattr(context, "key", ""))
    return reg.target(reg.config.parse(c, context), context)
