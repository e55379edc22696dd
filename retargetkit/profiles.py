"""Human skeleton profiles: which joint of a mocap skeleton plays which role.

A profile is YAML (see ``plugins/retargetkit_humans/profiles/``)::

    name: mocopi
    units: cm
    up: Y            # world up axis of the device's files
    forward: Z       # direction the performer faces at rest
    joints: [root, torso_1, ...]      # every joint the device writes (for detection)
    roles: {pelvis: root, head: head, left_hand: l_hand, ...}
    spine_chain: [torso_1, ..., torso_7]
    end_effectors: {head: head, left_hand: l_hand, right_hand: r_hand}
    tpose: {Hips: [0.7071, 0, 0, 0.7071]}   # optional, see below
    forearm_twist: hand                     # optional: forearm (default) or hand

``tpose`` gives, per joint, its world rotation (quaternion w, x, y, z in the
file's axes) when the performer stands in the T-pose: facing ``forward``,
upright, arms straight out sideways with the palms down, legs straight, feet
flat. Joints not listed rest in that T-pose already (all rotations identity,
as in mocopi files). The skeleton adapter (:mod:`retargetkit.adapter`) maps
rotations between profiles relative to these frames.

``forearm_twist`` says which joint carries the forearm's twist (pronation) in
the device's files: ``forearm`` (optical mocap rigs such as Bandai's: the
hand turns little about the forearm) or ``hand`` (mocopi's solver never
twists the forearm and turns the wrist instead). The adapter moves the twist
to where the target profile keeps it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from .config import Checker, load_yaml
from .errors import ConfigError, ProfileError
from .skeleton import BODY_ROLES, END_EFFECTOR_ROLES, Skeleton

AXES = ("X", "Y", "Z", "-X", "-Y", "-Z")
FOREARM_TWIST = ("forearm", "hand")


@dataclass(frozen=True)
class HumanProfile:
    """Role map of one mocap skeleton layout."""

    name: str
    joints: tuple[str, ...]
    roles: Mapping[str, str]
    end_effectors: Mapping[str, str]
    spine_chain: tuple[str, ...] = ()
    units: str = "cm"
    up: str = "Y"
    forward: str = "Z"
    description: str = ""
    #: joint -> world rotation (w, x, y, z) at the T-pose; joints not listed: identity
    tpose: Mapping[str, tuple[float, float, float, float]] = field(default_factory=dict)
    #: which joint carries the forearm's twist in the files: "forearm" or "hand"
    forearm_twist: str = "forearm"

    def match_score(self, skeleton: Skeleton) -> float:
        """Fraction of this profile's joints present in ``skeleton`` (1.0 = all)."""
        names = set(skeleton.names)
        return sum(j in names for j in self.joints) / max(1, len(self.joints))

    def apply(self, skeleton: Skeleton) -> Skeleton:
        """``skeleton`` with this profile's roles; raises if a role's joint is missing."""
        names = set(skeleton.names)
        needed = list(self.roles.values()) + list(self.end_effectors.values()) + list(self.spine_chain)
        missing = sorted({j for j in needed if j not in names})
        if missing:
            raise ProfileError(f"skeleton does not fit profile {self.name!r}: missing joints {', '.join(missing)}")
        return skeleton.with_roles(self.roles, self.end_effectors, self.spine_chain, self.name)


