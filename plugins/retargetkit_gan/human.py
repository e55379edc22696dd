"""The human side: an upper-body, T-pose-rest skeleton made from any profiled mocap skeleton.

Why: SAN needs the two domains' rest poses to be alike (its issue #210), and
the robot's intermediate skeleton rests in a T-pose with every joint frame
aligned with the world (Y up, facing +Z). Mocap files need not: the Bandai
files rest with every bone along +-X. So the human motion is re-expressed on
a skeleton whose rest frames are the world axes at a T-pose:

* keep the pelvis, the joints between it and the head and both hands (legs
  and anything else dropped); the pelvis becomes the root;
* per joint a constant rest rotation ``C_j`` (its global rotation at the
  T-pose) is found once from a reference frame: rotate the joint's bone
  minimally onto its T-pose direction (trunk up, arms sideways), then snap to
  the nearest axis permutation; new local rotations are
  ``r'_j = C_parent r_j C_j^-1`` (root: ``G_root C_root^-1``) and new
  offsets ``o'_j = C_parent o_j``, which leaves every joint position as it was;
* a tip joint is added below each leaf (head, hands), one parent-bone length
  along the parent bone (the paper's guideline 3), so that leaf rotations
  survive the edge representation;
* the heading (pelvis yaw about the up axis) is removed per frame: the robot
  base does not turn.

The rest rotations are stored in checkpoints so inference rebuilds exactly
the skeleton the model was trained on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.errors import ProfileError
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import Skeleton, axis_vector

from . import root as root_channels

EE_ROLES = ("head", "left_hand", "right_hand")
#: the whole body's further end effectors (``model.body: whole``)
LEG_ROLES = ("left_foot", "right_foot")
TIP_SUFFIX = "_tip"


def profile_axes(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """(up, forward) unit vectors of the skeleton's files (:func:`retargetkit.humans.profiles.skeleton_axes`)."""
    from retargetkit.humans.profiles import skeleton_axes

    up, fwd = skeleton_axes(skeleton)
    return axis_vector(up), axis_vector(fwd)


def _snap(m: np.ndarray) -> np.ndarray:
    """Nearest signed permutation matrix with det +1, if close (< ~35 deg per axis); else ``m``."""
    p = np.zeros((3, 3))
    cols = np.argmax(np.abs(m), axis=1)
    if len(set(cols.tolist())) != 3:
        return m
    for i, c in enumerate(cols):
        p[i, c] = np.sign(m[i, c])
    if np.linalg.det(p) < 0 or np.min(np.abs(m[np.arange(3), cols])) < 0.8:
        return m
    return p


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrix taking unit vector ``a`` onto unit vector ``b`` by the shortest arc."""
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1 + 1e-9:
        # opposite: rotate pi about any axis perpendicular to a
        perp = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        perp /= np.linalg.norm(perp)
        return 2 * np.outer(perp, perp) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


@dataclass(frozen=True)
class HumanUpperBody:
    """The canonical upper-body skeleton of one source skeleton layout.

    Attributes:
        skeleton: the new skeleton (root = pelvis, T-pose rest, tips added).
        source_index: per new joint, the source joint index (-1 for tips).
        rest_rotations: ``(J_src_kept, 4)`` the ``C_j`` quaternions, per kept source joint.
        up, forward: world axes of the files.
        real_joints: indices of the new skeleton's non-tip joints.
    """

    skeleton: Skeleton
    source_index: tuple[int, ...]
    rest_rotations: np.ndarray
    up: np.ndarray
    forward: np.ndarray
    legs: bool = False  # the whole body: the legs down to the toes kept too

    @property
    def real_joints(self) -> list[int]:
        return [i for i, s in enumerate(self.source_index) if s >= 0]

    def metadata(self) -> dict:
        return {
            "names": list(self.skeleton.names),
            "parents": list(self.skeleton.parents),
            "source_index": list(self.source_index),
            "rest_rotations": self.rest_rotations.tolist(),
            "offsets": self.skeleton.offsets.tolist(),
            "up": self.up.tolist(),
            "forward": self.forward.tolist(),
            "legs": self.legs,
        }

    # -- conversion ------------------------------------------------------------
    def convert(self, motion: Motion, remove_heading: bool = True) -> Motion:
        """The source motion on this skeleton (root-relative translation kept as the pelvis position)."""
        if motion.skeleton.n_joints <= max(self.source_index):
            raise ProfileError("motion does not have the joints this human skeleton was built from")
        pos, glob = motion.world()
        src = [s for s in self.source_index if s >= 0]
        C = self.rest_rotations
        C_of = {s: C[k] for k, s in enumerate(src)}
        T = motion.n_frames
        J = self.skeleton.n_joints
        out = rot.identity((T, J))
        parents = self.skeleton.parents
        for j, s in enumerate(self.source_index):
            if s < 0:
                continue  # tips keep the identity
            if parents[j] < 0:
                out[:, j] = rot.multiply(glob[:, s], rot.conjugate(C_of[s]))
            else:
                sp = self.source_index[parents[j]]
                local = rot.multiply(rot.conjugate(glob[:, sp]), glob[:, s])
                out[:, j] = rot.multiply(rot.multiply(C_of[sp], local), rot.conjugate(C_of[s]))
        root_pos = pos[:, self.source_index[0]].copy()
        if remove_heading:
            out[:, 0] = root_channels.without_heading(out[:, 0], self.heading(out[:, 0]), self.up)
        return Motion(self.skeleton, rot.normalize(out), root_pos, motion.fps)

    def root_track(self, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
        """The pelvis's world path ``(T, 3)`` (skeleton units, the files' axes) and heading ``(T,)`` (rad,
        unwrapped) of a source motion: what :meth:`convert` removes for the whole body's root channels."""
        m = self.convert(motion, remove_heading=False)
        return m.root_translation, self.heading(m.rotations[:, 0])

    def heading(self, root_rotations: np.ndarray) -> np.ndarray:
        """Yaw (rad) about ``up`` of the root's forward axis, per frame (unwrapped): :func:`.root.heading`."""
        return root_channels.heading(root_rotations, self.up, self.forward)


