"""VMC poses (Unity: left-handed, Y up, metres) <-> retargetkit skeletons and motions.

Axes. Unity's world is left-handed with X right, Y up and Z forward; an avatar faces +Z and
its left hand, in the T-pose, points to -X. retargetkit's ``vmc`` profile is right-handed,
Y up, the performer facing +Z (as the mocopi profile), so its left hand points to +X. The
conversion mirrors X:

* position ``(x, y, z)`` -> ``(-x, y, z)``;
* rotation ``(qx, qy, qz, qw)`` -> ``(w, x, y, z) = (qw, qx, -qy, -qz)`` (the same rotation seen
  in the mirror: the axis mirrored and negated, the angle kept).

The mirror is its own inverse and turns products into products, so it applies to local and
world poses alike.

Rest pose. A bone's rotation is taken relative to the T-pose, where every local rotation is
identity (VRM-normalised avatars, which VMC senders drive, rest so). The skeleton's offsets
are the bones' local positions of the first complete frame; each frame's local positions
are used too (``Motion.joint_translations``), so a sender whose offsets change is followed.
A body bone a sender never sends (an avatar without ``UpperChest``, ``Neck``, shoulders or
toes) stays in the skeleton with no length and no rotation: its children hang from its parent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retargetkit.errors import RetargetkitError
from retargetkit.humans.profiles import HumanProfile, get_profile, profile_of, with_profile
from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import Skeleton, axis_vector

from .protocol import BODY_BONES, BODY_PARENTS, REQUIRED_BONES, Pose

PROFILE = "vmc"
_MIRROR = np.array([-1.0, 1.0, 1.0])


def unity_to_rh_position(p: np.ndarray) -> np.ndarray:
    """Unity ``(x, y, z)`` -> retargetkit ``(-x, y, z)`` (``(..., 3)``)."""
    return np.asarray(p, np.float64) * _MIRROR


def unity_to_rh_rotation(q_xyzw: np.ndarray) -> np.ndarray:
    """Unity ``(x, y, z, w)`` -> retargetkit w-first ``(w, x, -y, -z)`` (``(..., 4)``)."""
    q = np.asarray(q_xyzw, np.float64)
    return np.stack([q[..., 3], q[..., 0], -q[..., 1], -q[..., 2]], axis=-1)


def rh_to_unity_position(p: np.ndarray) -> np.ndarray:
    return np.asarray(p, np.float64) * _MIRROR


def rh_to_unity_rotation(q_wxyz: np.ndarray) -> np.ndarray:
    """retargetkit ``(w, x, y, z)`` -> Unity ``(x, -y, -z, w)``."""
    q = np.asarray(q_wxyz, np.float64)
    return np.stack([q[..., 1], -q[..., 2], -q[..., 3], q[..., 0]], axis=-1)


def _profile(profile: HumanProfile | str | None) -> HumanProfile:
    return profile if isinstance(profile, HumanProfile) else get_profile(profile or PROFILE)


# -- receiving ------------------------------------------------------------------------
@dataclass
class HeldPose:
    """The latest pose of every bone and of the root (right-handed, w-first), held between frames."""

    positions: np.ndarray  # (B, 3), B = len(BODY_BONES)
    rotations: np.ndarray  # (B, 4)
    seen: np.ndarray  # (B,) bool
    root_position: np.ndarray
    root_rotation: np.ndarray

    @classmethod
    def empty(cls) -> "HeldPose":
        B = len(BODY_BONES)
        return cls(np.zeros((B, 3)), rot.identity((B,)), np.zeros(B, bool), np.zeros(3), rot.identity(()))

    def update(self, bones: dict[str, Pose], root: Pose | None) -> int:
        """Take a frame's bones and root; returns how many seen bones it did not update (held)."""
        idx = [j for j, name in enumerate(BODY_BONES) if name in bones]
        updated = np.zeros(len(BODY_BONES), bool)
        if idx:
            poses = [bones[BODY_BONES[j]] for j in idx]
            self.positions[idx] = unity_to_rh_position(np.array([p.position for p in poses]))
            self.rotations[idx] = unity_to_rh_rotation(np.array([p.rotation for p in poses]))
            updated[idx] = True
        self.seen |= updated
        if root is not None:
            self.root_position = unity_to_rh_position(root.position)
            self.root_rotation = unity_to_rh_rotation(root.rotation)
        return int((self.seen & ~updated).sum())

    def complete(self) -> bool:
        return all(self.seen[BODY_BONES.index(b)] for b in REQUIRED_BONES)

    def missing(self) -> list[str]:
        return [b for b in REQUIRED_BONES if not self.seen[BODY_BONES.index(b)]]


def skeleton_from_pose(held: HeldPose, profile: HumanProfile | str | None = None) -> Skeleton:
    """The ``vmc`` skeleton (m, Y up, right-handed) with the held bones' local positions as offsets."""
    offsets = np.where(held.seen[:, None], held.positions, 0.0)
    offsets[0] = held.positions[0]
    sk = Skeleton(BODY_BONES, BODY_PARENTS, offsets, units="m")
    return _profile(profile).apply(sk)


def pose_to_motion(held: HeldPose, skeleton: Skeleton, fps: float) -> Motion:
    """A 1-frame motion of the held pose: the root (Hips) carries the avatar's root pose."""
    q = np.where(held.seen[:, None], held.rotations, rot.identity((len(BODY_BONES),)))
    lt = np.where(held.seen[:, None], held.positions, skeleton.offsets)
    q = q.copy()
    q[0] = rot.multiply(held.root_rotation, held.rotations[0])
    root = held.root_position + rot.rotate(held.root_rotation, held.positions[0])
    lt = lt.copy()
    lt[0] = root
    return Motion(skeleton, q[None], root[None], fps, joint_translations=lt[None])


