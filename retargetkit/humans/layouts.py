"""Joint layouts: the joint order, tree and roles of a family of joint arrays (SMPL, SMPL-H, SMPL-X).

A :class:`JointLayout` describes what an array ``(T, J, 3)`` (or a body model's ``J`` joints) holds:
the joint names in the array's order, each joint's parent, and the human roles. Layouts may add
*derived* joints that the array does not hold (COCO keypoints have no pelvis: the mean of the
hips), so that every layout has a root and the roles the retargeters read. One definition per
layout, shared by the plugins that read such arrays (``positions``, ``smplx``); each registers the
profiles of its layouts (:meth:`JointLayout.profile`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from retargetkit.humans.profiles import HumanProfile


@dataclass(frozen=True)
class JointLayout:
    """A joint array's layout.

    Attributes:
        name: the layout's (and its profile's) name.
        joints: the array's joints, in the array's order.
        parents: each joint's parent name (None: the root); a derived joint may be a parent.
        roles, end_effectors, spine_chain: as in a human profile (joint names).
        derived: ``(name, parent, sources)`` of joints the array lacks, each the mean of its
            ``sources`` (array joints), listed parents first.
        up, forward: the profile's axes (BVH files of this layout; array sources set their own).
    """

    name: str
    description: str
    joints: tuple[str, ...]
    parents: tuple[str | None, ...]
    roles: Mapping[str, str]
    end_effectors: Mapping[str, str]
    spine_chain: tuple[str, ...] = ()
    derived: tuple[tuple[str, str | None, tuple[str, ...]], ...] = ()
    up: str = "Y"
    forward: str = "Z"
    units: str = "m"
    _order: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.parents) != len(self.joints):
            raise ValueError(f"layout {self.name}: {len(self.joints)} joints but {len(self.parents)} parents")
        names = [d[0] for d in self.derived] + list(self.joints)
        if len(set(names)) != len(names):
            raise ValueError(f"layout {self.name}: duplicate joint names")
        parent = {d[0]: d[1] for d in self.derived} | dict(zip(self.joints, self.parents))
        for j, p in parent.items():
            if p is not None and p not in parent:
                raise ValueError(f"layout {self.name}: joint {j!r} has unknown parent {p!r}")
        for d in self.derived:
            for s in d[2]:
                if s not in self.joints:
                    raise ValueError(f"layout {self.name}: derived joint {d[0]!r} from unknown joint {s!r}")
        roots = [j for j, p in parent.items() if p is None]
        if len(roots) != 1:
            raise ValueError(f"layout {self.name}: one root expected, got {', '.join(roots) or 'none'}")
        # parents first, else the listing order (derived joints, then the array's): a stable topological sort
        order: list[int] = []
        placed: set[str] = set()
        while len(order) < len(names):
            nxt = next((i for i, j in enumerate(names) if j not in placed and (parent[j] is None or parent[j] in placed)),
                       None)
            if nxt is None:
                raise ValueError(f"layout {self.name}: the parents form a cycle")
            order.append(nxt)
            placed.add(names[nxt])
        for table in (self.roles, self.end_effectors):
            for role, j in table.items():
                if j not in parent:
                    raise ValueError(f"layout {self.name}: role {role!r} names unknown joint {j!r}")
        object.__setattr__(self, "_order", tuple(order))

    # -- the skeleton's joints -------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """The skeleton's joints, parents first (derived ones included)."""
        every = [d[0] for d in self.derived] + list(self.joints)
        return tuple(every[i] for i in self._order)

    @property
    def parent_indices(self) -> tuple[int, ...]:
        """Each skeleton joint's parent index in :attr:`names` (-1: the root)."""
        parent = {d[0]: d[1] for d in self.derived} | dict(zip(self.joints, self.parents))
        names = self.names
        return tuple(-1 if parent[n] is None else names.index(parent[n]) for n in names)

    def gather(self, positions: np.ndarray) -> np.ndarray:
        """The skeleton's joint positions ``(T, len(names), 3)`` from the array's ``(T, J, 3)``."""
        pos = np.asarray(positions, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[1:] != (len(self.joints), 3):
            raise ValueError(f"positions must be (T, {len(self.joints)}, 3), got {pos.shape}")
        index = {n: i for i, n in enumerate(self.joints)}
        derived = {d[0]: d[2] for d in self.derived}
        cols = [pos[:, index[n]] if n in index else pos[:, [index[s] for s in derived[n]]].mean(axis=1)
                for n in self.names]
        return np.stack(cols, axis=1)

    def profile(self) -> HumanProfile:
        """The human profile of this layout (its roles; the T-pose is the rest pose)."""
        return HumanProfile(name=self.name, joints=self.names, roles=dict(self.roles),
                            end_effectors=dict(self.end_effectors), spine_chain=self.spine_chain, units=self.units,
                            up=self.up, forward=self.forward, description=self.description)


def layout_from(name: str, description: str, joints: Sequence[str], parents: Sequence[int],
                roles: Mapping[str, str], end_effectors: Mapping[str, str] | None = None,
                spine_chain: Sequence[str] = ()) -> JointLayout:
    """A layout from joint names and parent indices (-1: the root)."""
    par = tuple(None if p < 0 else joints[p] for p in parents)
    ee = dict(end_effectors) if end_effectors is not None else {
        r: roles[r] for r in ("head", "left_hand", "right_hand", "left_foot", "right_foot") if r in roles}
    return JointLayout(name, description, tuple(joints), par, dict(roles), ee, tuple(spine_chain))


# -- the SMPL family -----------------------------------------------------------------------------
#: the 22 body joints every SMPL model shares (names as the smplx package's ``JOINT_NAMES``)
SMPL_BODY = ("pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
             "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
             "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist")
SMPL_BODY_PARENTS = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)
SMPL_ROLES = {
    "pelvis": "pelvis", "spine": "spine1", "chest": "spine3", "neck": "neck", "head": "head",
    "left_shoulder": "left_collar", "left_upper_arm": "left_shoulder", "left_forearm": "left_elbow",
    "left_hand": "left_wrist", "right_shoulder": "right_collar", "right_upper_arm": "right_shoulder",
    "right_forearm": "right_elbow", "right_hand": "right_wrist",
    "left_upper_leg": "left_hip", "left_lower_leg": "left_knee", "left_foot": "left_ankle", "left_toes": "left_foot",
    "right_upper_leg": "right_hip", "right_lower_leg": "right_knee", "right_foot": "right_ankle",
    "right_toes": "right_foot",
}
SMPL_SPINE = ("spine1", "spine2", "spine3")
FINGERS = ("index", "middle", "pinky", "ring", "thumb")