def _leg_ends(skeleton: Skeleton) -> list[int]:
    """The last joint of each leg the whole body keeps: the toes where the profile names them, else the foot."""
    return [skeleton.role_index(f"{s}_toes") if skeleton.has_role(f"{s}_toes") else skeleton.role_index(f"{s}_foot")
            for s in ("left", "right")]


def _keep_joints(skeleton: Skeleton, legs: bool = False) -> list[int]:
    need = ("pelvis",) + EE_ROLES + (LEG_ROLES if legs else ())
    missing = [r for r in need if not skeleton.has_role(r)]
    if missing:
        raise ProfileError(
            f"the GAN retargeter needs human roles {', '.join(missing)} (profile {skeleton.profile or 'none'})"
        )
    pelvis = skeleton.role_index("pelvis")
    keep: set[int] = set()
    for r in EE_ROLES:
        keep.update(skeleton.chain(pelvis, skeleton.role_index(r)))
    if legs:
        for end in _leg_ends(skeleton):
            keep.update(skeleton.chain(pelvis, end))
    return sorted(keep)


def _tpose_direction(skeleton: Skeleton, j: int, up: np.ndarray, left: np.ndarray) -> np.ndarray:
    """Up for trunk/head joints, +-left for joints on the arm chains; on a leg chain down, from the
    foot on forward (the sole flat)."""
    pelvis = skeleton.role_index("pelvis")
    for side in ("left", "right"):
        if not skeleton.has_role(f"{side}_foot"):
            continue
        foot = skeleton.role_index(f"{side}_foot")
        end = skeleton.role_index(f"{side}_toes") if skeleton.has_role(f"{side}_toes") else foot
        leg = skeleton.chain(pelvis, end)[1:]
        if j in leg:
            return np.cross(left, up) if leg.index(j) >= leg.index(foot) else -up
    for side, sign in (("left", 1.0), ("right", -1.0)):
        hand = skeleton.role_index(f"{side}_hand")
        start = skeleton.role_index(f"{side}_shoulder") if skeleton.has_role(f"{side}_shoulder") else None
        chain = skeleton.chain(skeleton.role_index("pelvis"), hand)
        if start is None:
            # the arm starts below the last joint shared with the head chain
            head_chain = set(skeleton.chain(skeleton.role_index("pelvis"), skeleton.role_index("head")))
            arm = [k for k in chain if k not in head_chain]
        else:
            arm = chain[chain.index(start):]
        if j in arm:
            return sign * left
    return up


def _facing_removed(skeleton: Skeleton, pos: np.ndarray, up: np.ndarray, left: np.ndarray) -> np.ndarray:
    """``(3, 3)``: the turn about ``up`` that makes the performer at joint positions ``pos`` (one frame) face
    the files' forward: the hips' (else the shoulders') left-right line, levelled, onto ``left``."""
    pair = ("left_upper_leg", "right_upper_leg")
    if not all(skeleton.has_role(r) for r in pair):
        pair = ("left_upper_arm", "right_upper_arm")
    lateral = pos[skeleton.role_index(pair[0])] - pos[skeleton.role_index(pair[1])]
    lateral = lateral - (lateral @ up) * up
    n = float(np.linalg.norm(lateral))
    if n < 1e-9:
        return np.eye(3)
    lateral /= n
    fwd = np.cross(left, up)
    angle = np.arctan2(lateral @ fwd, lateral @ left)  # the turn taking lateral onto left
    return rot.to_matrix(rot.from_axis_angle(up, np.array(angle)))


