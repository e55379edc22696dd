"""Helpers to read YAML safely and validate plain-data configuration.

Errors name the file and the dotted key path (``retargeters[1].weights.head``).
"""

from __future__ import annotations

import copy
import math
import os
import re
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import yaml

from retargetkit.errors import ConfigError


class SafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that also reads YAML 1.2 floats without a dot (``5e-5``, ``1E3``) as
    numbers; PyYAML's YAML 1.1 rules make them strings, a classic trap for learning rates."""


SafeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


#: most values a document may expand to through its aliases (a "billion laughs" file expands to 10^9)
MAX_YAML_VALUES = 1_000_000


class YAMLShapeError(yaml.YAMLError):
    """A document that parses but cannot be used as data: nested too deeply, containing itself, or
    expanding through its aliases to more than :data:`MAX_YAML_VALUES` values."""

    def __init__(self, problem: str):
        super().__init__(problem)
        self.problem = problem


def _check_shape(data: Any) -> None:
    """Raise :class:`YAMLShapeError` where aliases make ``data`` contain itself or expand past
    :data:`MAX_YAML_VALUES` values (without recursion: each shared node is counted once per use)."""
    size: dict[int, int] = {}  # container id -> its expanded size, once done
    on_path: set[int] = set()
    stack: list[tuple[Any, bool]] = [(data, False)]
    while stack:
        node, done = stack.pop()
        if not isinstance(node, (dict, list)):
            continue
        i = id(node)
        children = list(node.keys()) + list(node.values()) if isinstance(node, dict) else node
        if done:
            on_path.discard(i)
            size[i] = 1 + sum(size.get(id(c), 1) for c in children)
            if size[i] > MAX_YAML_VALUES:
                raise YAMLShapeError(f"its aliases expand to more than {MAX_YAML_VALUES:,} values")
            continue
        if i in size:
            continue
        if i in on_path:
            raise YAMLShapeError("an alias refers to a mapping or list that contains it (the document contains itself)")
        on_path.add(i)
        stack.append((node, True))
        stack.extend((c, False) for c in children if isinstance(c, (dict, list)) and id(c) not in size)


def parse_yaml(text: str) -> Any:
    """Parse YAML text with :class:`SafeLoader` (safe: plain data only); a document nested too deeply,
    containing itself or expanding past :data:`MAX_YAML_VALUES` values is a :class:`YAMLShapeError`."""
    try:
        data = yaml.load(text, Loader=SafeLoader)  # noqa: S506 -- SafeLoader subclass
    except RecursionError:
        raise YAMLShapeError("nested too deeply") from None
    _check_shape(data)
    return data


