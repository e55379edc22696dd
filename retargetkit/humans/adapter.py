"""Human-skeleton adapter: re-express a motion on another profile's skeleton.

Joints are matched by their semantic roles (see the human profiles), and
rotations are mapped *relative to each skeleton's T-pose*: every profile
knows the world rotation ``T_j`` of each joint when the performer stands in
the T-pose (``tpose:`` in the profile YAML; joints not listed rest in it, as
in mocopi files). The rotation of a source joint away from its T-pose is
what the target joint does, so for every role joint of the target

    R_target = R_source * A_j,   A_j = T_source^-1 * M_j * T_target   (constant)

which carries twist about bones and the orientation of hands and head (the
mocopi wrist and head sensors). ``M_j`` is the identity, except for a joint
that is one link of a chain in both skeletons (a single role child, the same
role): there ``M_j`` is the shortest arc between the two skeletons' T-pose
bone directions, and each frame the result is turned by the shortest arc
that puts the bone exactly along the source bone (so a bent chain of
unmapped source joints, e.g. mocopi's torso_2..6, still gives the right
direction; for a rigid source chain that arc is the identity). Branching
joints (pelvis, chest) take the source orientation as it is: their bones to
the branches sit differently in different skeletons (mocopi's shoulders
start below its chest joint, Bandai's above), and fitting those directions
would tilt the torso.

Where the forearm's twist (pronation) lives is a convention of the device's
solver (profile key ``forearm_twist``): optical rigs such as Bandai's turn
the forearm, mocopi keeps the forearm untwisted and turns the hand. The hand's
world orientation and every position do not depend on it, the local
rotations do, so the twist about the forearm (relative to the T-pose) is
moved to the joint the target keeps it in.

Files with other world axes (a Z-up source for a Y-up target:
:func:`retargetkit.humans.profiles.skeleton_axes`) are first turned into the
target's: the source's world rotations, positions and T-pose are taken as
``W R``, ``W p`` and ``W T`` with ``W`` the change of axes (a rig without this
step was adapted lying on its back).

Joints without a role (or whose role the source lacks) keep their rest
rotation relative to their parent, so a chain of unmapped joints bends as a
whole. Bone lengths stay the target's; the pelvis translation is scaled by
the ratio of the two skeletons' leg (or spine) lengths. Mapping back with
the inverse alignment gives the source rotations again (exactly for rigid
chains), and every mapped chain bone points where the source bone points.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.errors import ProfileError
from retargetkit.kinematics.fk import forward_kinematics
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import Skeleton


def _role_of(sk: Skeleton) -> dict[int, str]:
    out: dict[int, str] = {}
    for role, joint in sk.roles.items():
        out.setdefault(sk.index(joint), role)
    return out


def _role_children(sk: Skeleton, roles: dict[int, str]) -> dict[int, list[int]]:
    """For each joint, the nearest descendants that have a role."""
    out: dict[int, list[int]] = {j: [] for j in range(sk.n_joints)}
    for j in range(sk.n_joints):
        if j not in roles:
            continue
        p = sk.parents[j]
        while p >= 0 and p not in roles:
            p = sk.parents[p]
        if p >= 0:
            out[p].append(j)
    return out


def mapped_bones(source: Skeleton, target: Skeleton) -> list[tuple[str, str]]:
    """Role pairs (parent role, child role) that are bones in both skeletons' role trees."""
    def pairs(sk: Skeleton) -> set[tuple[str, str]]:
        roles = _role_of(sk)
        kids = _role_children(sk, roles)
        return {(roles[j], roles[c]) for j, cs in kids.items() for c in cs if j in roles}

    return sorted(pairs(source) & pairs(target))


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (faster than ``np.cross`` for small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices about unit ``axis`` (..., 3) by ``angle`` (...) (Rodrigues)."""
    c, s = np.cos(angle)[..., None, None], np.sin(angle)[..., None, None]
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    K = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(axis.shape[:-1] + (3, 3))
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def _swing(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Rotation matrices taking direction ``a`` onto ``d`` by the shortest arc."""
    a, d = _normalize(a), _normalize(d)
    a = np.broadcast_to(a, d.shape)
    axis = _cross(a, d)
    s = np.linalg.norm(axis, axis=-1)
    c = np.sum(a * d, axis=-1)
    angle = np.arctan2(s, c)
    fallback = _cross(a, np.broadcast_to(np.array([1.0, 0.0, 0.0]), a.shape))
    fallback = np.where(np.linalg.norm(fallback, axis=-1, keepdims=True) < 1e-6,
                        _cross(a, np.broadcast_to(np.array([0.0, 1.0, 0.0]), a.shape)), fallback)
    axis = np.where(s[..., None] > 1e-9, axis, fallback)
    return _axis_angle_matrix(_normalize(axis), angle)


def _chain_vector(sk: Skeleton, start: int, end: int) -> np.ndarray:
    """Rest vector from ``start`` to descendant ``end`` in ``start``'s frame (rest rotations identity)."""
    return sk.offsets[sk.chain(start, end)[1:]].sum(axis=0)


def _limb_length(a: Skeleton, b: Skeleton) -> tuple[float, float]:
    """Lengths (m) of the first limb both skeletons have: a leg, else pelvis to head."""
    for r0, r1 in (("left_upper_leg", "left_foot"), ("right_upper_leg", "right_foot"), ("pelvis", "head")):
        if all(sk.has_role(r0) and sk.has_role(r1) for sk in (a, b)):
            return tuple(sk.chain_length(sk.role_index(r0), sk.role_index(r1)) * sk.scale_to_m for sk in (a, b))
    raise ProfileError("skeletons need leg roles or pelvis and head roles to be adapted")


def _profile(skeleton: Skeleton):
    """The profile that named the skeleton's roles (installed, from a YAML path or drafted), or None."""
    from retargetkit.humans.profiles import profile_of

    return profile_of(skeleton)


def forearm_twist_joint(skeleton: Skeleton) -> str:
    """Which joint carries the forearm twist in ``skeleton``'s files (its profile's ``forearm_twist``)."""
    prof = _profile(skeleton)
    return prof.forearm_twist if prof is not None else "forearm"


def _axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(T, 3, 3)`` about the unit ``axis`` by ``angle`` (T,)."""
    return _axis_angle_matrix(np.broadcast_to(axis, angle.shape + (3,)), angle)


def tpose_rotations(skeleton: Skeleton, tpose: np.ndarray | Mapping[str, object] | None = None) -> np.ndarray:
    """``(J, 4)`` world rotation of every joint of ``skeleton`` at the T-pose.

    ``tpose``: a ``(J, 4)`` array, or joint name -> quaternion (joints not
    named: identity), or None for the ``tpose`` of the skeleton's profile
    (identity for every joint when the profile declares none or is unknown).
    """
    if isinstance(tpose, np.ndarray) or (tpose is not None and not isinstance(tpose, Mapping)):
        q = np.asarray(tpose, dtype=np.float64)
        if q.shape != (skeleton.n_joints, 4):
            raise ProfileError(f"T-pose rotations must be ({skeleton.n_joints}, 4), got {q.shape}")
        return rot.normalize(q)
    if tpose is None:
        prof = _profile(skeleton)
        tpose = prof.tpose if prof is not None else {}
    out = rot.identity((skeleton.n_joints,))
    for name, q in tpose.items():
        if name in skeleton.names:
            out[skeleton.index(name)] = rot.normalize(np.asarray(q, dtype=np.float64))
    return out


def _axes_change(source: Skeleton, target: Skeleton) -> np.ndarray:
    """``(3, 3)`` taking coordinates of ``source``'s files to ``target``'s (both through (forward, left, up))."""
    from retargetkit.humans.profiles import skeleton_axes
    from retargetkit.kinematics.skeleton import axis_vector

    def basis(sk: Skeleton) -> np.ndarray:
        up, fwd = (axis_vector(a) for a in skeleton_axes(sk))
        return np.stack([fwd, np.cross(up, fwd), up])  # rows: forward, left, up in file coordinates

    return basis(target).T @ basis(source)


class SkeletonAdapter:
    """Re-expresses motions of ``source`` on ``target`` (both with profile roles); see the module doc.

    The plan (which joint follows which, the constant alignments) is made
    once; calling the adapter on a motion is vectorised over frames.
    """

    def __init__(self, source: Skeleton, target: Skeleton, source_tpose=None, target_tpose=None,
                 source_twist: str | None = None, target_twist: str | None = None):
        if not source.roles or not target.roles:
            raise ProfileError("both skeletons need profile roles to adapt a motion")
        if not source.has_role("pelvis") or not target.has_role("pelvis"):
            raise ProfileError("both skeletons need a 'pelvis' role to adapt a motion")
        self.source, self.target = source, target
        #: the change of world axes, source files -> target files (identity for the same axes)
        self.axes = _axes_change(source, target)
        Ts = self.axes @ rot.to_matrix(tpose_rotations(source, source_tpose))
        Tt = rot.to_matrix(tpose_rotations(target, target_tpose))
        t_roles, s_roles = _role_of(target), _role_of(source)
        t_kids, s_kids = _role_children(target, t_roles), _role_children(source, s_roles)
        s_index = {r: j for j, r in s_roles.items()}
        #: per target joint: None (rest relative to the parent) or (source joint, A (3x3), chain)
        #: where chain is None or (source child joint, target rest chain vector)
        self.plan: list[tuple[int, np.ndarray, tuple[int, np.ndarray] | None] | None] = []
        for j in range(target.n_joints):
            role = t_roles.get(j)
            if role is None or role not in s_index:
                self.plan.append(None)
                continue
            s = s_index[role]
            kids_t = [c for c in t_kids[j] if t_roles[c] in s_index]
            kids_s = [s_roles[c] for c in s_kids[s]]
            chain = None
            M = np.eye(3)
            if len(kids_t) == 1 and kids_s == [t_roles[kids_t[0]]]:
                c_t, c_s = kids_t[0], s_index[t_roles[kids_t[0]]]
                v_t, v_s = _chain_vector(target, j, c_t), _chain_vector(source, s, c_s)
                if np.linalg.norm(v_t) > 1e-9 and np.linalg.norm(v_s) > 1e-9:
                    M = _swing(Tt[j] @ v_t, Ts[s] @ v_s)
                    chain = (c_s, v_t)
            self.plan.append((s, Ts[s].T @ M @ Tt[j], chain))
        # forearm twist: moved into the forearm (source "hand" convention) and back into the
        # hand (target "hand" convention); per side (upper arm, forearm, hand, T-pose forearm axis)
        src_twist = source_twist or forearm_twist_joint(source)
        tgt_twist = target_twist or forearm_twist_joint(target)
        self.twist_in: list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray]] = []
        self.twist_out: dict[int, tuple[int, np.ndarray, np.ndarray, np.ndarray]] = {}
        if src_twist != tgt_twist:
            for side in ("left", "right"):
                roles = [f"{side}_upper_arm", f"{side}_forearm", f"{side}_hand"]
                if src_twist == "hand" and all(source.has_role(r) for r in roles[1:]):
                    fa, h = (source.role_index(r) for r in roles[1:])
                    b = _normalize(Ts[fa] @ _chain_vector(source, fa, h))
                    self.twist_in.append((fa, h, b, Ts[fa], Ts[h]))
                if tgt_twist == "hand" and all(target.has_role(r) for r in roles):
                    ua, fa, h = (target.role_index(r) for r in roles)
                    b = _normalize(Tt[fa] @ _chain_vector(target, fa, h))
                    self.twist_out[fa] = (ua, b, Tt[ua], Tt[fa])
        # the plan as arrays: mapped target joints k -> source joint, alignment, chain bone
        self.mapped = [j for j, step in enumerate(self.plan) if step is not None]
        kof = {j: k for k, j in enumerate(self.mapped)}
        self._S = np.array([self.plan[j][0] for j in self.mapped], dtype=np.intp)
        self._A = np.stack([self.plan[j][1] for j in self.mapped]) if self.mapped else np.zeros((0, 3, 3))
        ck = [k for k, j in enumerate(self.mapped) if self.plan[j][2] is not None]
        self._chain_k = np.array(ck, dtype=np.intp)
        self._chain_s = self._S[ck] if ck else np.zeros(0, dtype=np.intp)
        self._chain_c = np.array([self.plan[self.mapped[k]][2][0] for k in ck], dtype=np.intp)
        self._chain_v = np.array([self.plan[self.mapped[k]][2][1] for k in ck]).reshape(-1, 3)
        # per target joint: the mapped joint whose world rotation it has (itself, or the nearest mapped
        # ancestor for joints that keep their rest rotation), +1; 0 = identity
        self._world_of = np.zeros(target.n_joints, dtype=np.intp)
        for j in range(target.n_joints):
            p = target.parents[j]
            self._world_of[j] = kof[j] + 1 if j in kof else (self._world_of[p] if p >= 0 else 0)
        self._twist_out_k = [(kof[ua], kof[fa], b, Tua, Tfa) for fa, (ua, b, Tua, Tfa) in self.twist_out.items()
                             if ua in kof and fa in kof]
        # source joints whose world pose is read, with their ancestors (forward kinematics of those only)
        needed = {source.role_index("pelvis")}
        for step in self.plan:
            if step is not None:
                needed.add(step[0])
                if step[2] is not None:
                    needed.add(step[2][0])
        for fa, h, *_ in self.twist_in:
            needed.update((fa, h))
        closure = set()
        for j in needed:
            while j >= 0 and j not in closure:
                closure.add(j)
                j = source.parents[j]
        self.fk_joints = sorted(closure)
        length_t, length_s = _limb_length(target, source)
        self.scale = length_t / length_s * source.scale_to_m / target.scale_to_m

    def _source_world(self, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
        """World positions ``(T, J, 3)`` and rotation matrices ``(T, J, 3, 3)`` of the joints the plan reads."""
        T, J = motion.n_frames, motion.skeleton.n_joints
        idx = self.fk_joints
        R_local = rot.to_matrix(motion.rotations[:, idx])
        trans = motion.local_translations()
        pos = np.zeros((T, J, 3))
        G = np.zeros((T, J, 3, 3))
        parents = motion.skeleton.parents
        for k, j in enumerate(idx):
            p = parents[j]
            if p < 0:
                G[:, j] = R_local[:, k]
                pos[:, j] = trans[:, j]
            else:
                G[:, j] = G[:, p] @ R_local[:, k]
                pos[:, j] = pos[:, p] + (G[:, p] @ trans[:, j, :, None])[..., 0]
        if not np.allclose(self.axes, np.eye(3)):  # into the target's world axes
            G[:, idx] = self.axes @ G[:, idx]
            pos[:, idx] = pos[:, idx] @ self.axes.T
        return pos, G

    def __call__(self, motion: Motion) -> Motion:
        """``motion`` (of the source skeleton) on the target skeleton."""
        src, target = motion.skeleton, self.target
        if src.names != self.source.names:
            raise ProfileError("motion is not of the skeleton this adapter was made for")
        T = motion.n_frames
        pos, G = self._source_world(motion)
        for fa, h, b, Tfa, Th in self.twist_in:
            # the hand's twist about the forearm, relative to the T-pose, goes to the forearm
            rel = Tfa @ np.swapaxes(G[:, fa], -1, -2) @ G[:, h] @ Th.T
            tau = rot.twist_angle(rot.from_matrix(rel), b)
            G[:, fa] = G[:, fa] @ Tfa.T @ _axis_rotation(b, tau) @ Tfa
        # every mapped joint at once: the source rotation times its alignment ...
        F = G[:, self._S] @ self._A
        if len(self._chain_k):
            # ... chain joints turned so that their bone lies along the source bone ...
            Fc = F[:, self._chain_k]
            F[:, self._chain_k] = _swing(np.einsum("tkab,kb->tka", Fc, self._chain_v),
                                         pos[:, self._chain_c] - pos[:, self._chain_s]) @ Fc
        for k_ua, k_fa, b, Tua, Tfa in self._twist_out_k:
            # ... and the forearm's twist about its bone, relative to the upper arm at the T-pose, to the hand
            rel = Tua @ np.swapaxes(F[:, k_ua], -1, -2) @ F[:, k_fa] @ Tfa.T
            tau = rot.twist_angle(rot.from_matrix(rel), b)
            F[:, k_fa] = F[:, k_fa] @ Tfa.T @ _axis_rotation(b, -tau) @ Tfa
        eye = np.broadcast_to(np.eye(3), (T, 1, 3, 3))
        world = np.concatenate([eye, F], axis=1)[:, self._world_of]
        parents = np.array(target.parents)
        parent_world = np.concatenate([eye, world[:, parents[1:]]], axis=1)
        local = rot.from_matrix(np.swapaxes(parent_world, -1, -2) @ world)

        # translation: the pelvis follows the source pelvis, scaled by limb length
        pelvis_t = target.role_index("pelvis")
        pelvis_pos = pos[:, src.role_index("pelvis")] * self.scale
        if pelvis_t == 0:
            root = pelvis_pos
            joint_t = None
        else:
            # ancestors of the pelvis keep their rest rotations and offsets
            translations = np.broadcast_to(target.offsets, (T, target.n_joints, 3)).copy()
            base, _ = forward_kinematics(target.parents[: pelvis_t + 1], target.offsets[: pelvis_t + 1], rot.identity((pelvis_t + 1,)))
            translations[:, pelvis_t] = pelvis_pos - base[target.parents[pelvis_t]]
            root = np.broadcast_to(target.offsets[0], (T, 3)).copy()
            joint_t = translations
        rotations = rot.make_continuous(local)
        return Motion(target, rotations, root, motion.fps, joint_translations=joint_t)


def adapt_motion(motion: Motion, target: Skeleton, source_tpose=None, target_tpose=None) -> Motion:
    """``motion`` re-expressed on ``target`` (another profile's skeleton with roles).

    ``source_tpose`` / ``target_tpose``: see :func:`tpose_rotations` (default:
    the profiles' ``tpose``). For many motions of one skeleton, make a
    :class:`SkeletonAdapter` once.
    """
    return SkeletonAdapter(motion.skeleton, target, source_tpose, target_tpose)(motion)


def bone_direction_errors_deg(a: Motion, b: Motion, pairs: list[tuple[str, str]]) -> np.ndarray:
    """Angle (deg) between corresponding role bones of two motions, ``(T, len(pairs))``."""
    pa, pb = a.positions(), b.positions()
    out = []
    for r0, r1 in pairs:
        da = pa[:, a.skeleton.role_index(r1)] - pa[:, a.skeleton.role_index(r0)]
        db = pb[:, b.skeleton.role_index(r1)] - pb[:, b.skeleton.role_index(r0)]
        cos = np.sum(_normalize(da) * _normalize(db), axis=-1)
        out.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.stack(out, axis=1)