def build_upper_body(skeleton: Skeleton, reference: Motion | None = None, frame: int = 0,
                     rest_rotations: np.ndarray | None = None, legs: bool = False) -> HumanUpperBody:
    """The canonical upper body of ``skeleton`` (with roles); ``legs``: the whole body (both legs to the
    toes, or the feet where the profile names no toes, kept as well).

    Pass ``reference`` (a motion of ``skeleton``; ``frame`` should be roughly
    upright) to find the rest rotations, or ``rest_rotations`` saved earlier.
    Without either, the source rest pose itself is taken as the T-pose.
    """
    keep = _keep_joints(skeleton, legs)
    up, fwd = profile_axes(skeleton)
    left = np.cross(up, fwd)
    src_parents = skeleton.parents
    kept_children = {j: [c for c in keep if src_parents[c] == j] for j in keep}
    if rest_rotations is not None:
        C = np.asarray(rest_rotations, dtype=np.float64).reshape(len(keep), 4)
    else:
        if reference is not None:
            pos, glob = reference.world()
            # the performer's facing in the reference frame is not the T-pose's: turned by it, the trunk
            # joints could not snap to the axes and the domain kept that heading (a fold's model whose first
            # clip started 43 deg off pointed every hand 43 deg off the human's)
            G = _facing_removed(skeleton, pos[frame], up, left) @ rot.to_matrix(glob[frame])
        else:
            G = np.broadcast_to(np.eye(3), (skeleton.n_joints, 3, 3))
        mats = []
        for j in keep:
            # the bone this joint drives: towards its (first) kept child; leaves use their own bone
            if kept_children[j]:
                kids = kept_children[j]
                # at a branch prefer the child that continues the trunk (towards the head)
                head_chain = set(skeleton.chain(skeleton.role_index("pelvis"), skeleton.role_index("head")))
                c = next((k for k in kids if k in head_chain), kids[0])
                local_dir = skeleton.offsets[c]
            else:
                local_dir = G[j].T @ (G[src_parents[j]] @ skeleton.offsets[j])
            n = np.linalg.norm(local_dir)
            Gj = np.asarray(G[j])
            if n < 1e-9:
                mats.append(_snap(Gj))
                continue
            d = Gj @ (local_dir / n)
            target = _tpose_direction(skeleton, j, up, left)
            mats.append(_snap(_min_rotation(d, target) @ Gj))
        C = rot.from_matrix(np.stack(mats))
    C_of = {s: C[k] for k, s in enumerate(keep)}

    names: list[str] = []
    parents: list[int] = []
    offsets: list[np.ndarray] = []
    source_index: list[int] = []
    new_index: dict[int, int] = {}
    roles: dict[str, str] = {}
    for s in keep:
        new_index[s] = len(names)
        names.append(skeleton.names[s])
        source_index.append(s)
        if s == keep[0]:
            parents.append(-1)
            offsets.append(np.zeros(3))
        else:
            p = src_parents[s]
            parents.append(new_index[p])
            offsets.append(rot.rotate(C_of[p], skeleton.offsets[s]))
    # tips below the leaves, one parent-bone length further along the parent bone
    for s in keep:
        if kept_children[s]:
            continue
        j = new_index[s]
        bone = offsets[j]
        L = float(np.linalg.norm(bone))
        tip = bone if L > 1e-9 else up * 10.0
        names.append(skeleton.names[s] + TIP_SUFFIX)
        parents.append(j)
        offsets.append(np.asarray(tip, dtype=np.float64))
        source_index.append(-1)
    for role, joint in skeleton.roles.items():
        if skeleton.index(joint) in new_index:
            roles[role] = joint
    ee_roles = EE_ROLES + (LEG_ROLES if legs else ())
    ee = {r: skeleton.end_effectors[r] for r in ee_roles if r in skeleton.end_effectors}
    for r in ee_roles:
        ee.setdefault(r, skeleton.roles[r])
    sk = Skeleton(tuple(names), tuple(parents), np.array(offsets), skeleton.units, roles, ee,
                  tuple(n for n in skeleton.spine_chain if n in names), {}, skeleton.profile)
    return HumanUpperBody(sk, tuple(source_index), C, up, fwd, legs)


def from_metadata(meta: Mapping, profile: str | None = None, units: str = "cm",
                  roles: Mapping[str, str] | None = None, end_effectors: Mapping[str, str] | None = None) -> HumanUpperBody:
    """Rebuild a :class:`HumanUpperBody` saved with :meth:`HumanUpperBody.metadata`."""
    sk = Skeleton(tuple(meta["names"]), tuple(meta["parents"]), np.array(meta["offsets"]), units,
                  dict(roles or {}), dict(end_effectors or {}), (), {}, profile)
    return HumanUpperBody(sk, tuple(meta["source_index"]), np.array(meta["rest_rotations"]),
                          np.array(meta["up"]), np.array(meta["forward"]), bool(meta.get("legs", False)))


def source_names(meta: Mapping) -> Sequence[str]:
    return [n for n, s in zip(meta["names"], meta["source_index"]) if s >= 0]