def load_yaml(path: str | os.PathLike, error_cls: type[ConfigError] = ConfigError) -> Any:
    """Safely load a YAML file (:func:`parse_yaml`); any problem is a one-line ``error_cls``."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error_cls("file not found", str(p)) from None
    except IsADirectoryError:
        raise error_cls("is a directory, expected a YAML file", str(p)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise error_cls(f"cannot read: {e}", str(p)) from None
    try:
        return parse_yaml(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"{p}:{mark.line + 1}" if mark is not None else str(p)
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise error_cls(f"invalid YAML: {problem}", where) from None


def join_key(prefix: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{prefix}[{key}]"
    return f"{prefix}.{key}" if prefix else str(key)


#: the largest integer a config value may be (64-bit: what sockets, queues and arrays take)
MAX_INTEGER = 2**63 - 1


class Checker:
    """Typed access into a nested mapping that raises :class:`ConfigError` with key paths."""

    def __init__(self, data: Any, path: str | None = None, key: str = "", error_cls: type[ConfigError] = ConfigError):
        self.data = data
        self.path = path
        self.key = key
        self.error_cls = error_cls

    def error(self, message: str, key: str | None = None) -> ConfigError:
        return self.error_cls(message, self.path, key if key is not None else (self.key or None))

    def key_of(self, key: str | int) -> str:
        """The full key path of ``key`` below this mapping (for :meth:`error`)."""
        return join_key(self.key, key)

    def child(self, key: str | int, data: Any) -> "Checker":
        return Checker(data, self.path, join_key(self.key, key), self.error_cls)

    def mapping(self) -> Mapping[str, Any]:
        if not isinstance(self.data, Mapping):
            raise self.error(f"expected a mapping, got {type(self.data).__name__}")
        return self.data

    def only(self, allowed: Iterable[str]) -> None:
        allowed = list(allowed)
        for k in self.mapping():
            if k not in allowed:
                raise self.error(f"unknown key (allowed: {', '.join(allowed)})", join_key(self.key, str(k)))

    def get(self, key: str, default: Any = ..., types: type | tuple[type, ...] | None = None) -> Any:
        m = self.mapping()
        if key not in m:
            if default is ...:
                raise self.error("missing required key", join_key(self.key, key))
            return default
        value = m[key]
        wrong_type = types is not None and not isinstance(value, types)
        bool_for_number = isinstance(value, bool) and types in (int, float, (int, float))
        if wrong_type or bool_for_number:
            names = types.__name__ if isinstance(types, type) else " or ".join(t.__name__ for t in types)
            raise self.error(f"expected {names}, got {value!r}", join_key(self.key, key))
        return value

    def sub(self, key: str, default: Any = ...) -> "Checker":
        return self.child(key, self.get(key, default))

    def _absent_or_null(self, key: str, default: Any) -> bool:
        """True when ``key`` should take ``default``: it is missing (and a default
        exists), or it is ``null`` and the default is ``None`` too."""
        m = self.mapping()
        if default is ...:
            return False
        return key not in m or (m[key] is None and default is None)

    def number(self, key: str, default: Any = ..., minimum: float | None = None, maximum: float | None = None) -> float:
        if self._absent_or_null(key, default):
            return default
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v:  # v != v: NaN
            raise self.error(f"expected a number, got {v!r}", join_key(self.key, key))
        try:
            finite = math.isfinite(v)
        except OverflowError:  # an int too large for a float
            finite = False
        if not finite:
            raise self.error(f"expected a finite number, got {_show(v)}", join_key(self.key, key))
        if minimum is not None and v < minimum or maximum is not None and v > maximum:
            raise self.error(f"expected a number {_range(minimum, maximum)}, got {v!r}", join_key(self.key, key))
        return float(v)

    def integer(self, key: str, default: Any = ..., minimum: int | None = None, maximum: int | None = None) -> int:
        if self._absent_or_null(key, default):
            return default
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(f"expected an integer, got {v!r}", join_key(self.key, key))
        if abs(v) > MAX_INTEGER:
            raise self.error(f"expected an integer of at most {MAX_INTEGER:,} in size, got {_show(v)}",
                             join_key(self.key, key))
        if minimum is not None and v < minimum or maximum is not None and v > maximum:
            raise self.error(f"expected an integer {_range(minimum, maximum)}, got {v!r}", join_key(self.key, key))
        return v

    def choice(self, key: str, choices: Sequence[str], default: Any = ...) -> str:
        v = self.get(key, default)
        if v not in choices:
            raise self.error(f"expected one of {', '.join(map(str, choices))}, got {v!r}", join_key(self.key, key))
        return v


def _show(v: Any) -> str:
    """``repr(v)``, shortened where long (an integer of 400 digits)."""
    r = repr(v)
    return r if len(r) <= 40 else f"{r[:20]}... ({len(r)} characters)"


def _range(minimum: float | None, maximum: float | None) -> str:
    """``in [a, b]``, ``>= a`` or ``<= b``."""
    if minimum is not None and maximum is not None:
        return f"in [{minimum}, {maximum}]"
    return f">= {minimum}" if minimum is not None else f"<= {maximum}"


def _parse_key(key: str) -> list[str | int]:
    parts: list[str | int] = []
    for piece in key.replace("[", ".").replace("]", "").split("."):
        if piece == "":
            continue
        parts.append(int(piece) if piece.isdigit() else piece)
    return parts


def apply_overrides(data: Any, overrides: Sequence[str]) -> Any:
    """Apply ``dotted.key=value`` overrides (value parsed as YAML) to a copy of ``data``."""
    data = copy.deepcopy(data) if data is not None else {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected dotted.key=value")
        key, raw = item.split("=", 1)
        try:
            value = parse_yaml(raw)
        except yaml.YAMLError:
            value = raw
        parts = _parse_key(key)
        if not parts:
            raise ConfigError(f"--set {item!r}: empty key")
        node = data
        for i, part in enumerate(parts[:-1]):
            nxt = parts[i + 1]
            if isinstance(part, int):
                if not isinstance(node, list) or part >= len(node):
                    raise ConfigError(f"--set {item!r}: no list item {part} at {'.'.join(map(str, parts[:i])) or 'top'}")
                node = node[part]
            else:
                if not isinstance(node, dict):
                    raise ConfigError(f"--set {item!r}: {'.'.join(map(str, parts[:i]))} is not a mapping")
                if part not in node or node[part] is None:
                    node[part] = [] if isinstance(nxt, int) else {}
                node = node[part]
        last = parts[-1]
        if isinstance(last, int):
            if not isinstance(node, list):
                raise ConfigError(f"--set {item!r}: not a list")
            if last < len(node):
                node[last] = value
            elif last == len(node):
                node.append(value)
            else:
                raise ConfigError(f"--set {item!r}: list index {last} out of range")
        else:
            if not isinstance(node, dict):
                raise ConfigError(f"--set {item!r}: not a mapping")
            node[last] = value
    return data


class Config:
    """Base of every configuration class: a dataclass read from a YAML mapping in one way.

    :meth:`parse` is the one place where a mapping is checked: unknown keys are refused, and
    each field is read by its annotation with the bounds and choices in its ``metadata``:

    - ``str``, ``bool``, ``int``, ``float``, ``Path``, each optionally ``| None``; ``minimum``,
      ``maximum`` and ``choices`` bound them (``choices`` may be a callable returning them,
      for choices known only when the config is read);
    - a union of those (``str | bool``, ``str | list[str]``): the value must be one of the
      types, a list's items are read as ``T``;
    - ``list[T]`` / ``tuple[T, ...]`` (``length`` fixes the length, ``nonempty`` refuses ``[]``);
    - ``dict[str, T]`` (``keys`` lists the allowed keys; with ``merge`` the given entries
      update the default mapping instead of replacing it);
    - another :class:`Config` subclass, alone or as ``T`` of a list or dict: a nested
      mapping, read the same way;
    - anything else is taken as it is.

    A field without a default is required; a field with ``init=False`` is not a key (it is
    derived, in :meth:`check`). The YAML key of a field is its name, or ``metadata["key"]``.
    Checks that span fields go in :meth:`check`. Errors carry the file and the key path
    (``file.yaml: train.lr: expected a number >= 0.0, got -1``).
    """

    #: keys accepted besides the fields (a plugin stage's ``type`` and ``name``)
    COMMON_KEYS: tuple[str, ...] = ()

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """The YAML keys of the fields, in field order."""
        import dataclasses

        if not dataclasses.is_dataclass(cls):
            return ()
        return tuple(f.metadata.get("key", f.name) for f in dataclasses.fields(cls) if f.init)

    @classmethod
    def parse(cls, c: "Checker", context: Any = None) -> "Config":
        """The validated config from ``c`` (a :class:`Checker` on the mapping)."""
        import dataclasses
        import typing

        c.mapping()
        c.only(cls.COMMON_KEYS + cls.keys())
        hints = typing.get_type_hints(cls)
        values: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            default = f.default if f.default is not dataclasses.MISSING else (
                f.default_factory() if f.default_factory is not dataclasses.MISSING else ...)
            values[f.name] = _read_field(c, f.metadata.get("key", f.name), hints.get(f.name, Any), default,
                                         f.metadata, context)
        out = cls(**values)
        out.check(c, context)
        return out

    @classmethod
    def from_data(cls, data: Any, path: str | os.PathLike | None = None, key: str = "",
                  context: Any = None, error_cls: type[ConfigError] = ConfigError) -> "Config":
        """The validated config from plain data (``None`` is an empty mapping); errors name ``path``
        and key paths below ``key``."""
        return cls.parse(Checker({} if data is None else data, str(path) if path else None, key, error_cls), context)

    @classmethod
    def load(cls, path: str | os.PathLike, overrides: Sequence[str] = (), context: Any = None) -> "Config":
        """Read a YAML file, apply ``--set`` overrides and validate it."""
        return cls.from_data(apply_overrides(load_yaml(path), overrides), path, context=context)

    def check(self, c: "Checker", context: Any = None) -> None:
        """Cross-field checks and derived fields; raise ``c.error(message, c.key_of(field))``.
        Nothing by default."""

    def to_dict(self) -> dict[str, Any]:
        import dataclasses

        return dataclasses.asdict(self)


def bounds(minimum: float | None = None, maximum: float | None = None, **more: Any) -> dict[str, Any]:
    """A field's ``metadata`` with its bounds: ``field(default=0.5, metadata=bounds(0.0, 1.0))``;
    ``more`` adds the other metadata (``keys``, ``merge``, ``length``, ...)."""
    return {"minimum": minimum, "maximum": maximum, **more}


class PluginConfig(Config):
    """Base of a plugin stage's configuration class, registered with its factory:
    ``register(name, factory, config=MyConfig)``; the core then calls
    ``factory(MyConfig.parse(checker, context), context)``. ``type`` and ``name`` name the
    stage and are accepted besides the fields; everything else is :class:`Config`'s.
    """

    COMMON_KEYS = ("type", "name")


_SCALARS = (str, bool, int, float, Path)
_NOUNS = {float: "numbers", int: "integers", str: "strings"}


def _split_optional(hint: Any) -> tuple[Any, bool]:
    """``(T, True)`` for ``T | None``; a union of several scalar types stays a union."""
    import types
    import typing

    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return (rest[0] if len(rest) == 1 else typing.Union[tuple(rest)]), True
    return hint, False


def _union_types(hint: Any) -> tuple[type, ...] | None:
    """The runtime types of a union of scalars and containers (``str | list[str]``), else None."""
    import types
    import typing

    if typing.get_origin(hint) not in (typing.Union, types.UnionType):
        return None
    out = tuple(typing.get_origin(a) or a for a in typing.get_args(hint))
    return out if all(t in _SCALARS or t in (list, dict) for t in out) else None


def _scalar(c: "Checker", key: str | int, base: Any, default: Any, meta: Mapping[str, Any], context: Any = None) -> Any:
    """One value of the mapping ``c`` by its type (a nested :class:`Config` included)."""
    import typing

    if isinstance(base, type) and issubclass(base, Config):
        return base.parse(c.sub(key), context)
    if "choices" in meta:
        choices = meta["choices"]() if callable(meta["choices"]) else meta["choices"]
        return c.choice(key, tuple(choices), default)
    union = _union_types(base)
    if union is not None:
        v = c.get(key, default, types=union)
        listed = [a for a in typing.get_args(base) if typing.get_origin(a) is list]
        if isinstance(v, list) and listed:  # ``str | list[str]``: the items are checked too
            return _read_list(c, key, v, listed[0], meta, context)
        return v
    if base is bool:
        return c.get(key, default, types=bool)
    if base is int:
        return c.integer(key, default, minimum=meta.get("minimum"), maximum=meta.get("maximum"))
    if base is float:
        return c.number(key, default, minimum=meta.get("minimum"), maximum=meta.get("maximum"))
    if base in (str, Path):
        v = c.get(key, default, types=str)
        return Path(v) if base is Path and isinstance(v, str) else v
    return c.get(key, default)


def _read_list(c: "Checker", key: str | int, v: list, hint: Any, meta: Mapping[str, Any], context: Any = None) -> list:
    """The items of the list ``v`` at ``key``, each read as ``hint``'s item type (``nonempty``: at least one)."""
    import typing

    if meta.get("nonempty") and not v:
        raise c.error(f"expected a non-empty list, got {v!r}", c.key_of(key))
    args = typing.get_args(hint)
    item = args[0] if args else Any
    lc = c.child(key, {i: x for i, x in enumerate(v)})
    return [_scalar(lc, i, item, ..., meta, context) for i in range(len(v))]


