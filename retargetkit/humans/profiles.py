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
as in mocopi files). The skeleton adapter (:mod:`retargetkit.humans.adapter`) maps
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
from typing import Any, Mapping

from retargetkit.config import Checker, Config, load_yaml
from retargetkit.errors import ConfigError, ProfileError
from retargetkit.kinematics.skeleton import AXES, BODY_ROLES, END_EFFECTOR_ROLES, UNIT_SCALE, Skeleton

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
        _applied[self.name] = self  # so that later stages find a path or drafted profile by the skeleton's name
        return skeleton.with_roles(self.roles, self.end_effectors, self.spine_chain, self.name, self.units,
                                   self.up, self.forward)


#: profiles applied in this process by name (YAML paths and drafted ones are not installed)
_applied: dict[str, HumanProfile] = {}


def profile_of(skeleton: Skeleton) -> HumanProfile | None:
    """The profile that named ``skeleton``'s roles: installed, or applied in this process from a YAML path or
    drafted by the rig matcher; None when it has none or it is unknown."""
    if not skeleton.profile:
        return None
    if skeleton.profile in _applied:
        return _applied[skeleton.profile]
    try:
        return get_profile(skeleton.profile)
    except (KeyError, ProfileError):
        return None


def skeleton_axes(skeleton: Skeleton) -> tuple[str, str]:
    """The world up axis and the performer's facing at rest of ``skeleton``'s files: its own (set by the
    rig detection), else its profile's, else the BVH convention (Y, Z)."""
    if skeleton.up is not None and skeleton.forward is not None:
        return skeleton.up, skeleton.forward
    prof = profile_of(skeleton)
    return (prof.up, prof.forward) if prof is not None else ("Y", "Z")


@dataclass(kw_only=True)
class ProfileYaml(Config):
    """A human-profile YAML file (the module docstring), read by the generic reader."""

    name: str
    description: str = ""
    units: str = field(default="cm", metadata={"choices": tuple(UNIT_SCALE)})
    up: str = field(default="Y", metadata={"choices": AXES})  # world up axis of the device's files
    forward: str = field(default="Z", metadata={"choices": AXES})  # the performer faces it at rest
    joints: list[str]  # every joint the device writes (for detection)
    roles: dict[str, str]  # body role -> joint
    spine_chain: list[str] = field(default_factory=list)
    end_effectors: dict[str, str] = field(default_factory=dict)  # end-effector role -> joint
    #: joint -> world rotation [w, x, y, z] at the T-pose; normalised by :meth:`check`
    tpose: dict[str, Any] = field(default_factory=dict)
    forearm_twist: str = field(default="forearm", metadata={"choices": FOREARM_TWIST})

    def check(self, c: Checker, context: Any = None) -> None:
        joints = self.joints
        dup = sorted({j for j in joints if joints.count(j) > 1})
        if dup:
            raise c.error(f"duplicate joint names: {', '.join(dup)}", c.key_of("joints"))
        for key, allowed, kind in (("roles", BODY_ROLES, "role"), ("end_effectors", END_EFFECTOR_ROLES,
                                                                    "end-effector role")):
            for role, joint in getattr(self, key).items():
                if role not in allowed:
                    raise c.error(f"unknown {kind} (allowed: {', '.join(allowed)})", c.key_of(f"{key}.{role}"))
                if joint not in joints:
                    raise c.error(f"joint {joint!r} is not in 'joints'", c.key_of(f"{key}.{role}"))
        for k, joint in enumerate(self.spine_chain):
            if joint not in joints:
                raise c.error(f"joint {joint!r} is not in 'joints'", c.key_of(f"spine_chain[{k}]"))
        tpose = {}
        for joint, q in self.tpose.items():
            if joint not in joints:
                raise c.error(f"joint {joint!r} is not in 'joints'", c.key_of(f"tpose.{joint}"))
            ok = isinstance(q, list) and len(q) == 4 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in q)
            norm = math.sqrt(sum(float(x) ** 2 for x in q)) if ok else 0.0
            if not ok or not 0.99 < norm < 1.01:
                raise c.error("expected a unit quaternion [w, x, y, z]", c.key_of(f"tpose.{joint}"))
            tpose[joint] = tuple(float(x) / norm for x in q)
        self.tpose = tpose

    def profile(self) -> HumanProfile:
        return HumanProfile(
            name=self.name, joints=tuple(self.joints), roles=dict(self.roles), end_effectors=dict(self.end_effectors),
            spine_chain=tuple(self.spine_chain), units=self.units, up=self.up, forward=self.forward,
            description=self.description, tpose=dict(self.tpose), forearm_twist=self.forearm_twist,
        )


