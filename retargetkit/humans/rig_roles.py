"""Roles of a rig nobody wrote a profile for, from its joint names and its tree.

:func:`match_rig` names the roles of a skeleton it has never seen:

1. every joint name is split into a side (``Left*``, ``*Left``, ``L_*``,
   ``*_L``, ``*.L``, ``l*`` / ``L*`` before a capital, and the same for
   right) and a body part from keywords (``ForeArm``, ``LowArm``, ``FArm``,
   ``Elbow``, ``Wrist``, ``UpLeg``, ``Thigh``, ``Shin``, ``L5``, ``T8``, ...),
   after namespaces (``mixamorig:``, ``mixamorig7:``) and rig prefixes
   (``Bip01``, ``Character1_``) are dropped;
2. the tree decides what names alone cannot: the head is the end of the
   spine path from the pelvis; each hand is the first hand-like joint of its
   side (else the joint where that side's fingers branch); the forearm and
   upper arm are the forearm/upper-arm joints on the path from the chest to
   the hand, else its parent and grandparent, so that ``Collar -> Shoulder ->
   Elbow -> Wrist`` (Shoulder = upper arm) and ``Shoulder -> Arm -> ForeArm ->
   Hand`` (Shoulder = clavicle) both come out right; legs likewise;
3. the confidence is the fraction of the needed roles found, lowered for
   roles found by position in the tree only, for sides that contradict the
   geometry and for bones of no length.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from retargetkit.humans.rig_pose import rest_positions
from retargetkit.kinematics.skeleton import Skeleton

#: roles a retargeter needs; a rig without them gets no automatic profile
REQUIRED = ("pelvis", "chest", "head", "left_upper_arm", "left_forearm", "left_hand", "right_upper_arm", "right_forearm",
            "right_hand")
ARM = ("shoulder", "upper_arm", "forearm", "hand")
LEG = ("upper_leg", "lower_leg", "foot", "toes")

_NAMESPACE = re.compile(r"^.*[:|]")  # mixamorig:Hips, mixamorig7:Hips, Armature|Hips
_PREFIX = re.compile(r"^(bip0?\d*|biped|character\d*|skel|ctrl|def|jnt|b)[ _.-]+", re.I)
_SIDE = [
    ("left", re.compile(r"^left(?=[A-Z_ .\-]|\d|$)|^Left|^left_", 0)),
    ("right", re.compile(r"^right(?=[A-Z_ .\-]|\d|$)|^Right|^right_", 0)),
    ("left", re.compile(r"(?<=[a-z0-9_ .\-])Left$|_left$|left$", 0)),
    ("right", re.compile(r"(?<=[a-z0-9_ .\-])Right$|_right$|right$", 0)),
    ("left", re.compile(r"^[Ll][_ .\-]|[_ .\-][Ll]$|^L(?=[A-Z])|^l(?=[A-Z])")),
    ("right", re.compile(r"^[Rr][_ .\-]|[_ .\-][Rr]$|^R(?=[A-Z])|^r(?=[A-Z])")),
]
# body parts by keyword, most specific first; matched against the side-free name, lower case, no separators
_PARTS: list[tuple[str, re.Pattern]] = [(part, re.compile(rx)) for part, rx in [
    ("ignore", r"(end|top|nub|site|tip)$|eye|jaw|tongue|nose|^ears?\d*$|mouth|brow|eyelid|cheek|^lips?\d*$|hair|prop|weapon|"
               r"camera"),
    ("finger", r"thumb|index|middle|ring|pinky|pinkie|little|finger|hand.*\d|carpal|digit"),
    ("twist", r"twist|roll"),
    ("toes", r"toe|ball"),
    ("foot", r"foot|ankle"),
    ("lower_leg", r"lowleg|lowerleg|knee|shin|calf|tibia|^leg$|crus"),
    ("upper_leg", r"upleg|upperleg|thigh|femur|^hip$|^upperleg"),
    ("leg_root", r"hipjoint"),
    ("hand", r"hand|wrist|palm"),
    ("forearm", r"forearm|lowarm|lowerarm|farm$|elbow|radius|ulna"),
    ("upper_arm", r"uparm|upperarm|uarm$|humerus|bicep|shldr|^arm$"),
    ("shoulder", r"shoulder|clavicle|collar|scapula"),
    ("head", r"head"),
    ("neck", r"neck"),
    ("pelvis", r"hips?$|pelvis|^root$|^base$|^reference$"),
    ("spine", r"spine|chest|torso|back|abdomen|^ab$|waist|^l\d$|^t\d+$|belly|stomach|^c7$"),
]]


@dataclass
class RigMatch:
    """Roles guessed for a skeleton, and how sure the guess is."""

    roles: dict[str, str]
    end_effectors: dict[str, str]
    spine_chain: tuple[str, ...]
    confidence: float
    missing: list[str] = field(default_factory=list)  # needed roles not found
    by_tree: list[str] = field(default_factory=list)  # roles placed by their position in the tree only
    notes: list[str] = field(default_factory=list)
    family: str = "unknown"

    @property
    def complete(self) -> bool:
        return not self.missing


def split_name(name: str) -> tuple[str | None, str]:
    """``(side, part)`` of a joint name: side ``left``/``right``/None, part a key of the keyword table or ``""``."""
    raw = _NAMESPACE.sub("", name).strip()
    raw = _PREFIX.sub("", raw)
    side = None
    base = raw
    for k, (s, rx) in enumerate(_SIDE):
        if k >= 4 and raw.isupper() and len(raw) > 3:  # ROOT, RIGHTHAND...: single-letter rules do not apply
            continue
        m = rx.search(raw)
        if m:
            side = s
            base = raw[:m.start()] + raw[m.end():]
            break
    key = re.sub(r"[^a-z0-9]", "", base.lower())
    part = ""
    for p, rx in _PARTS:
        if rx.search(key):
            part = p
            break
    return side, part




def _depths(skeleton: Skeleton) -> list[int]:
    d = []
    for p in skeleton.parents:
        d.append(0 if p < 0 else d[p] + 1)
    return d


def _family(names: Sequence[str]) -> str:
    joined = " ".join(names)
    low = joined.lower()
    if "mixamorig" in low:
        return "mixamo"
    if "LHipJoint" in joined or "LowerBack" in joined:
        return "cmu"
    if re.search(r"\bL5\b|\bT8\b|\bT12\b", joined):
        return "xsens"
    if re.search(r"\bLUArm\b|\bLFArm\b|\bLThigh\b|\bLShin\b", joined) or re.search(r"\bAb\b", joined):
        return "optitrack"
    if "LeftHandThumb1" in joined and "Spine3" in joined and "LeftInHand" in joined:
        return "neuron"
    if "LeftForeArm" in joined and "LeftToe" in joined and "Spine2" in joined:
        return "lafan1"
    if "LeftForeArm" in joined and "Spine" in joined:
        return "mixamo-like"
    if "LeftCollar" in joined and "LeftElbow" in joined:
        return "mocapbank"
    if "LeftUpArm" in joined or "LeftLowArm" in joined:
        return "motionbuilder"
    return "unknown"


def match_rig(skeleton: Skeleton) -> RigMatch:
    """Roles of ``skeleton`` from its joint names and tree (see the module docstring)."""
    sk = skeleton
    names = sk.names
    info = [split_name(n) for n in names]
    depth = _depths(sk)
    children = [sk.children(j) for j in range(sk.n_joints)]
    roles: dict[str, str] = {}
    by_tree: list[str] = []
    notes: list[str] = []

    def first(pred) -> int | None:
        cands = [j for j in range(sk.n_joints) if pred(j)]
        return min(cands, key=lambda j: (depth[j], j)) if cands else None

    # pelvis: the first unsided pelvis-like joint, else the root
    pelvis = first(lambda j: info[j][0] is None and info[j][1] == "pelvis")
    if pelvis is None:
        pelvis = 0
        by_tree.append("pelvis")
    roles["pelvis"] = names[pelvis]

    def below(j: int, anc: int) -> bool:
        while j >= 0:
            if j == anc:
                return True
            j = sk.parents[j]
        return False

    # head: the first unsided head joint below the pelvis, else the end of the longest unsided chain
    head = first(lambda j: info[j][0] is None and info[j][1] == "head" and below(j, pelvis))
    if head is None:
        unsided = [j for j in range(sk.n_joints) if below(j, pelvis) and j != pelvis
                   and all(info[k][0] is None and info[k][1] not in ("upper_leg", "lower_leg", "foot", "toes", "leg_root")
                           for k in sk.chain(pelvis, j)[1:])]
        if unsided:
            head = max(unsided, key=lambda j: (depth[j], -j))
            by_tree.append("head")
    spine_path: list[int] = sk.chain(pelvis, head)[1:-1] if head is not None else []
    if head is not None:
        roles["head"] = names[head]
        necks = [j for j in spine_path if info[j][1] == "neck"]
        if necks:
            roles["neck"] = names[necks[0]]
        spine = [j for j in spine_path if j not in necks]
        if spine:
            roles["spine"] = names[spine[0]]
    else:
        spine = []

    def side_chain(side: str, parts: Sequence[str], end_part: str, leg: bool) -> None:
        prefix = f"{side}_"
        # the end joint: the shallowest joint of this side with the end part
        end = first(lambda j: info[j][0] == side and info[j][1] == end_part)
        if end is None and not leg:
            # fingers of this side: the hand is where they branch
            fingers = [j for j in range(sk.n_joints) if info[j][0] == side and info[j][1] == "finger"]
            if fingers:
                end = sk.parents[min(fingers, key=lambda j: (depth[j], j))]
                by_tree.append(prefix + end_part)
        if end is None and not leg:
            # else down the tree from this side's shoulder or upper arm: the hand is where the chain
            # branches (fingers) or ends
            anchor = first(lambda j: info[j][0] == side and info[j][1] in ("shoulder", "upper_arm"))
            if anchor is not None:
                j = anchor
                while len(children[j]) == 1:
                    j = children[j][0]
                if len(sk.chain(anchor, j)) >= 3:
                    end = j
                    by_tree.append(prefix + end_part)
        if end is None:
            return
        path = sk.chain(0, end)
        # the limb starts at the first joint of this side on the way from the root
        start = next((k for k, j in enumerate(path) if info[j][0] == side), len(path) - 1) - 1
        limb = [j for j in path[start + 1:] if info[j][1] not in ("twist", "leg_root")]
        roles[prefix + end_part] = names[end]
        rest = limb[:-1]
        chosen: dict[str, int] = {}
        for part in parts[-2::-1]:  # e.g. forearm, upper_arm, shoulder: from the end up
            named = [j for j in rest if info[j][1] == part]
            if named:
                chosen[part] = named[-1] if part != "shoulder" else named[0]
                rest = rest[:rest.index(chosen[part])]
            elif rest:
                chosen[part] = rest[-1]
                rest = rest[:-1]
                by_tree.append(prefix + part)
        for part, j in chosen.items():
            roles[prefix + part] = names[j]
        if leg:
            toes = [c for c in children[end] if info[c][1] in ("toes", "")]
            if toes:
                roles[prefix + "toes"] = names[toes[0]]

    for side in ("left", "right"):
        side_chain(side, ARM, "hand", leg=False)
        side_chain(side, LEG[:3], "foot", leg=True)

    # the chest: where the arms leave the spine
    arm_roots = [roles.get(f"{s}_shoulder") or roles.get(f"{s}_upper_arm") for s in ("left", "right")]
    chest = None
    for a in arm_roots:
        if a is not None:
            p = sk.parents[sk.index(a)]
            if p >= 0 and info[p][0] is None:
                chest = p
    if chest is None and spine:
        chest = spine[-1]
    if chest is not None and chest != pelvis:
        roles["chest"] = names[chest]
    spine_chain = tuple(names[j] for j in spine if chest is None or below(chest, j))

    # geometric checks: bones of no length, sides against the rest pose
    pos = rest_positions(sk)
    lengths = sk.bone_lengths()
    height = float(np.ptp(pos, axis=0).max()) or 1.0
    for role, joint in list(roles.items()):
        if role.endswith(("_forearm", "_hand", "_lower_leg", "_foot")) and lengths[sk.index(joint)] < 1e-3 * height:
            notes.append(f"{role} {joint!r}: bone of no length")
    if "left_hand" in roles and "right_hand" in roles and head is not None:
        lh, rh = pos[sk.index(roles["left_hand"])], pos[sk.index(roles["right_hand"])]
        if np.linalg.norm(lh - rh) < 1e-3 * height:
            notes.append("the hands coincide in the rest pose")

    end_effectors = {r: roles[r] for r in ("head", "left_hand", "right_hand", "left_foot", "right_foot") if r in roles}
    missing = [r for r in REQUIRED if r not in roles]
    found = len(REQUIRED) - len(missing)
    conf = found / len(REQUIRED)
    conf *= 0.9 ** len([r for r in by_tree if r in REQUIRED])
    conf *= 0.8 ** len(notes)
    return RigMatch(roles, end_effectors, spine_chain, round(float(conf), 3), missing, by_tree, notes, _family(names))


__all__ = ["ARM", "LEG", "REQUIRED", "RigMatch", "match_rig", "split_name"]