def _read_field(c: "Checker", key: str, hint: Any, default: Any, meta: Mapping[str, Any], context: Any = None) -> Any:
    import typing

    base, optional = _split_optional(hint)
    m = c.mapping()
    if optional and key in m and m[key] is None:
        return None
    if key not in m and default is not ...:
        return default
    origin = typing.get_origin(base)
    if origin in (list, tuple):
        item = typing.get_args(base)[0] if typing.get_args(base) else Any
        v = c.get(key, default)
        n = meta.get("length")
        if not isinstance(v, (list, tuple)) or (n is not None and len(v) != n):
            what = f"a list of {n} {_NOUNS.get(item, 'items')}" if n is not None else "a list"
            raise c.error(f"expected {what}, got {v!r}", c.key_of(key))
        out = _read_list(c, key, list(v), list[item], meta, context)
        return tuple(out) if origin is tuple else out
    if origin is dict:
        item = typing.get_args(base)[1] if len(typing.get_args(base)) == 2 else Any
        sub = c.sub(key)
        sub.mapping()
        if "keys" in meta:
            sub.only(meta["keys"])
        out = dict(default) if meta.get("merge") and isinstance(default, Mapping) else {}
        for k in sub.mapping():
            out[k] = _scalar(sub, k, item, ..., meta, context)
        return out
    return _scalar(c, key, base, default, meta, context)