def load_profile(path: str | os.PathLike) -> HumanProfile:
    """Load and validate a profile YAML file (:class:`ProfileYaml`); errors name the file and the key path."""
    p = Path(path)
    return ProfileYaml.parse(Checker(load_yaml(p), str(p))).profile()


def available_profiles() -> dict[str, HumanProfile]:
    """Every registered human profile by name."""
    from retargetkit import registry

    out = {}
    for name, reg in registry.all_registered("human_profile").items():
        target = reg.target
        out[name] = target if isinstance(target, HumanProfile) else load_profile(target)
    return out


def is_profile_path(name: str) -> bool:
    """Whether ``profile:`` names a YAML file rather than an installed profile."""
    return name.endswith((".yaml", ".yml")) or "/" in name or os.sep in name


def get_profile(name: str) -> HumanProfile:
    """An installed profile by name, or a profile YAML file by path."""
    from retargetkit import registry

    if is_profile_path(name):
        if not Path(name).is_file():
            raise ProfileError(f"{name}: no such profile file")
        return load_profile(name)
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


AUTO_PREFIX = "auto:"


def auto_profile(skeleton: Skeleton, positions=None) -> HumanProfile:
    """A profile drafted by the rig matcher (:mod:`retargetkit.humans.rigs`), named ``auto:<rig family>``.

    ``positions`` (``(T, J, 3)``, the motion's) make the up axis that of the
    animation; without them the rest pose decides. Raises
    :class:`ProfileError` naming the roles it could not find.
    """
    from retargetkit.humans.rigs import detect_axes_and_units, match_rig

    m = match_rig(skeleton)
    if m.missing:
        names = ", ".join(sorted(available_profiles())) or "none installed"
        raise ProfileError(
            f"no human profile matches this skeleton's joints (profiles: {names}) and the rig matcher could not "
            f"find {', '.join(m.missing)}; draft a profile with 'retargetkit profile init FILE.bvh' and name it "
            "with 'profile:'")
    a = detect_axes_and_units(skeleton, m.roles, positions)
    return HumanProfile(
        name=AUTO_PREFIX + m.family, joints=tuple(skeleton.names), roles=dict(m.roles),
        end_effectors=dict(m.end_effectors), spine_chain=m.spine_chain, units=a.units, up=a.up, forward=a.forward,
        description=f"matched by names and tree (confidence {m.confidence:.2f}); units and axes detected",
    )


def resolve_profile(skeleton: Skeleton, profile: str | None = None, positions=None) -> HumanProfile:
    """The profile for ``skeleton``: ``profile`` (an installed name or a YAML path) when given, else the
    installed profile whose joints all appear, else one drafted by the rig matcher (also for ``auto`` and the
    ``auto:<family>`` names that such profiles get)."""
    if profile == "auto" or (profile or "").startswith(AUTO_PREFIX):
        profile = None
    if profile is not None:
        try:
            return get_profile(profile)
        except KeyError as e:
            raise ProfileError(str(e)) from None
    prof = detect_profile(skeleton)
    return prof if prof is not None else auto_profile(skeleton, positions)


def with_profile(skeleton: Skeleton, profile: str | None = None) -> Skeleton:
    """Attach roles from ``profile`` (a name or YAML path; detected when None, axes from the rest pose)."""
    return resolve_profile(skeleton, profile).apply(skeleton)


def profile_motion(motion, profile: str | None = None):
    """``motion`` with the roles, units and axes of its profile (see :func:`resolve_profile`); a detected
    rig's up axis comes from the animation itself."""
    if profile == "auto" or (profile or "").startswith(AUTO_PREFIX):
        profile = None
    prof = detect_profile(motion.skeleton) if profile is None else resolve_profile(motion.skeleton, profile)
    if prof is None:
        from retargetkit.humans.rigs import sample_positions

        prof = auto_profile(motion.skeleton, sample_positions(motion))
    return motion.with_skeleton(prof.apply(motion.skeleton))


__all__ = ["HumanProfile", "load_profile", "detect_profile", "available_profiles", "get_profile", "with_profile",
           "profile_motion", "resolve_profile", "auto_profile", "is_profile_path", "profile_of", "ProfileYaml",
           "ConfigError"]