def load_profile(path: str | os.PathLike) -> HumanProfile:
    """Load and validate a profile YAML file."""
    p = Path(path)
    c = Checker(load_yaml(p), str(p))
    c.mapping()
    c.only(("name", "description", "units", "up", "forward", "joints", "roles", "spine_chain", "end_effectors", "tpose",
            "forearm_twist"))
    joints = c.get("joints", types=list)
    if not all(isinstance(j, str) for j in joints):
        raise c.error("expected a list of joint names", "joints")
    dup = sorted({j for j in joints if joints.count(j) > 1})
    if dup:
        raise c.error(f"duplicate joint names: {', '.join(dup)}", "joints")
    roles = dict(c.get("roles", types=dict))
    for role, joint in roles.items():
        if role not in BODY_ROLES:
            raise c.error(f"unknown role (allowed: {', '.join(BODY_ROLES)})", f"roles.{role}")
        if joint not in joints:
            raise c.error(f"joint {joint!r} is not in 'joints'", f"roles.{role}")
    ee = dict(c.get("end_effectors", {}, types=dict))
    for role, joint in ee.items():
        if role not in END_EFFECTOR_ROLES:
            raise c.error(f"unknown end-effector role (allowed: {', '.join(END_EFFECTOR_ROLES)})", f"end_effectors.{role}")
        if joint not in joints:
            raise c.error(f"joint {joint!r} is not in 'joints'", f"end_effectors.{role}")
    spine = c.get("spine_chain", [], types=list)
    for k, joint in enumerate(spine):
        if joint not in joints:
            raise c.error(f"joint {joint!r} is not in 'joints'", f"spine_chain[{k}]")
    tpose = {}
    for joint, q in dict(c.get("tpose", {}, types=dict)).items():
        if joint not in joints:
            raise c.error(f"joint {joint!r} is not in 'joints'", f"tpose.{joint}")
        ok = isinstance(q, list) and len(q) == 4 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in q)
        norm = math.sqrt(sum(float(x) ** 2 for x in q)) if ok else 0.0
        if not ok or not 0.99 < norm < 1.01:
            raise c.error("expected a unit quaternion [w, x, y, z]", f"tpose.{joint}")
        tpose[joint] = tuple(float(x) / norm for x in q)
    return HumanProfile(
        name=c.get("name", types=str), joints=tuple(joints), roles=roles, end_effectors=ee,
        spine_chain=tuple(spine), units=c.choice("units", ("cm", "m", "mm"), "cm"),
        up=c.choice("up", AXES, "Y"), forward=c.choice("forward", AXES, "Z"),
        description=c.get("description", "", types=str), tpose=tpose,
        forearm_twist=c.choice("forearm_twist", FOREARM_TWIST, "forearm"),
    )


def available_profiles() -> dict[str, HumanProfile]:
    """Every registered human profile by name."""
    from . import registry

    out = {}
    for name, reg in registry.all_registered("human_profile").items():
        target = reg.target
        out[name] = target if isinstance(target, HumanProfile) else load_profile(target)
    return out


def get_profile(name: str) -> HumanProfile:
    from . import registry

    reg = registry.lookup("human_profile", name)
    return reg.target if isinstance(reg.target, HumanProfile) else load_profile(reg.target)


def detect_profile(skeleton: Skeleton, profiles: Mapping[str, HumanProfile] | None = None) -> HumanProfile | None:
    """The profile whose joints all appear in ``skeleton`` (most joints wins), or None."""
    profiles = available_profiles() if profiles is None else profiles
    best = None
    for prof in profiles.values():
        if prof.match_score(skeleton) == 1.0 and (best is None or len(prof.joints) > len(best.joints)):
            best = prof
    return best


def with_profile(skeleton: Skeleton, profile: str | None = None) -> Skeleton:
    """Attach roles from ``profile`` (a name, or auto-detected when None)."""
    if profile is None:
        prof = detect_profile(skeleton)
        if prof is None:
            names = ", ".join(sorted(available_profiles())) or "none installed"
            raise ProfileError(
                f"no human profile matches this skeleton's joints (profiles: {names}); "
                "name one with 'profile:' or install a profile plugin"
            )
    else:
        try:
            prof = get_profile(profile)
        except KeyError as e:
            raise ProfileError(str(e)) from None
    return prof.apply(skeleton)


__all__ = ["HumanProfile", "load_profile", "detect_profile", "available_profiles", "get_profile", "with_profile", "ConfigError"]
