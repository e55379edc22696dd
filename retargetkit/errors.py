"""The library's exceptions. Every user-facing error is a :class:`RetargetkitError`.

The CLI prints ``str(error)`` on one line and exits non-zero; messages name
the file, the line or key path, and what was expected.
"""

from __future__ import annotations


class RetargetkitError(Exception):
    """Base class of every error the library raises on purpose."""


class BVHError(RetargetkitError):
    """A BVH file could not be read: names the file and the line."""

    def __init__(self, message: str, path: str = "<string>", line: int | None = None):
        self.path = str(path)
        self.line = line
        self.reason = message
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


class ConfigError(RetargetkitError):
    """A YAML/JSON configuration is invalid: names the file and the key path."""

    def __init__(self, message: str, path: str | None = None, key: str | None = None):
        self.path = path
        self.key = key
        self.reason = message
        where = ": ".join(p for p in (path, key) if p)
        super().__init__(f"{where}: {message}" if where else message)


class RobotBundleError(ConfigError):
    """A robot bundle (``robot.yaml`` and its model) is invalid."""


class UnknownNameError(RetargetkitError, KeyError):
    """A name that no installed plugin provides; lists the names that exist."""

    def __init__(self, kind: str, name: str, available: list[str]):
        self.kind = kind
        self.name = name
        self.available = sorted(available)
        listing = ", ".join(self.available) if self.available else "none installed"
        super().__init__(f"unknown {kind} {name!r} (installed: {listing})")

    def __str__(self) -> str:  # KeyError would add quotes
        return self.args[0]


class SourceNotReady(RetargetkitError):
    """A live source has not delivered its skeleton within the time asked for (yet)."""


class PluginConflictError(RetargetkitError):
    """Two plugins register the same name, or one tries to take a built-in's name."""


class ProfileError(RetargetkitError):
    """A skeleton does not fit a human profile, or lacks a role that is needed."""


class CheckpointError(RetargetkitError):
    """A model checkpoint is missing, corrupted or made for another robot/skeleton."""
