"""Which headless GL backend to ask mujoco for (no mujoco or OpenGL import here)."""

from __future__ import annotations

import ctypes

#: shared libraries each backend needs
LIBRARIES = {"egl": ("libEGL.so.1", "libEGL.so"), "osmesa": ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")}


def _loadable(name: str) -> bool:
    try:
        ctypes.CDLL(name)
        return True
    except OSError:
        return False


def has_library(backend: str) -> bool:
    """False only when ``backend`` is known here and none of its libraries loads."""
    names = LIBRARIES.get(backend)
    return names is None or any(_loadable(n) for n in names)


def default_backend() -> str:
    """``egl`` if libEGL loads, else ``osmesa`` if libOSMesa does, else ``egl`` (fails later, clearly)."""
    for backend in ("egl", "osmesa"):
        if has_library(backend):
            return backend
    return "egl"
