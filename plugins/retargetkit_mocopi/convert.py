"""mocopi messages <-> retargetkit skeletons and motions.

Conventions: mocopi is right-handed, Y-up, metres, quaternions ``x y z w``;
retargetkit's mocopi profile is the same axes in centimetres (as in the BVH
files the mocopi app writes) with quaternions ``w x y z``. So a conversion is
a unit change (x100) and a reordering of the quaternion, nothing else.

Bone names come from the fixed 27-bone table (bone id -> name); ids outside
it are named ``bone_<id>``. Bone lengths come only from a skeleton
definition (``skdf``): a frame carries the root translation and the local
rotations, and its non-root translations (which equal the rest offsets in
the protocol) are not used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.errors import ProfileError, RetargetkitError
from retargetkit.kinematics.motion import Motion
from retargetkit.humans.profiles import HumanProfile, get_profile
from retargetkit.kinematics.skeleton import Skeleton

from .protocol import FrameMessage, Header, ProtocolError, SenderInfo, SkeletonDefinition

#: Bone id -> name (the official 27-bone table; the same names as the mocopi BVH files).
BONE_NAMES: tuple[str, ...] = (
    "root", "torso_1", "torso_2", "torso_3", "torso_4", "torso_5", "torso_6", "torso_7",
    "neck_1", "neck_2", "head",
    "l_shoulder", "l_up_arm", "l_low_arm", "l_hand",
    "r_shoulder", "r_up_arm", "r_low_arm", "r_hand",
    "l_up_leg", "l_low_leg", "l_foot", "l_toes",
    "r_up_leg", "r_low_leg", "r_foot", "r_toes",
)
#: Bone id -> parent bone id (-1 for the root).
BONE_PARENTS: tuple[int, ...] = (
    -1, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 7, 11, 12, 13, 7, 15, 16, 17, 0, 19, 20, 21, 0, 23, 24, 25,
)
BONE_IDS: dict[str, int] = {n: i for i, n in enumerate(BONE_NAMES)}
PROFILE = "mocopi"
CM_PER_M = 100.0


class BoneMismatchError(ProtocolError):
    """A frame's bones do not match the current skeleton."""


def bone_name(bone_id: int) -> str:
    return BONE_NAMES[bone_id] if 0 <= bone_id < len(BONE_NAMES) else f"bone_{bone_id}"


def _profile(profile: HumanProfile | str | None) -> HumanProfile:
    if isinstance(profile, HumanProfile):
        return profile
    return get_profile(profile or PROFILE)


@dataclass(frozen=True)
class BoneLayout:
    """A skeleton built from a definition, and where each bone id went."""

    skeleton: Skeleton
    bone_ids: tuple[int, ...]  # joint index -> bone id
    definition: SkeletonDefinition | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "_index", {b: j for j, b in enumerate(self.bone_ids)})

    def index_of(self, bone_id: int) -> int:
        return self._index[bone_id]  # type: ignore[attr-defined]

    def has_bone(self, bone_id: int) -> bool:
        return bone_id in self._index  # type: ignore[attr-defined]


def _tree_order(ids: Sequence[int], parents: Sequence[int]) -> list[int]:
    """Positions of the bones in depth-first order from the root, children
    by ascending id (the 27-bone table keeps its id order)."""
    kids: dict[int, list[int]] = {}
    root = None
    for k, p in enumerate(parents):
        if p < 0:
            root = k
        else:
            kids.setdefault(p, []).append(k)
    if root is None:
        raise ProtocolError("skdf: no root bone")
    order: list[int] = []
    stack = [root]
    while stack:
        k = stack.pop()
        order.append(k)
        stack.extend(sorted(kids.get(ids[k], ()), key=lambda c: ids[c], reverse=True))
    if len(order) != len(ids):
        raise ProtocolError("skdf: some bones are not connected to the root")
    return order


def skeleton_from_definition(definition: SkeletonDefinition, profile: HumanProfile | str | None = None) -> BoneLayout:
    """The retargetkit skeleton (cm, Y-up, mocopi roles) of a definition.

    Raises :class:`ProfileError` when the bones do not fit the profile's
    roles (e.g. a bone the profile needs is missing).
    """
    order = _tree_order(definition.bone_ids, definition.parents)
    ids = tuple(definition.bone_ids[k] for k in order)
    pos_of = {b: j for j, b in enumerate(ids)}
    names = tuple(bone_name(b) for b in ids)
    parents = tuple(-1 if definition.parents[k] < 0 else pos_of[definition.parents[k]] for k in order)
    offsets = definition.positions.astype(np.float64)[order] * CM_PER_M
    sk = Skeleton(names, parents, offsets, units="cm")
    try:
        sk = _profile(profile).apply(sk)
    except ProfileError as e:
        raise ProfileError(f"mocopi skeleton definition with {len(ids)} bones: {e}") from None
    return BoneLayout(sk, ids, definition)


