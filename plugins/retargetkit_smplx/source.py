"""The ``smplx`` source: an AMASS clip (SMPL-H or SMPL-X parameters) as a motion with real joint rotations.

The subject's rest joints (the user's body model and the clip's ``betas``, through the smplx package)
are the skeleton's offsets, ``poses`` its local axis-angle rotations and ``trans`` plus the rest pelvis
its root translation: forward kinematics of the motion gives the smplx package's joints. The world is
turned so that ``up`` (AMASS: Z) becomes Y, where the SMPL rest pose stands upright facing +Z (its
T-pose), the axes the ``smplh`` and ``smplx`` profiles declare.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from retargetkit.config import PluginConfig, join_key
from retargetkit.context import BuildContext
from retargetkit.errors import ConfigError, RetargetkitError
from retargetkit.humans.layouts import SMPLH_52, SMPLX_55, JointLayout
from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import AXES, Skeleton, axis_vector
from retargetkit.source import ClipSource

from .amass import GENDERS, AmassClip, AmassError, read_amass
from .body_model import BodyModel, BodyModelError, model_file

LAYOUTS: dict[str, JointLayout] = {"smplh": SMPLH_52, "smplx": SMPLX_55}


@dataclass
class SMPLXSourceConfig(PluginConfig):
    """``source: {type: smplx, path: clip.npz, model_path: body_models, gender: null, up: Z}``."""

    path: str
    model_path: str = "body_models"   # a folder with smplh/SMPLH_<GENDER>.npz, smplx/SMPLX_<GENDER>.npz (or a file)
    gender: str | None = field(default=None, metadata={"choices": GENDERS})  # None: the clip's (else neutral)
    up: str = field(default="Z", metadata={"choices": AXES})   # the clip's world up axis (AMASS: Z)
    start: float = field(default=0.0, metadata={"minimum": 0.0})   # s
    stop: float | None = field(default=None, metadata={"minimum": 0.0})
    fps: float | None = field(default=None, metadata={"minimum": 1.0, "maximum": 1000.0})  # resample to this rate


def axis_angle_quats(aa: np.ndarray) -> np.ndarray:
    """``(..., 4)`` unit quaternions (w first) of rotation vectors ``(..., 3)``."""
    angle = np.linalg.norm(aa, axis=-1)
    axis = np.where(angle[..., None] > 1e-12, aa / np.maximum(angle, 1e-300)[..., None], [1.0, 0.0, 0.0])
    return rot.from_axis_angle(axis, angle)


def up_to_y(up: str) -> np.ndarray:
    """The quaternion that turns axis ``up`` onto +Y (shortest arc; half a turn about X for -Y)."""
    a, b = axis_vector(up), np.array([0.0, 1.0, 0.0])
    if a @ b < -0.5:
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.concatenate([[1.0 + a @ b], np.cross(a, b)])
    return q / np.linalg.norm(q)


def smplx_motion(clip: AmassClip, model: BodyModel, up: str = "Z") -> Motion:
    """The clip as a motion of its layout's skeleton (metres, Y up, the rest pose facing +Z)."""
    layout = LAYOUTS[clip.model_type]
    if model.parents != layout.parent_indices or len(model.parents) != clip.n_joints:
        raise BodyModelError(f"{model.path}: a {len(model.parents)}-joint tree that is not the "
                             f"{clip.model_type} layout's {clip.n_joints} joints; expected a {clip.model_type} model "
                             f"for {clip.path.name}")
    rest = model.rest_joints(clip.betas)
    parents = np.asarray(layout.parent_indices)
    offsets = rest.copy()
    offsets[1:] = rest[1:] - rest[parents[1:]]
    T = len(clip.poses)
    q = axis_angle_quats(clip.poses.reshape(T, clip.n_joints, 3))
    turn = up_to_y(up)
    q[:, 0] = rot.multiply(np.broadcast_to(turn, (T, 4)), q[:, 0])
    root = rot.rotate(np.broadcast_to(turn, (T, 4)), clip.trans + rest[0])
    sk = Skeleton(layout.names, layout.parent_indices, offsets, units="m", roles=dict(layout.roles),
                  end_effectors=dict(layout.end_effectors), spine_chain=layout.spine_chain, profile=layout.name,
                  up="Y", forward="Z")
    return Motion(sk, rot.normalize(q), root, clip.fps)


class SMPLXSource(ClipSource):
    """An AMASS clip read when built."""

    def __init__(self, motion: Motion, path: Path, model: Path):
        super().__init__(motion)
        self.path, self.model = path, model

    def describe(self) -> str:
        return f"smplx {self.path} ({self.model.name})"


def read_smplx(path: str | Path, model_path: str | Path, gender: str | None = None, up: str = "Z") -> tuple[Motion, Path]:
    """``(motion, the body-model file)`` of an AMASS clip; errors are one line naming the file."""
    clip = read_amass(path)
    g = gender or clip.gender or "neutral"
    file = model_file(Path(model_path), clip.model_type, g)
    return smplx_motion(clip, BodyModel.load(file), up), file


def build_smplx_source(cfg: SMPLXSourceConfig, context: BuildContext) -> SMPLXSource:
    from retargetkit.registry import require_extra

    require_extra("the smplx source", "smplx", ("smplx",))
    where = str(context.config_path) if context.config_path else None
    path = context.resolve(cfg.path)
    try:
        motion, model = read_smplx(path, context.resolve(cfg.model_path), cfg.gender, cfg.up)
    except AmassError as e:
        raise ConfigError(str(e), where, join_key(context.key, "path")) from None
    except BodyModelError as e:
        raise ConfigError(str(e), where, join_key(context.key, "model_path")) from None
    if cfg.fps:
        motion = motion.resample(cfg.fps)
    a = int(round(cfg.start * motion.fps))
    b = None if cfg.stop is None else int(round(cfg.stop * motion.fps))
    cut = motion.slice(a, b)
    if cut.n_frames == 0:
        raise ConfigError(f"start/stop leave no frames of {cfg.path} ({motion.duration:.3f} s long)", where,
                          join_key(context.key, "start"))
    return SMPLXSource(cut, path, model)


__all__ = ["SMPLXSourceConfig", "SMPLXSource", "build_smplx_source", "read_smplx", "smplx_motion", "RetargetkitError"]
