"""Training data: the clip split, human and robot windows, normalisation statistics.

* **Split** (:func:`make_split`): every clip name is hashed (SHA-256 of the file
  name, first 8 hex digits, mod 100): ``[0, 10)`` held-out ``eval``, ``[10, 40)``
  ``robot_source`` (used *only* to make robot motions by IK, never as human
  training data), ``[40, 100)`` ``human_train``. Deterministic, independent of
  the order or number of files, and a clip keeps its side when others are
  added. The split is a JSON file of file names only.
* **Human windows**: upper body on the T-pose skeleton (:mod:`.human`),
  heading removed per frame, quaternions made sign-continuous over the clip;
  each window is then flipped per slot so that its first frame has w >= 0.
* **Robot windows**: joint values -> intermediate-skeleton rotations, each
  quaternion canonicalised to w >= 0 (unique for angles in (-pi, pi)).
* Windows of 64 frames at stride 1 are sampled at random; clips shorter than
  the window are skipped for training (they are still retargeted at inference,
  padded). Time reversal with probability 0.5 (SAN's augmentation).
* **Normalisation**: per channel mean and standard deviation over every frame
  of the training clips of a domain; a std below 1e-5 becomes 1 (constant
  channels, e.g. the robot's off-axis quaternion components).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from retargetkit.kinematics import rotations as rot

SPLIT_NAMES = ("human_train", "robot_source", "eval")
#: the split used when a config names none
DEFAULT_SPLIT = Path(__file__).parent / "splits" / "bandai2.json"


# -- split ---------------------------------------------------------------------------
def split_of(name: str) -> str:
    """The hash side of a clip (:func:`retargetkit.evaluation.splits.hash_side`)."""
    from retargetkit.evaluation.splits import hash_side

    return hash_side(name)


def make_split(names: Iterable[str]) -> dict:
    """The hash split of ``names`` (no content held out; see :func:`retargetkit.evaluation.splits.content_split`)."""
    out = {k: [] for k in SPLIT_NAMES}
    for n in sorted(Path(x).name for x in names):
        out[split_of(n)].append(n)
    return {
        "rule": "sha256(file name)[:8] as hex int mod 100: [0,10) eval, [10,40) robot_source, [40,100) human_train",
        "counts": {k: len(v) for k, v in out.items()},
        **out,
    }


def load_split(path: str | Path) -> dict:
    with open(path) as f:
        return json.load(f)


def validation_subset(names: Sequence[str], n: int) -> list[str]:
    """``n`` names spread evenly over the sorted list (deterministic): :func:`retargetkit.evaluation.runner.spread`,
    so ``retargetkit eval`` with ``clips: n`` picks the trainer's validation clips."""
    from retargetkit.evaluation.runner import spread

    return spread(names, n)


# -- sign handling -------------------------------------------------------------------
def canonical_w(q: np.ndarray) -> np.ndarray:
    """Flip every quaternion to w >= 0."""
    return np.where(q[..., :1] < 0, -q, q)


def window_signs(feat: np.ndarray, n_slots: int) -> np.ndarray:
    """Flip each slot of a window ``(T, slots*4)`` so that its first frame has w >= 0 (edges only)."""
    T = feat.shape[0]
    v = feat.reshape(T, n_slots, 4).copy()
    flip = v[0, :-1, 0] < 0
    v[:, :-1][:, flip] *= -1
    return v.reshape(T, -1)