def frame_arrays(frame: FrameMessage, layout: BoneLayout) -> tuple[np.ndarray, np.ndarray]:
    """``(J, 4)`` w-first local rotations and the ``(3,)`` root translation (cm)."""
    if frame.bone_ids == layout.bone_ids:
        tr = frame.transforms
    else:
        pos = {b: k for k, b in enumerate(frame.bone_ids)}
        missing = [b for b in layout.bone_ids if b not in pos]
        if missing:
            raise BoneMismatchError(
                f"frame {frame.fnum} lacks bone(s) {', '.join(map(str, missing[:8]))} of the current skeleton "
                f"({frame.n_bones} bones, skeleton has {len(layout.bone_ids)})"
            )
        tr = frame.transforms[[pos[b] for b in layout.bone_ids]]
    q = tr[:, [3, 0, 1, 2]].astype(np.float64)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    root = tr[0, 4:].astype(np.float64) * CM_PER_M  # joint 0 is the root
    return q, root


def frame_to_motion(frame: FrameMessage, layout: BoneLayout, fps: float = 50.0) -> Motion:
    """A 1-frame :class:`Motion` of ``frame`` on ``layout``'s skeleton."""
    q, root = frame_arrays(frame, layout)
    return Motion(layout.skeleton, q[None], root[None], fps)


# -- from retargetkit motions (the sender) ----------------------------------------------
def check_mocopi_skeleton(skeleton: Skeleton, what: str = "skeleton") -> tuple[int, ...]:
    """Bone id of each joint; raises a one-line :class:`RetargetkitError`
    when the skeleton is not the 27-bone mocopi layout."""
    missing = [n for n in BONE_NAMES if n not in skeleton.names]
    extra = [n for n in skeleton.names if n not in BONE_IDS]
    if missing or extra:
        detail = []
        if missing:
            detail.append(f"missing {', '.join(missing[:6])}{' ...' if len(missing) > 6 else ''}")
        if extra:
            detail.append(f"unknown joints {', '.join(extra[:6])}{' ...' if len(extra) > 6 else ''}")
        raise RetargetkitError(f"{what}: not a mocopi skeleton ({'; '.join(detail)}); "
                               "only mocopi-profile BVH files (27 joints root..r_toes) can be streamed as mocopi")
    ids = tuple(BONE_IDS[n] for n in skeleton.names)
    for j, p in enumerate(skeleton.parents):
        want = BONE_PARENTS[ids[j]]
        got = -1 if p < 0 else ids[p]
        if want != got:
            raise RetargetkitError(
                f"{what}: not a mocopi skeleton (joint {skeleton.names[j]!r} has parent "
                f"{skeleton.names[p] if p >= 0 else None!r}, mocopi's is {bone_name(want) if want >= 0 else None!r})"
            )
    return ids


def definition_from_skeleton(skeleton: Skeleton, header: Header | None = None,
                             sender: SenderInfo | None = None) -> SkeletonDefinition:
    """The ``skdf`` of a mocopi-layout skeleton (identity rest rotations, offsets in m)."""
    ids = check_mocopi_skeleton(skeleton)
    order = np.argsort(ids)
    tr = np.zeros((len(ids), 7), np.float32)
    tr[:, 3] = 1.0
    tr[:, 4:] = skeleton.offsets[order] * skeleton.scale_to_m
    parents = tuple(BONE_PARENTS[ids[j]] for j in order)
    return SkeletonDefinition(tuple(ids[j] for j in order), parents, tr,
                              header or Header(), sender or SenderInfo())


def motion_transforms(motion: Motion) -> tuple[tuple[int, ...], np.ndarray]:
    """Bone ids (ascending) and ``(T, 27, 7)`` float32 ``tran`` values of every frame."""
    ids = check_mocopi_skeleton(motion.skeleton)
    order = np.argsort(ids)
    q = rot.normalize(motion.rotations[:, order])
    lt = motion.local_translations()[:, order] * motion.skeleton.scale_to_m
    tr = np.concatenate([q[..., [1, 2, 3, 0]], lt], axis=-1).astype(np.float32)
    return tuple(ids[j] for j in order), tr


def frame_from_motion(motion: Motion, t: int, fnum: int, uttm: float | None = None,
                      header: Header | None = None, sender: SenderInfo | None = None) -> FrameMessage:
    """The ``fram`` of frame ``t`` of a mocopi-layout motion."""
    ids, tr = motion_transforms(motion.slice(t, t + 1))
    return FrameMessage(fnum, ids, tr[0], 0, uttm, header or Header(), sender or SenderInfo())