def _hand(side: str, wrist: int, first: int) -> tuple[list[str], list[int]]:
    """A MANO hand's 15 joints (three per finger) below ``wrist``; the first is joint ``first``."""
    names, parents = [], []
    for f in FINGERS:
        for k in (1, 2, 3):
            names.append(f"{side}_{f}{k}")
            parents.append(wrist if k == 1 else first + len(parents) - 1)
    return names, parents


def _smpl_family() -> tuple[JointLayout, JointLayout, JointLayout]:
    body, par = list(SMPL_BODY), list(SMPL_BODY_PARENTS)
    smpl = layout_from("smpl24", "SMPL, 24 joints (pelvis ... left_hand, right_hand), rest pose Y up facing +Z",
                       body + ["left_hand", "right_hand"], par + [20, 21], SMPL_ROLES, spine_chain=SMPL_SPINE)
    lh, lp = _hand("left", 20, 22)
    rh, rp = _hand("right", 21, 37)
    smplh = layout_from("smplh", "SMPL-H (SMPL+H, AMASS), 52 joints: the SMPL body and two MANO hands",
                        body + lh + rh, par + lp + rp, SMPL_ROLES, spine_chain=SMPL_SPINE)
    lh, lp = _hand("left", 20, 25)
    rh, rp = _hand("right", 21, 40)
    smplx = layout_from("smplx", "SMPL-X, 55 joints: the SMPL body, jaw, eyes and two MANO hands",
                        body + ["jaw", "left_eye_smplhf", "right_eye_smplhf"] + lh + rh, par + [15, 15, 15] + lp + rp,
                        SMPL_ROLES, spine_chain=SMPL_SPINE)
    return smpl, smplh, smplx


SMPL_24, SMPLH_52, SMPLX_55 = _smpl_family()

__all__ = ["JointLayout", "layout_from", "SMPL_24", "SMPLH_52", "SMPLX_55", "SMPL_BODY", "SMPL_ROLES"]
