"""Offscreen rendering: GL backend choice, labelled frames, MP4 video and contact sheet."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from retargetkit.errors import RetargetkitError

from .glselect import LIBRARIES, has_library

BACKENDS = ("egl", "osmesa")
INSTALL_HINT = ("install libegl1 + libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa), "
                "or set MUJOCO_GL, or turn rendering off (render: false, contact_sheet: false)")


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0] if text else ''}".rstrip(": ")


def _context_class(backend: str):
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    elif backend == "glfw":
        from mujoco.glfw import GLContext
    else:
        raise ImportError(f"unknown MUJOCO_GL backend {backend!r}")
    return GLContext


def _gl_context_module():
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # mujoco < 3.4 layout
        from mujoco import gl_context
    return gl_context


def make_renderer(model, width: int, height: int, max_geom: int = 10000):
    """A ``mujoco.Renderer``, trying ``$MUJOCO_GL`` (default egl) then osmesa.

    ``mujoco`` picks its GL backend when first imported; if another plugin
    imported it before ``MUJOCO_GL`` was set, the backend class is swapped
    here. Returns ``(renderer, backend)``; raises a one-line
    :class:`RetargetkitError` when no offscreen backend works.
    """
    import mujoco

    glc = _gl_context_module()
    requested = os.environ.get("MUJOCO_GL", "egl").lower().strip() or "egl"
    order = [requested] + [b for b in BACKENDS if b != requested]
    # the offscreen buffer must hold the frame
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    errors = []
    for backend in order:
        bound = os.environ.get("PYOPENGL_PLATFORM", "").lower()
        if "OpenGL.platform" in sys.modules and bound and bound != backend and backend in BACKENDS:
            # PyOpenGL binds one platform per process
            errors.append(f"{backend}: not tried (this process already uses {bound}; run with MUJOCO_GL={backend})")
            continue
        if not has_library(backend):
            errors.append(f"{backend}: {' / '.join(LIBRARIES[backend])} not found")
            continue
        try:
            cls = _context_class(backend)
            if getattr(glc, "GLContext", None) is not cls:
                glc.GLContext = cls
            renderer = mujoco.Renderer(model, height=height, width=width, max_geom=max_geom)
            return renderer, backend
        except Exception as e:  # ImportError, GL errors, RuntimeError from the context
            errors.append(f"{backend}: {_first_line(e)}")
    raise RetargetkitError(f"MuJoCo offscreen rendering is unavailable ({'; '.join(errors)}); {INSTALL_HINT}")


# -- labels ---------------------------------------------------------------------------------------

_font_cache: dict[int, object] = {}


def _font(size: int):
    if size not in _font_cache:
        from PIL import ImageFont

        try:
            _font_cache[size] = ImageFont.load_default(size=size)
        except TypeError:  # Pillow < 10.1: fixed bitmap font
            _font_cache[size] = ImageFont.load_default()
    return _font_cache[size]


def label(image: np.ndarray, lines: Sequence[str], size: int | None = None) -> np.ndarray:
    """``image`` with text in its top-left corner (unchanged when Pillow is missing)."""
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        return image
    h = image.shape[0]
    size = size or max(11, h // 24)
    pil = Image.fromarray(image)
    draw = ImageDraw.Draw(pil)
    font = _font(size)
    y = max(2, size // 3)
    for text in lines:
        draw.text((size // 2, y), text, fill=(255, 255, 255), font=font, stroke_width=max(1, size // 8),
                  stroke_fill=(0, 0, 0))
        y += int(size * 1.25)
    return np.asarray(pil)


# -- outputs --------------------------------------------------------------------------------------

def temp_path(final: Path) -> Path:
    """A hidden sibling of ``final`` with the same suffix (writers pick the format from it)."""
    return final.with_name(f".{final.stem}.partial-{os.getpid()}{final.suffix}")


class VideoWriter:
    """MP4 (H.264) through imageio-ffmpeg, into a temporary file renamed by :meth:`finish`."""

    def __init__(self, path: Path, fps: float):
        import imageio.v2 as imageio

        self.path = Path(path)
        self.tmp = temp_path(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = imageio.get_writer(str(self.tmp), format="FFMPEG", mode="I", fps=float(fps), codec="libx264",
                                          quality=7, pixelformat="yuv420p", macro_block_size=2,
                                          ffmpeg_log_level="error")
        self.frames = 0

    def append(self, frame: np.ndarray) -> None:
        self._writer.append_data(frame)
        self.frames += 1

    def finish(self) -> Path:
        self._writer.close()
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        try:
            self._writer.close()
        except Exception:
            pass
        self.tmp.unlink(missing_ok=True)


def sheet_grid(n: int) -> tuple[int, int]:
    """(rows, cols) of a contact sheet of ``n`` frames: 4 columns up to 16 frames, then near-square."""
    cols = min(n, max(4, math.ceil(math.sqrt(n))))
    return math.ceil(n / cols), cols


def contact_sheet(frames: Sequence[np.ndarray], captions: Sequence[str], title: str = "",
                  downscale: int = 2) -> np.ndarray:
    """A grid of ``frames`` (each shrunk by ``downscale``) with a caption on each tile.

    The sheet is ``rows * (h // downscale)`` by ``cols * (w // downscale)`` pixels;
    empty cells are dark grey.
    """
    rows, cols = sheet_grid(len(frames))
    h, w = frames[0].shape[:2]
    th, tw = h // downscale, w // downscale
    sheet = np.full((rows * th, cols * tw, 3), 40, dtype=np.uint8)
    try:
        from PIL import Image
    except ImportError:
        Image = None
    for i, (frame, caption) in enumerate(zip(frames, captions)):
        if Image is not None:
            tile = np.asarray(Image.fromarray(frame).resize((tw, th), Image.BILINEAR))
        else:
            tile = frame[::downscale, ::downscale][:th, :tw]
        lines = [title, caption] if (title and i == 0) else [caption]
        tile = label(np.ascontiguousarray(tile), lines, size=max(11, th // 14))
        r, c = divmod(i, cols)
        sheet[r * th:(r + 1) * th, c * tw:(c + 1) * tw] = tile
        # one-pixel separators
        sheet[r * th, c * tw:(c + 1) * tw] = 0
        sheet[r * th:(r + 1) * th, c * tw] = 0
    return sheet


def write_png(path: Path, image: np.ndarray) -> Path:
    """Write ``image`` to a temporary sibling, then rename it to ``path``."""
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    try:
        imageio.imwrite(str(tmp), image, format="PNG")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def sample_times(t0: float, t1: float, fps: float) -> np.ndarray:
    """Frame times ``t0, t0 + 1/fps, ...`` up to ``t1`` (inclusive within rounding)."""
    n = int(math.floor((t1 - t0) * fps + 1e-6)) + 1 if t1 > t0 else 1
    return t0 + np.arange(n) / fps


def evenly_spaced(t0: float, t1: float, n: int) -> np.ndarray:
    return np.linspace(t0, t1, n) if n > 1 else np.array([0.5 * (t0 + t1)])


__all__ = ["make_renderer", "label", "VideoWriter", "contact_sheet", "sheet_grid", "write_png",
           "sample_times", "evenly_spaced", "temp_path"]
