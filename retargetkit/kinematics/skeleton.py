"""Skeleton: joint tree, rest offsets, units and semantic roles."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

#: Semantic body roles a skeleton may declare (joint name per role).
BODY_ROLES = (
    "pelvis",
    "spine",  # lowest spine joint; ``spine_chain`` lists the whole chain
    "chest",
    "neck",
    "head",
    "left_shoulder",
    "left_upper_arm",
    "left_forearm",
    "left_hand",
    "right_shoulder",
    "right_upper_arm",
    "right_forearm",
    "right_hand",
    "left_upper_leg",
    "left_lower_leg",
    "left_foot",
    "left_toes",
    "right_upper_leg",
    "right_lower_leg",
    "right_foot",
    "right_toes",
)

#: End-effector roles (a joint each); feet are optional.
END_EFFECTOR_ROLES = ("head", "left_hand", "right_hand", "left_foot", "right_foot")

#: metres per unit. ``in``: inches; ``cmu``: the CMU ASF length unit (1/0.45 inch), kept by BVH conversions of CMU
UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "cmu": 0.0254 / 0.45}
AXES = ("X", "Y", "Z", "-X", "-Y", "-Z")


def axis_vector(name: str) -> np.ndarray:
    """The unit vector of an axis name (``"Y"``, ``"-Z"``, ``"+x"``)."""
    v = np.zeros(3)
    v["XYZ".index(name.lstrip("-+").upper())] = -1.0 if name.startswith("-") else 1.0
    return v


@dataclass(frozen=True)
class Skeleton:
    """A joint tree in its rest pose.

    Joints are ordered so that every parent comes before its children; the
    root (index 0) has parent ``-1``. ``offsets[j]`` is joint ``j``'s rest
    position in its parent's frame, in ``units``.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    units: str = "cm"
    roles: Mapping[str, str] = field(default_factory=dict)
    end_effectors: Mapping[str, str] = field(default_factory=dict)
    spine_chain: tuple[str, ...] = ()
    #: Optional offsets of End Sites, keyed by the joint they end.
    end_sites: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    profile: str | None = None
    #: World up axis and the performer's facing at rest (None: not known; consumers assume Y and Z).
    up: str | None = None
    forward: str | None = None

    def __post_init__(self) -> None:
        names = tuple(self.names)
        parents = tuple(int(p) for p in self.parents)
        offsets = np.asarray(self.offsets, dtype=np.float64)
        if offsets.size != 3 * len(names):
            raise ValueError(f"offsets must be ({len(names)}, 3) for {len(names)} joints, got {offsets.shape}")
        offsets = offsets.reshape(len(names), 3)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "spine_chain", tuple(self.spine_chain))
        if len(parents) != len(names):
            raise ValueError(f"{len(names)} names but {len(parents)} parents")
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"duplicate joint names: {', '.join(dup)}")
        for j, p in enumerate(parents):
            if j == 0 and p != -1:
                raise ValueError("joint 0 must be the root (parent -1)")
            if j > 0 and not 0 <= p < j:
                raise ValueError(f"joint {names[j]!r}: parent index {p} must come before it")
        if self.units not in UNIT_SCALE:
            raise ValueError(f"units must be one of {sorted(UNIT_SCALE)}, got {self.units!r}")
        for table in (self.roles, self.end_effectors):
            for role, joint in table.items():
                if joint not in names:
                    raise ValueError(f"role {role!r} names unknown joint {joint!r}")
        for joint in self.spine_chain:
            if joint not in names:
                raise ValueError(f"spine_chain names unknown joint {joint!r}")
        for axis in (self.up, self.forward):
            if axis is not None and axis not in AXES:
                raise ValueError(f"axes must be one of {', '.join(AXES)}, got {axis!r}")

    # -- queries -----------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of joint ``name``; raises ``KeyError`` listing the joints."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint {name!r} (joints: {', '.join(self.names)})") from None

    def children(self, j: int) -> list[int]:
        return [c for c, p in enumerate(self.parents) if p == j]

    def role_index(self, role: str) -> int:
        """Joint index of a body or end-effector role."""
        if role in self.end_effectors:
            return self.index(self.end_effectors[role])
        if role in self.roles:
            return self.index(self.roles[role])
        raise KeyError(f"skeleton has no role {role!r}")

    def has_role(self, role: str) -> bool:
        return role in self.roles or role in self.end_effectors

    def chain(self, start: int, end: int) -> list[int]:
        """Joint indices from ``start`` down to descendant ``end`` (inclusive)."""
        path = [end]
        while path[-1] != start:
            p = self.parents[path[-1]]
            if p < 0:
                raise ValueError(f"{self.names[end]!r} is not below {self.names[start]!r}")
            path.append(p)
        return path[::-1]

    def bone_lengths(self) -> np.ndarray:
        """Length of the bone from each joint's parent to it (root: 0)."""
        lengths = np.linalg.norm(self.offsets, axis=-1)
        lengths[0] = 0.0
        return lengths

    def chain_length(self, start: int, end: int) -> float:
        lengths = self.bone_lengths()
        return float(sum(lengths[j] for j in self.chain(start, end)[1:]))

    def bone_chain_height(self) -> float | None:
        """The standing height from bone lengths, which no pose changes (skeleton units): hip to knee
        to ankle (the mean of both legs) plus the pelvis-to-head chain; the ankle's height above the
        sole and the head above its joint are not bones and are left out. None without the roles."""
        legs = []
        for side in ("left", "right"):
            if not all(self.has_role(f"{side}_{r}") for r in ("upper_leg", "foot")):
                return None
            legs.append(self.chain_length(self.role_index(f"{side}_upper_leg"), self.role_index(f"{side}_foot")))
        if not (self.has_role("pelvis") and self.has_role("head")):
            return None
        return float(np.mean(legs)) + self.chain_length(self.role_index("pelvis"), self.role_index("head"))

    @property
    def scale_to_m(self) -> float:
        """Multiply positions by this to get metres."""
        return UNIT_SCALE[self.units]

    # -- derived skeletons -------------------------------------------------
    def with_roles(
        self,
        roles: Mapping[str, str],
        end_effectors: Mapping[str, str],
        spine_chain: Sequence[str] = (),
        profile: str | None = None,
        units: str | None = None,
        up: str | None = None,
        forward: str | None = None,
    ) -> "Skeleton":
        """This skeleton with roles (and, where given, the units and axes of the profile that named them)."""
        return Skeleton(
            self.names, self.parents, self.offsets, units or self.units, dict(roles), dict(end_effectors),
            tuple(spine_chain), self.end_sites, profile, up or self.up, forward or self.forward,
        )

    def with_offsets(self, offsets: np.ndarray, units: str | None = None) -> "Skeleton":
        return Skeleton(
            self.names, self.parents, offsets, units or self.units, self.roles, self.end_effectors,
            self.spine_chain, self.end_sites, self.profile, self.up, self.forward,
        )

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Skeleton)
            and self.names == other.names
            and self.parents == other.parents
            and self.units == other.units
            and np.allclose(self.offsets, other.offsets)
        )

    def __hash__(self) -> int:
        return hash((self.names, self.parents, self.units))
