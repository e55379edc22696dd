"""The gan retargeter's human input: motions of any profile whose roles map onto the model's.

A model is trained on one human skeleton layout (its checkpoint names the
profile, e.g. ``bandai``). A motion of another profile (e.g. the live
``mocopi`` stream) is first re-expressed on the model's own human skeleton by
the skeleton adapter (:mod:`retargetkit.humans.adapter`): roles matched, rotations
mapped relative to each profile's T-pose (so hand and head orientation and
the twist about the bones carry over), the forearm twist moved to the joint
the model's profile keeps it in. The model's skeleton is rebuilt from the
checkpoint (the source joints of its upper body, offsets ``C_parent^-1 o'``)
and its T-pose is the one its profile declares (``tpose:``), else the
checkpoint's rest rotations ``C_j`` (the snapped T-pose it was trained on).

A skeleton of the model's profile goes in as it is. Anything else needs the
roles of the model's skeleton (pelvis, spine, chest, neck, head, shoulders,
arms, hands); a skeleton without them is refused with one line naming what
is missing.
"""

from __future__ import annotations

import logging
from typing import Mapping

import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.humans.adapter import SkeletonAdapter
from retargetkit.errors import CheckpointError
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import Skeleton

log = logging.getLogger("retargetkit.gan")


def model_human_skeleton(meta: Mapping) -> Skeleton:
    """The human skeleton a checkpoint was trained on: its upper body's source joints, with roles."""
    hm = meta["human_skeleton"]
    ub = hm["upper_body"]
    real = [j for j, s in enumerate(ub["source_index"]) if s >= 0]
    if real != list(range(len(real))):
        raise ValueError("upper-body metadata lists a tip before a real joint")
    names = [ub["names"][j] for j in real]
    parents = [int(ub["parents"][j]) for j in real]
    C = rot.normalize(np.asarray(ub["rest_rotations"], dtype=np.float64).reshape(len(real), 4))
    off = np.asarray(ub["offsets"], dtype=np.float64)[real]
    offsets = np.zeros_like(off)
    for j, p in enumerate(parents):
        if p >= 0:
            offsets[j] = rot.rotate(rot.conjugate(C[p]), off[j])  # o_j = C_parent^-1 o'_j
    keep = set(names)
    roles = {r: n for r, n in dict(hm.get("roles", {})).items() if n in keep}
    ee = {r: n for r, n in dict(hm.get("end_effectors", {})).items() if n in keep}
    return Skeleton(tuple(names), tuple(parents), offsets, hm.get("units", "cm"), roles, ee, (), {}, hm.get("profile"))


def model_tpose(meta: Mapping, skeleton: Skeleton) -> dict[str, tuple[float, ...]]:
    """T-pose rotations of the model's skeleton: its profile's ``tpose`` where installed, else ``C_j``."""
    ub = meta["human_skeleton"]["upper_body"]
    names = [n for n, s in zip(ub["names"], ub["source_index"]) if s >= 0]
    out = {n: tuple(q) for n, q in zip(names, ub["rest_rotations"])}
    if skeleton.profile:
        try:
            from retargetkit.humans.profiles import get_profile

            out.update({n: q for n, q in get_profile(skeleton.profile).tpose.items() if n in out})
        except Exception:  # profile not installed: the checkpoint's own T-pose
            pass
    return out


def _same_layout(human: Skeleton, model: Skeleton) -> bool:
    if human.profile and model.profile:
        return human.profile == model.profile
    return all(n in human.names for n in model.names)


class HumanInput:
    """Maps incoming motions onto the model's human skeleton (identity for the model's own profile).

    Attributes:
        skeleton: the skeleton the model's upper body is built from (the input's,
            or the model's own when adapting).
        adapter: the :class:`~retargetkit.humans.adapter.SkeletonAdapter`, or None.
    """

    def __init__(self, human: Skeleton, meta: Mapping, where: str = "checkpoint"):
        self.adapter: SkeletonAdapter | None = None
        self.skeleton = human
        try:
            model = model_human_skeleton(meta)
        except (KeyError, ValueError, TypeError):
            return  # old or partial metadata: the joint-name check downstream decides
        if _same_layout(human, model):
            return
        missing = [r for r in model.roles if not human.has_role(r)]
        if missing:
            raise CheckpointError(
                f"{where}: the model was trained on human profile {model.profile or '(none)'}; this skeleton "
                f"(profile {human.profile or '(none)'}) lacks roles {', '.join(missing)} needed to map it onto the "
                "model's (give the skeleton a profile with those roles, or use a model trained on this layout)"
            )
        self.adapter = SkeletonAdapter(human, model, target_tpose=model_tpose(meta, model))
        self.skeleton = model
        log.info("gan: input profile %s differs from the model's %s: motions are adapted by roles (retargetkit.humans.adapter)",
                 human.profile or "(none)", model.profile or "(none)")

    def __call__(self, motion: Motion) -> Motion:
        return motion if self.adapter is None else self.adapter(motion)
