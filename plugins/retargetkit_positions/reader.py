"""Read a joint-position array from ``.npy``, ``.npz`` or ``.pt`` without loading a pickle."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from retargetkit.errors import RetargetkitError

EXTENSIONS = (".npy", ".npz", ".pt")
#: scalar keys of an ``.npz`` that hold its frame rate
FPS_KEYS = ("fps", "mocap_framerate", "mocap_frame_rate", "framerate", "frame_rate")


class PositionsFileError(RetargetkitError):
    """A positions file that cannot be read as expected (one line, naming the file and the array)."""


def where(path: Path, key: str | None) -> str:
    return f"{path} (array {key!r})" if key else str(path)


def read_array(path: Path, key: str | None = None) -> tuple[np.ndarray, str | None, float | None]:
    """``(array, the key it came from, the file's frame rate or None)``; ``key`` picks an ``.npz`` array or a
    ``.pt`` dict entry (needed when there are several)."""
    ext = path.suffix.lower()
    if ext not in EXTENSIONS:
        raise PositionsFileError(f"{path}: unsupported extension {path.suffix or '(none)'!r}; expected "
                                 f"{', '.join(EXTENSIONS)}")
    if not path.is_file():
        raise PositionsFileError(f"{path}: no such file")
    if ext == ".npy":
        if key:
            raise PositionsFileError(f"{path}: a .npy file holds one array; key {key!r} applies to .npz and .pt only")
        try:
            return np.load(path, allow_pickle=False), None, None
        except ValueError as e:
            raise PositionsFileError(f"{path}: not a numeric .npy array ({_short(e)})") from None
    if ext == ".npz":
        return _read_npz(path, key)
    return _read_pt(path, key)


def _read_npz(path: Path, key: str | None) -> tuple[np.ndarray, str | None, float | None]:
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile) as e:
        raise PositionsFileError(f"{path}: not a readable .npz ({_short(e)})") from None
    with data:
        keys = list(data.files)
        fps = None
        for k in FPS_KEYS:
            if k in keys:
                try:
                    v = np.asarray(data[k], dtype=np.float64)
                    fps = float(v) if v.size == 1 and np.isfinite(v).all() and float(v) > 0 else None
                except (ValueError, TypeError):
                    fps = None
                break
        arrays = [k for k in keys if k not in FPS_KEYS]
        if key is None:
            if len(arrays) != 1:
                raise PositionsFileError(f"{path}: holds arrays {', '.join(keys) or '(none)'}; name the joint "
                                         "positions with key:")
            key = arrays[0]
        if key not in keys:
            raise PositionsFileError(f"{path}: no array {key!r} (arrays: {', '.join(keys) or 'none'})")
        try:
            return np.asarray(data[key]), key, fps
        except ValueError as e:
            raise PositionsFileError(f"{where(path, key)}: not a numeric array ({_short(e)})") from None


def _read_pt(path: Path, key: str | None) -> tuple[np.ndarray, str | None, float | None]:
    import pickle

    import torch

    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, OSError) as e:
        raise PositionsFileError(f"{path}: not a tensor file torch.load reads with weights_only=True "
                                 f"({_short(e)})") from None
    if isinstance(obj, dict):
        tensors = {str(k): v for k, v in obj.items() if isinstance(v, (torch.Tensor, np.ndarray))}
        if key is None:
            if len(tensors) != 1:
                raise PositionsFileError(f"{path}: a dict of {', '.join(map(str, obj)) or 'nothing'}; name the joint "
                                         "positions with key:")
            key = next(iter(tensors))
        if key not in tensors:
            raise PositionsFileError(f"{path}: no tensor {key!r} (tensors: {', '.join(tensors) or 'none'})")
        obj = tensors[key]
    elif key:
        raise PositionsFileError(f"{path}: holds one tensor, not a dict; key {key!r} does not apply")
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu().to(torch.float64).numpy(), key, None
    if isinstance(obj, np.ndarray):
        return obj, key, None
    raise PositionsFileError(f"{path}: holds a {type(obj).__name__}; expected a tensor or a dict of tensors")


def _short(e: BaseException) -> str:
    return str(e).strip().splitlines()[0][:200] if str(e).strip() else type(e).__name__
