"""Motion: a skeleton animated by local joint rotations and a root translation."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Iterator

import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.skeleton import Skeleton


@dataclass(frozen=True)
class Motion:
    """``T`` frames of a :class:`Skeleton`.

    Attributes:
        skeleton: the joint tree.
        rotations: local joint rotations, ``(T, J, 4)`` unit quaternions, w first.
        root_translation: the root joint's position, ``(T, 3)``, in skeleton units.
        fps: frames per second.
        joint_translations: optional per-frame local translations ``(T, J, 3)``
            that replace the rest offsets (BVH files with position channels on
            every joint, such as mocopi's). ``None`` means "use the offsets".
        channels: optional BVH channel names per joint, kept so that a file
            is written back with the layout it was read with.
    """

    skeleton: Skeleton
    rotations: np.ndarray
    root_translation: np.ndarray
    fps: float
    joint_translations: np.ndarray | None = None
    channels: tuple[tuple[str, ...], ...] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        r = np.asarray(self.rotations, dtype=np.float64)
        t = np.asarray(self.root_translation, dtype=np.float64)
        J = self.skeleton.n_joints
        if r.ndim != 3 or r.shape[1:] != (J, 4):
            raise ValueError(f"rotations must be (T, {J}, 4), got {r.shape}")
        if t.shape != (r.shape[0], 3):
            raise ValueError(f"root_translation must be ({r.shape[0]}, 3), got {t.shape}")
        if not (self.fps > 0 and np.isfinite(self.fps)):
            raise ValueError(f"fps must be positive and finite, got {self.fps}")
        object.__setattr__(self, "rotations", r)
        object.__setattr__(self, "root_translation", t)
        if self.joint_translations is not None:
            jt = np.asarray(self.joint_translations, dtype=np.float64)
            if jt.shape != (r.shape[0], J, 3):
                raise ValueError(f"joint_translations must be ({r.shape[0]}, {J}, 3), got {jt.shape}")
            object.__setattr__(self, "joint_translations", jt)

    def __eq__(self, other: object) -> bool:
        """Same skeleton, frame rate and (exactly) the same data; ``channels`` is ignored."""
        if not isinstance(other, Motion):
            return NotImplemented
        if (self.joint_translations is None) != (other.joint_translations is None):
            return False
        return (
            self.skeleton == other.skeleton
            and self.fps == other.fps
            and np.array_equal(self.rotations, other.rotations)
            and np.array_equal(self.root_translation, other.root_translation)
            and (self.joint_translations is None or np.array_equal(self.joint_translations, other.joint_translations))
        )

    __hash__ = None  # type: ignore[assignment]  # holds arrays

    @classmethod
    def from_positions(cls, skeleton: Skeleton, positions: np.ndarray, fps: float) -> "Motion":
        """A motion that puts every joint at given world positions ``(T, J, 3)`` (skeleton units):
        identity rotations and per-frame local translations (``joint_translations``), with the
        skeleton's rest offsets taken from the first frame when they are all zero.

        For joint-position data (video pose estimators, holosoma's SMPL-H demo sequences): what
        position targets need is exact; bone rotations (hand orientation) are not known.
        """
        pos = np.asarray(positions, dtype=np.float64)
        J = skeleton.n_joints
        if pos.ndim != 3 or pos.shape[1:] != (J, 3):
            raise ValueError(f"positions must be (T, {J}, 3), got {pos.shape}")
        parents = np.asarray(skeleton.parents)
        local = pos.copy()
        child = parents >= 0
        local[:, child] = pos[:, child] - pos[:, parents[child]]
        if not np.any(skeleton.offsets):
            skeleton = replace(skeleton, offsets=local[0].copy())
        T = len(pos)
        return cls(skeleton, rot.identity((T, J)), pos[:, 0].copy(), fps, joint_translations=local)

    # -- basic properties --------------------------------------------------
    @property
    def n_frames(self) -> int:
        return self.rotations.shape[0]

    def __len__(self) -> int:
        return self.n_frames

    @property
    def duration(self) -> float:
        """Seconds from the first to one frame past the last."""
        return self.n_frames / self.fps

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.fps

    def local_translations(self) -> np.ndarray:
        """``(T, J, 3)`` local translations: offsets (or per-frame ones) and the root."""
        if self.joint_translations is not None:
            lt = self.joint_translations.copy()
        else:
            lt = np.broadcast_to(self.skeleton.offsets, (self.n_frames,) + self.skeleton.offsets.shape).copy()
        lt[:, 0] = self.root_translation
        return lt

    # -- editing -----------------------------------------------------------
    def slice(self, start: int, stop: int | None = None, step: int = 1) -> "Motion":
        """Frames ``start:stop:step`` (fps divided by ``step``; ``step`` must be positive)."""
        if step is None or int(step) != step or step < 1:
            raise ValueError(f"step must be a positive integer, got {step!r}")
        step = int(step)
        s = slice(start, stop, step)
        jt = None if self.joint_translations is None else self.joint_translations[s]
        return replace(
            self,
            rotations=self.rotations[s],
            root_translation=self.root_translation[s],
            fps=self.fps / step,
            joint_translations=jt,
        )

    def __getitem__(self, item: slice) -> "Motion":
        if not isinstance(item, slice):
            raise TypeError("index a Motion with a slice; use .rotations for single frames")
        return self.slice(0 if item.start is None else item.start, item.stop, 1 if item.step is None else item.step)

    def resample(self, fps: float) -> "Motion":
        """The same motion at ``fps``: slerp for rotations, lerp for translations."""
        if not (fps > 0 and np.isfinite(fps)):
            raise ValueError(f"fps must be positive and finite, got {fps}")
        if abs(fps - self.fps) < 1e-9 or self.n_frames < 2:
            return replace(self, fps=float(fps))
        t_src = self.times
        n = max(1, int(np.floor((t_src[-1]) * fps + 1e-6)) + 1)
        t_dst = np.arange(n) / fps
        pos = t_dst * self.fps
        i0 = np.clip(np.floor(pos).astype(int), 0, self.n_frames - 1)
        i1 = np.clip(i0 + 1, 0, self.n_frames - 1)
        a = pos - i0
        rots = rot.make_continuous(self.rotations)
        r = rot.slerp(rots[i0], rots[i1], np.broadcast_to(a[:, None], (n, self.skeleton.n_joints)))
        lerp = lambda x: x[i0] * (1 - a).reshape((-1,) + (1,) * (x.ndim - 1)) + x[i1] * a.reshape(
            (-1,) + (1,) * (x.ndim - 1)
        )
        jt = None if self.joint_translations is None else lerp(self.joint_translations)
        return replace(self, rotations=r, root_translation=lerp(self.root_translation), fps=float(fps), joint_translations=jt)

    def windows(self, length: int, stride: int | None = None, pad: bool = False) -> Iterator["Motion"]:
        """Fixed-length windows of ``length`` frames every ``stride`` frames.

        With ``pad`` a clip shorter than ``length`` yields one window padded
        by repeating its last frame; otherwise it yields nothing.
        """
        stride = length if stride is None else stride
        if length <= 0 or stride <= 0:
            raise ValueError("length and stride must be positive")
        if self.n_frames < length:
            if pad and self.n_frames > 0:
                yield self.pad_to(length)
            return
        for start in range(0, self.n_frames - length + 1, stride):
            yield self.slice(start, start + length)

    def pad_to(self, length: int) -> "Motion":
        """Repeat the last frame until the motion has ``length`` frames."""
        if self.n_frames >= length:
            return self
        if self.n_frames == 0:
            raise ValueError("cannot pad a motion with no frames")
        idx = np.concatenate([np.arange(self.n_frames), np.full(length - self.n_frames, self.n_frames - 1)])
        jt = None if self.joint_translations is None else self.joint_translations[idx]
        return replace(self, rotations=self.rotations[idx], root_translation=self.root_translation[idx], joint_translations=jt)

    def with_skeleton(self, skeleton: Skeleton) -> "Motion":
        """Same data on a skeleton with the same joints (e.g. with roles added)."""
        if skeleton.names != self.skeleton.names:
            raise ValueError("with_skeleton needs the same joints")
        return replace(self, skeleton=skeleton)

    # -- kinematics ----------------------------------------------------------
    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions ``(T, J, 3)`` and rotations ``(T, J, 4)``."""
        from retargetkit.kinematics.fk import forward_kinematics

        return forward_kinematics(self.skeleton.parents, self.local_translations(), self.rotations)

    def positions(self) -> np.ndarray:
        """World joint positions ``(T, J, 3)`` in skeleton units."""
        return self.world()[0]
