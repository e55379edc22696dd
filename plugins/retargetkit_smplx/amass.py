"""Read an AMASS clip (``.npz``: ``poses``, ``trans``, ``betas``, ``gender``, the frame rate) without pickles."""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retargetkit.errors import RetargetkitError

#: pose values per frame -> (model type, joints)
POSE_WIDTHS = {156: ("smplh", 52), 165: ("smplx", 55)}
FPS_KEYS = ("mocap_framerate", "mocap_frame_rate")
GENDERS = ("neutral", "male", "female")
EXPECTED = "an AMASS .npz (poses, trans, betas, gender, mocap_framerate or mocap_frame_rate)"


class AmassError(RetargetkitError):
    """An AMASS file that is not what the smplx source reads (one line, naming the file and the array)."""


@dataclass(frozen=True)
class AmassClip:
    """One AMASS sequence: axis-angle ``poses (T, 3J)``, ``trans (T, 3)`` metres, ``betas (B,)``."""

    path: Path
    poses: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    gender: str | None
    fps: float

    @property
    def model_type(self) -> str:
        return POSE_WIDTHS[self.poses.shape[1]][0]

    @property
    def n_joints(self) -> int:
        return POSE_WIDTHS[self.poses.shape[1]][1]


def _numeric(data, path: Path, key: str) -> np.ndarray:
    if key not in data.files:
        raise AmassError(f"{path}: no {key!r} array (arrays: {', '.join(data.files) or 'none'}); expected {EXPECTED}")
    try:
        a = np.asarray(data[key])
    except ValueError:
        raise AmassError(f"{path} (array {key!r}): a pickled object array; expected numbers") from None
    if not np.issubdtype(a.dtype, np.number):
        raise AmassError(f"{path} (array {key!r}): {a.dtype} values; expected numbers")
    return a.astype(np.float64)


def _gender(data, path: Path) -> str | None:
    if "gender" not in data.files:
        return None
    try:
        g = np.asarray(data["gender"])
    except ValueError:
        raise AmassError(f"{path} (array 'gender'): a pickled object; expected a string (neutral, male, female)") from None
    v = g.item() if g.size == 1 else None
    v = v.decode("ascii", "replace") if isinstance(v, bytes) else v
    if not isinstance(v, str) or v.strip().lower() not in GENDERS:
        raise AmassError(f"{path} (array 'gender'): {v!r}; expected one of {', '.join(GENDERS)}")
    return v.strip().lower()


def read_amass(path: str | Path) -> AmassClip:
    """The clip in ``path``; malformed files (a missing key, a wrong pose width, NaN) are one-line errors."""
    p = Path(path)
    if p.suffix.lower() != ".npz":
        raise AmassError(f"{p}: unsupported extension {p.suffix or '(none)'!r}; expected {EXPECTED}")
    if not p.is_file():
        raise AmassError(f"{p}: no such file")
    try:
        data = np.load(p, allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile) as e:
        raise AmassError(f"{p}: not a readable .npz ({str(e).splitlines()[0][:160] if str(e) else type(e).__name__})") from None
    with data:
        poses, trans, betas = (_numeric(data, p, k) for k in ("poses", "trans", "betas"))
        fps_key = next((k for k in FPS_KEYS if k in data.files), None)
        if fps_key is None:
            raise AmassError(f"{p}: no frame rate ({' or '.join(FPS_KEYS)}); expected {EXPECTED}")
        fps_a = _numeric(data, p, fps_key)
        gender = _gender(data, p)
    if poses.ndim != 2 or poses.shape[1] not in POSE_WIDTHS or len(poses) == 0:
        per = poses.shape[1] if poses.ndim == 2 else None
        got = f"{per} values per frame" if per is not None else f"shape {poses.shape}"
        raise AmassError(f"{p} (array 'poses'): {got}; expected (T, 156) (SMPL-H, 52 joints) or (T, 165) "
                         "(SMPL-X, 55 joints) axis-angle values")
    if trans.shape != (len(poses), 3):
        raise AmassError(f"{p} (array 'trans'): shape {trans.shape}; expected ({len(poses)}, 3), one root "
                         "translation per pose")
    if betas.ndim != 1 or len(betas) == 0:
        raise AmassError(f"{p} (array 'betas'): shape {betas.shape}; expected (B,) shape coefficients")
    if fps_a.size != 1 or not np.isfinite(fps_a).all() or not 0 < float(fps_a) <= 10000:
        raise AmassError(f"{p} (array {fps_key!r}): {fps_a.ravel()[:3]}; expected one positive frame rate")
    for key, a in (("poses", poses), ("trans", trans), ("betas", betas)):
        if not np.isfinite(a).all():
            rows = np.flatnonzero(~np.isfinite(a.reshape(len(a), -1)).all(axis=1)) if a.ndim > 1 else []
            at = f" in frames {', '.join(map(str, rows[:5]))}" if len(rows) else ""
            raise AmassError(f"{p} (array {key!r}): NaN or infinite values{at}; expected finite numbers")
    return AmassClip(p, poses, trans, betas, gender, float(fps_a))