# -- windows --------------------------------------------------------------------------
@dataclass
class WindowSet:
    """Clips of one domain as one float32 array of frames plus valid window starts."""

    frames: np.ndarray  # (N, C)
    starts: np.ndarray  # (W,) start frame of each valid window
    clip_of: np.ndarray  # (W,) clip index of each window
    names: list[str]
    window: int
    n_slots: int
    sign_per_window: bool  # human: flip per window so frame 0 has w >= 0
    velocity_root: bool = False  # root: velocity: a time-reversed window's root channels change sign

    @classmethod
    def from_clips(cls, clips: Sequence[np.ndarray], names: Sequence[str], window: int, n_slots: int,
                   sign_per_window: bool, velocity_root: bool = False) -> "WindowSet":
        frames, starts, clip_of = [], [], []
        off = 0
        for i, c in enumerate(clips):
            c = np.asarray(c, dtype=np.float32)
            if len(c) >= window:
                s = np.arange(off, off + len(c) - window + 1)
                starts.append(s)
                clip_of.append(np.full(len(s), i))
            frames.append(c)
            off += len(c)
        C = n_slots * 4
        return cls(
            np.concatenate(frames) if frames else np.zeros((0, C), np.float32),
            np.concatenate(starts) if starts else np.zeros(0, int),
            np.concatenate(clip_of) if clip_of else np.zeros(0, int),
            list(names), window, n_slots, sign_per_window, velocity_root,
        )

    def __len__(self) -> int:
        return len(self.starts)

    def stats(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-channel mean and std over every frame (std < 1e-5 -> 1)."""
        x = self.frames.astype(np.float64)
        if self.sign_per_window and len(self.starts):
            # the statistics of what the network sees: windows after the per-window sign rule
            idx = self.starts[:: max(1, len(self.starts) // 4000)]
            x = np.concatenate([window_signs(self.frames[s:s + self.window], self.n_slots) for s in idx])
        mean = x.mean(0)
        std = x.std(0)
        std[std < 1e-5] = 1.0
        return mean.astype(np.float32), std.astype(np.float32)

    def sample(self, rng: np.random.Generator, batch: int, reverse_p: float = 0.5) -> np.ndarray:
        """``(B, C, T)`` raw (un-normalised) windows."""
        idx = self.starts[rng.integers(0, len(self.starts), batch)]
        out = np.empty((batch, self.window, self.frames.shape[1]), np.float32)
        rev = rng.random(batch) < reverse_p
        for b, s in enumerate(idx):
            w = self.frames[s:s + self.window]
            if rev[b]:
                w = w[::-1]
                if self.velocity_root:
                    w = w.copy()
                    w[:, -4:] *= -1.0
            out[b] = window_signs(w, self.n_slots) if self.sign_per_window else w
        return out.transpose(0, 2, 1)


# -- per-clip feature extraction -----------------------------------------------------
def read_human_clip(path: str | Path, profile: str | None):
    """A human BVH clip with its profile's roles."""
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import with_profile

    m = read_bvh(str(path))
    return m.with_skeleton(with_profile(m.skeleton, profile))


def mirror_pairs(skeleton) -> list[int]:
    """Per joint of ``skeleton``, its left/right partner (itself on the midline).

    Partners come from the profile's role symmetry (``left_*`` <-> ``right_*``);
    a tip follows its parent's partner."""
    idx = {n: i for i, n in enumerate(skeleton.names)}
    out = list(range(skeleton.n_joints))
    for role, joint in skeleton.roles.items():
        if role.startswith("left_"):
            other = skeleton.roles.get("right_" + role[5:])
            if other in idx and joint in idx:
                out[idx[joint]], out[idx[other]] = idx[other], idx[joint]
    for j, p in enumerate(skeleton.parents):
        if p >= 0 and out[p] != p and out[j] == j:
            kids = [k for k, q in enumerate(skeleton.parents) if q == out[p] and out[k] == k and k != j]
            if len(kids) == 1:  # the tip below the partner
                out[j], out[kids[0]] = kids[0], j
    return out


def mirror_motion(motion, pairs: Sequence[int], left: np.ndarray):
    """The motion reflected through the body's sagittal plane (normal ``left``), left and right swapped.

    On a skeleton whose rest frames are the world axes (the GAN's T-pose upper body),
    a rotation reflects as ``R' = M R M`` with ``M = I - 2 n n^T``: quaternion
    ``(w, v) -> (w, -M v)``; the root translation as ``M p``."""
    from retargetkit.kinematics.motion import Motion

    n = np.asarray(left, float) / np.linalg.norm(left)
    M = np.eye(3) - 2.0 * np.outer(n, n)
    q = motion.rotations[:, list(pairs)]
    v = -(q[..., 1:] @ M.T)
    q2 = np.concatenate([q[..., :1], v], axis=-1)
    p = motion.root_translation @ M.T
    return Motion(motion.skeleton, q2, p, motion.fps)


def time_scaled(motion, factor: float, fps: float):
    """The motion played ``factor`` times faster, sampled at ``fps``."""
    from dataclasses import replace

    return replace(motion.resample(fps / factor), fps=float(fps))


def human_features(motion, upper, domain, fps: float | None = None, mirror: bool = False,
                   time_scale: float = 1.0) -> np.ndarray:
    """``(T, C)`` features of a human motion (of ``upper``'s source skeleton; sign-continuous over time),
    optionally mirrored left/right and/or played ``time_scale`` times faster."""
    if time_scale != 1.0:
        motion = time_scaled(motion, time_scale, fps or motion.fps)
    elif fps and abs(motion.fps - fps) > 1e-3:
        motion = motion.resample(fps)
    hm = upper.convert(motion)
    if mirror:
        hm = mirror_motion(hm, mirror_pairs(hm.skeleton), np.cross(upper.up, upper.forward))
    q = rot.make_continuous(hm.rotations)
    if domain.root_mode == "velocity":
        return domain.features(q, human_root_channels(motion, upper, mirror))
    root = hm.root_translation - hm.root_translation[:1] * np.array([1.0, 0.0, 1.0])
    return domain.features(q, root)


def human_root_channels(motion, upper, mirror: bool = False) -> np.ndarray:
    """``(T, 4)`` the whole body's root channels of a human motion (:mod:`.root`; mirrored: left and turn
    change sign)."""
    from . import root as root_channels

    path, yaw = upper.root_track(motion)
    ch = root_channels.channels(path * motion.skeleton.scale_to_m, yaw, upper.up, upper.forward, motion.fps)
    if mirror:
        ch[:, 2:] *= -1.0
    return ch


def human_clip_features(path: str | Path, upper, domain, profile: str = "bandai", fps: float | None = None) -> np.ndarray:
    """``(T, C)`` features of one human BVH clip (sign-continuous over time)."""
    return human_features(read_human_clip(path, profile), upper, domain, fps)


def robot_clip_features(q: np.ndarray, joint_names: Sequence[str], robot, domain, root_pos=None, root_quat=None,
                        fps: float = 30.0) -> np.ndarray:
    """``(T, C)`` features of a robot joint trajectory ``(T, n)``; with ``root: velocity`` (the whole body) its
    floating base's pose ``root_pos`` (m) and ``root_quat`` (w, x, y, z) too (None: the base stays at its
    reference pose), at ``fps``."""
    if domain.root_mode != "velocity":
        r = robot.intermediate.rotations_from_q(np.asarray(q), list(joint_names))
        return domain.features(canonical_w(r))
    from retargetkit.trajectory import JointTrajectory

    from . import root as root_channels

    q = np.asarray(q, dtype=np.float64)
    traj = JointTrajectory(tuple(joint_names), np.arange(len(q)) / fps, q, root_pos=root_pos, root_quat=root_quat)
    m = robot.trajectory_motion(traj, fps)
    up, fwd = robot_axes(robot)
    r = m.rotations.copy()
    yaw = root_channels.heading(r[:, 0], up, fwd)
    r[:, 0] = root_channels.without_heading(r[:, 0], yaw, up)
    ch = root_channels.channels(m.root_translation * m.skeleton.scale_to_m, yaw, up, fwd, fps)
    return domain.features(canonical_w(rot.make_continuous(r)), ch)


def robot_axes(robot) -> tuple[np.ndarray, np.ndarray]:
    """(up, forward) of a robot's intermediate skeleton: the robot's z and x (it faces +x) in its axes."""
    M = np.asarray(robot.intermediate.axes_from_robot, dtype=np.float64)
    return M @ np.array([0.0, 0.0, 1.0]), M @ np.array([1.0, 0.0, 0.0])


def save_arrays(path: Path, **arrays) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)


def load_arrays(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