# -- sending (from a BVH) ---------------------------------------------------------------
#: Unity bone -> the retargetkit role it is read from (Chest: the middle of the spine chain).
BONE_ROLES: dict[str, str] = {
    "Hips": "pelvis", "Spine": "spine", "UpperChest": "chest", "Neck": "neck", "Head": "head",
    "LeftShoulder": "left_shoulder", "LeftUpperArm": "left_upper_arm", "LeftLowerArm": "left_forearm",
    "LeftHand": "left_hand", "RightShoulder": "right_shoulder", "RightUpperArm": "right_upper_arm",
    "RightLowerArm": "right_forearm", "RightHand": "right_hand",
    "LeftUpperLeg": "left_upper_leg", "LeftLowerLeg": "left_lower_leg", "LeftFoot": "left_foot",
    "LeftToes": "left_toes", "RightUpperLeg": "right_upper_leg", "RightLowerLeg": "right_lower_leg",
    "RightFoot": "right_foot", "RightToes": "right_toes",
}


def bone_joints(skeleton: Skeleton, what: str = "motion") -> dict[str, int]:
    """Unity bone -> joint index of a skeleton with roles; one-line error without the required ones."""
    out: dict[str, int] = {}
    for bone, role in BONE_ROLES.items():
        if skeleton.has_role(role):
            out[bone] = skeleton.role_index(role)
    if "Spine" not in out and skeleton.spine_chain:
        out["Spine"] = skeleton.index(skeleton.spine_chain[0])
    chain = [skeleton.index(n) for n in skeleton.spine_chain]
    if "Spine" in out and "UpperChest" in out and out["Spine"] in chain and out["UpperChest"] in chain:
        a, b = chain.index(out["Spine"]), chain.index(out["UpperChest"])
        if b - a >= 2:
            out["Chest"] = chain[(a + b) // 2]
    missing = [b for b in REQUIRED_BONES if b not in out]
    if missing:
        raise RetargetkitError(f"{what}: cannot be sent as VMC: no joint with the role(s) of "
                               f"{', '.join(f'{b} ({BONE_ROLES.get(b, b)})' for b in missing)}")
    if len(set(out.values())) != len(out):
        raise RetargetkitError(f"{what}: cannot be sent as VMC: two Unity bones read the same joint")
    return out


def _to_yup(skeleton: Skeleton) -> np.ndarray:
    """The rotation matrix from the skeleton's axes to Y up, Z forward (right-handed)."""
    up = axis_vector(skeleton.up or "Y")
    fwd = axis_vector(skeleton.forward or "Z")
    if abs(float(up @ fwd)) > 0.5:
        raise RetargetkitError(f"skeleton's up {skeleton.up} and forward {skeleton.forward} are not perpendicular")
    return np.stack([np.cross(up, fwd), up, fwd])


@dataclass(frozen=True)
class VMCTracks:
    """A motion as VMC sends it: bone names, per-frame local positions and rotations (Unity axes)."""

    bones: tuple[str, ...]
    positions: np.ndarray  # (T, B, 3) m, Unity
    rotations: np.ndarray  # (T, B, 4) x y z w, Unity
    fps: float

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])


def motion_to_tracks(motion: Motion, what: str = "motion") -> VMCTracks:
    """The VMC bones of a motion (roles attached or detected): exact world positions of the mapped
    joints, rotations relative to the profile's T-pose; each bone's parent is its nearest sent ancestor."""
    sk = motion.skeleton
    if not sk.roles:
        try:
            sk = with_profile(sk)
        except Exception as e:
            raise RetargetkitError(f"{what}: no profile fits it ({e})") from None
        motion = motion.with_skeleton(sk)
    joints = bone_joints(sk, what)
    pos, wrot = motion.world()
    A = _to_yup(sk)
    qa = rot.from_matrix(A)
    prof = profile_of(sk)
    tpose = prof.tpose if prof is not None else {}
    bones = tuple(b for b in BODY_BONES if b in joints)
    idx = [joints[b] for b in bones]
    P = pos[:, idx] * sk.scale_to_m @ A.T  # (T, B, 3)
    D = wrot[:, idx]
    tq = np.array([tpose.get(sk.names[j], (1.0, 0.0, 0.0, 0.0)) for j in idx], np.float64)
    D = rot.multiply(D, rot.conjugate(tq)[None])  # relative to the T-pose
    D = rot.multiply(rot.multiply(qa, D), rot.conjugate(qa))  # in Y up, Z forward
    parent = []
    for b in bones:
        p = BODY_PARENTS[BODY_BONES.index(b)]
        while p >= 0 and BODY_BONES[p] not in joints:
            p = BODY_PARENTS[p]
        parent.append(-1 if p < 0 else bones.index(BODY_BONES[p]))
    local_q = D.copy()
    local_p = P.copy()
    for k, p in enumerate(parent):
        if p >= 0:
            inv = rot.conjugate(D[:, p])
            local_q[:, k] = rot.multiply(inv, D[:, k])
            local_p[:, k] = rot.rotate(inv, P[:, k] - P[:, p])
    local_q = rot.normalize(local_q)
    return VMCTracks(bones, rh_to_unity_position(local_p), rh_to_unity_rotation(local_q), float(motion.fps))


__all__ = ["PROFILE", "HeldPose", "skeleton_from_pose", "pose_to_motion", "motion_to_tracks", "VMCTracks",
           "unity_to_rh_position", "unity_to_rh_rotation", "rh_to_unity_position", "rh_to_unity_rotation",
           "bone_joints", "BONE_ROLES"]
