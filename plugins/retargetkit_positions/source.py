"""The ``positions`` source: world joint positions ``(T, J, 3)`` of a known layout (or named joints) as a motion.

The motion (:meth:`retargetkit.kinematics.motion.Motion.from_positions`) puts every joint where the file
says, with identity rotations: what the IK retargeters (mink, placo) track is exact; bone rotations
(hand orientation) are not known, and the gan retargeter, which needs them, refuses it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from retargetkit.config import Checker, PluginConfig, join_key
from retargetkit.context import BuildContext
from retargetkit.errors import ConfigError, ProfileError, RetargetkitError
from retargetkit.humans.layouts import JointLayout
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import AXES, BODY_ROLES, END_EFFECTOR_ROLES, Skeleton, axis_vector
from retargetkit.source import ClipSource

from .layouts import DEFAULT_COLUMNS, LAYOUTS
from .reader import PositionsFileError, read_array, where

UNITS = ("m", "cm", "mm")
DEFAULT_FPS = 30.0
#: ``context.extra`` key a source sets when its motion has no bone rotations (read by retargeters that need them)
POSITIONS_ONLY = "positions_only"


@dataclass
class PositionsSourceConfig(PluginConfig):
    """``source: {type: positions, path: clip.npz, layout: smpl24, key: null, fps: null, up: Z, units: m}``."""

    path: str
    layout: str | None = field(default=None, metadata={"choices": tuple(LAYOUTS)})
    joints: list[str] | None = None            # instead of layout: the joint names in the array's order
    parents: list[int | str] | None = None     # with joints: each joint's parent (a name or an index; -1: the root)
    roles: dict[str, str] = field(default_factory=dict)  # with joints: role -> joint (default: matched by name)
    key: str | None = None                     # the .npz array / .pt dict entry (needed when there are several)
    columns: int | None = field(default=None, metadata={"minimum": 0})  # a 2-D (T, K) array: first joint column
    fps: float | None = field(default=None, metadata={"minimum": 1.0, "maximum": 1000.0})  # None: the file's, else 30
    up: str = field(default="Z", metadata={"choices": AXES})
    forward: str = field(default="auto", metadata={"choices": ("auto",) + AXES})  # auto: from the hips, frame 0
    units: str = field(default="m", metadata={"choices": UNITS})
    start: float = field(default=0.0, metadata={"minimum": 0.0})   # s
    stop: float | None = field(default=None, metadata={"minimum": 0.0})

    def check(self, c: Checker, context=None) -> None:
        if (self.layout is None) == (self.joints is None):
            raise c.error("give either layout (" + ", ".join(LAYOUTS) + ") or joints (with parents)",
                          c.key_of("layout" if self.layout is not None else "joints"))
        if self.joints is None:
            for k in ("parents", "roles"):
                if getattr(self, k):
                    raise c.error(f"{k} goes with joints:, not with layout:", c.key_of(k))
            return
        names = self.joints
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise c.error(f"duplicate joint names: {', '.join(dup)}", c.key_of("joints"))
        if self.parents is None or len(self.parents) != len(names):
            got = "none" if self.parents is None else len(self.parents)
            raise c.error(f"expected one parent per joint ({len(names)}), got {got}", c.key_of("parents"))
        for i, p in enumerate(self.parents):
            ok = (p in names and p != names[i]) if isinstance(p, str) else (-1 <= p < len(names) and p != i)
            if not ok:
                raise c.error(f"unknown parent {p!r} (a joint name, or an index into joints; -1 for the root)",
                              c.key_of(f"parents[{i}]"))
        for role, j in self.roles.items():
            if role not in BODY_ROLES and role not in END_EFFECTOR_ROLES:
                raise c.error(f"unknown role (allowed: {', '.join(BODY_ROLES)})", c.key_of(f"roles.{role}"))
            if j not in names:
                raise c.error(f"unknown joint {j!r} (joints: {', '.join(names)})", c.key_of(f"roles.{role}"))


def custom_layout(joints: list[str], parents: list[int | str], roles: dict[str, str]) -> JointLayout:
    """The layout of named joints; roles as given, else matched by the rig matcher from the names and tree."""
    idx = [p if isinstance(p, int) else joints.index(p) for p in parents]
    roots = [j for j, p in zip(joints, idx) if p < 0]
    if len(roots) != 1:
        raise ValueError(f"one root (parent -1) expected, got {', '.join(roots) or 'none'}")
    return JointLayout("positions", "named joints", tuple(joints), tuple(None if p < 0 else joints[p] for p in idx),
                       dict(roles), {r: roles[r] for r in END_EFFECTOR_ROLES if r in roles})


def joint_array(data: np.ndarray, n_joints: int, columns: int | None, label: str, layout_name: str) -> np.ndarray:
    """``(T, n_joints, 3)`` finite-dtype positions from a ``(T, J, 3)`` or ``(T, K)`` array (``columns``: first column)."""
    if not np.issubdtype(data.dtype, np.number) or np.iscomplexobj(data):
        raise PositionsFileError(f"{label}: a {data.dtype} array; expected real numbers")
    want = f"(T, {n_joints}, 3) joint positions for {layout_name}"
    if data.ndim == 3:
        if data.shape[1:] != (n_joints, 3):
            raise PositionsFileError(f"{label}: shape {data.shape}; expected {want}")
        if columns:
            raise PositionsFileError(f"{label}: columns applies to 2-D (T, K) arrays, this one is {data.shape}")
        out = data
    elif data.ndim == 2:
        width = 3 * n_joints
        first = columns if columns is not None else (0 if data.shape[1] == width else None)
        if first is None or first + width > data.shape[1]:
            raise PositionsFileError(f"{label}: shape {data.shape}; expected {want}, or (T, {width}) rows"
                                     + ("" if first is None else f" (columns {first}:{first + width} do not fit)")
                                     + " (set columns: to the first joint column of wider rows)")
        out = data[:, first:first + width].reshape(len(data), n_joints, 3)
    else:
        raise PositionsFileError(f"{label}: shape {data.shape}; expected {want}")
    if len(out) == 0:
        raise PositionsFileError(f"{label}: no frames; expected {want}")
    return np.asarray(out, dtype=np.float64)


def check_finite(pos: np.ndarray, label: str) -> None:
    """Refuse non-finite values, naming the frames (NaN-only frames: a tracker that lost the person)."""
    bad = ~np.isfinite(pos).all(axis=(1, 2))
    if not bad.any():
        return
    frames = np.flatnonzero(bad)
    empty = ~np.isfinite(pos).any(axis=(1, 2))
    shown = ", ".join(map(str, frames[:5])) + (f" and {len(frames) - 5} more" if len(frames) > 5 else "")
    what = "hold no finite position (NaN only)" if empty[frames].all() else "hold NaN or infinite values"
    raise PositionsFileError(f"{label}: frames {shown} (of {len(pos)}) {what}; expected finite joint positions "
                             "in every frame (cut them off with start/stop, or fill them in)")


def facing(pos0: np.ndarray, left_hip: int, right_hip: int, up: str) -> str:
    """The horizontal axis the performer faces in one frame: left (left hip minus right hip) x up."""
    u = axis_vector(up)
    f = np.cross(pos0[left_hip] - pos0[right_hip], u)
    f -= (f @ u) * u
    k = int(np.argmax(np.abs(f) * (1.0 - np.abs(u))))
    return ("" if f[k] > 0 else "-") + "XYZ"[k]


def positions_motion(layout: JointLayout, positions: np.ndarray, fps: float, units: str = "m", up: str = "Z",
                     forward: str = "auto", profile: str | None = None) -> Motion:
    """A motion of ``layout``'s skeleton from the array's joint positions ``(T, J, 3)`` (its order, ``units``)."""
    pos = layout.gather(positions)
    names = layout.names
    sk = Skeleton(names, layout.parent_indices, np.zeros((len(names), 3)), units=units, roles=dict(layout.roles),
                  end_effectors=dict(layout.end_effectors), spine_chain=layout.spine_chain,
                  profile=profile or layout.name, up=up, forward=None)
    if forward == "auto":
        hips = [sk.role_index(f"{s}_upper_leg") if sk.has_role(f"{s}_upper_leg") else
                sk.role_index(f"{s}_upper_arm") if sk.has_role(f"{s}_upper_arm") else None for s in ("left", "right")]
        forward = facing(pos[0], hips[0], hips[1], up) if None not in hips else None
    if forward is not None and axis_vector(forward) @ axis_vector(up) != 0:
        raise RetargetkitError(f"forward {forward} must differ from up {up}")
    sk = Skeleton(sk.names, sk.parents, sk.offsets, units, sk.roles, sk.end_effectors, sk.spine_chain, {}, sk.profile,
                  up, forward)
    return Motion.from_positions(sk, pos, fps)


class PositionsSource(ClipSource):
    """A positions file read when built (``start``/``stop`` in seconds cut it)."""

    def __init__(self, motion: Motion, path: Path):
        super().__init__(motion)
        self.path = path

    def describe(self) -> str:
        return f"positions {self.path}"


def read_positions(path: str | Path, layout: JointLayout, key: str | None = None, columns: int | None = None,
                   fps: float | None = None, units: str = "m", up: str = "Z", forward: str = "auto") -> Motion:
    """The motion of a positions file (see the module docstring); errors are one line naming the file."""
    p = Path(path)
    data, key, file_fps = read_array(p, key)
    label = where(p, key)
    if columns is None:
        columns = DEFAULT_COLUMNS.get(layout.name)
        if columns is not None and data.ndim == 2 and data.shape[1] == 3 * len(layout.joints):
            columns = 0
    pos = joint_array(data, len(layout.joints), columns, label, f"layout {layout.name}")
    check_finite(pos, label)
    return positions_motion(layout, pos, fps or file_fps or DEFAULT_FPS, units, up, forward)


def build_positions_source(cfg: PositionsSourceConfig, context: BuildContext) -> PositionsSource:
    where_cfg = str(context.config_path) if context.config_path else None
    if cfg.layout is not None:
        layout = LAYOUTS[cfg.layout]
    else:
        try:
            layout = custom_layout(cfg.joints, cfg.parents, cfg.roles)
        except ValueError as e:
            raise ConfigError(str(e), where_cfg, join_key(context.key, "parents")) from None
    path = context.resolve(cfg.path)
    try:
        motion = read_positions(path, layout, cfg.key, cfg.columns, cfg.fps, cfg.units, cfg.up, cfg.forward)
    except PositionsFileError as e:
        raise ConfigError(str(e), where_cfg, join_key(context.key, "path")) from None
    except RetargetkitError as e:
        raise ConfigError(str(e), where_cfg, join_key(context.key, "forward")) from None
    if cfg.joints is not None and not cfg.roles:
        motion = _matched_roles(motion, where_cfg, join_key(context.key, "roles"))
    a = int(round(cfg.start * motion.fps))
    b = None if cfg.stop is None else int(round(cfg.stop * motion.fps))
    cut = motion.slice(a, b)
    if cut.n_frames == 0:
        raise ConfigError(f"start/stop leave no frames of {cfg.path} ({motion.duration:.3f} s long)", where_cfg,
                          join_key(context.key, "start"))
    context.extra[POSITIONS_ONLY] = f"the positions source gives positions only ({path})"
    return PositionsSource(cut, path)


def _matched_roles(motion: Motion, where_cfg: str | None, key: str) -> Motion:
    """Named joints without roles: the roles the rig matcher finds from the names and the tree."""
    from retargetkit.humans.rigs import match_rig

    sk = motion.skeleton
    m = match_rig(sk)
    if m.missing:
        raise ConfigError(f"the rig matcher found no {', '.join(m.missing)} among joints {', '.join(sk.names)}; "
                          "name them with roles: {ROLE: JOINT}", where_cfg, key)
    roled = sk.with_roles(m.roles, m.end_effectors, m.spine_chain, "positions")
    return motion.with_skeleton(roled)


__all__ = ["PositionsSourceConfig", "PositionsSource", "build_positions_source", "read_positions", "positions_motion",
           "POSITIONS_ONLY", "ProfileError"]
