"""Self-collision as a differentiable term on the robot's real geometry.

The geom pairs are those of the bodies :mod:`retargetkit.robots.collision_pairs` keeps
apart (the same pairs as the IK back ends). For joint values ``q``, MuJoCo
gives the exact signed distance ``d0`` of every near geom pair (boxes,
capsules, cylinders, spheres, meshes alike) and its two witness points; each
witness point is fixed in its body's frame and moved with ``q`` through
differentiable forward kinematics of the bundle's MJCF (pytorch-kinematics),
so around ``q`` the distance is

    d(q) = d0 + n . ((p_b(q) - p_a(q)) - (p_b(q0) - p_a(q0)))

with ``n`` the separating direction. The cost is the squared shortfall
``max(0, margin - d)^2``, summed over pairs. It is exact at ``q0`` and to
first order around it, and is rebuilt at every evaluation.

(A first version covered every geom with capsules and measured their
distances in torch; on a sword-slash clip the capsule cover of Torobo's
boxy torso missed 39 of 45 frames that MuJoCo reports in contact, so the
exact distances replaced it.)
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch


def pk_chain(xml_path, dtype=torch.float32):
    """A pytorch-kinematics chain of an MJCF file.

    pytorch-kinematics 0.10 keys ``mjcf.JOINT_TYPE_MAP`` by mujoco enum values,
    which mujoco >= 4 no longer hashes like ints; the map is re-keyed by int once. A floating base's
    free joint (which it has no type for) is read as fixed: the chain is the robot in its base's
    frame, where the self-collision distances do not depend on where the base is."""
    from pathlib import Path

    import mujoco
    import pytorch_kinematics as pk
    import pytorch_kinematics.mjcf as pk_mjcf

    if any(type(k) is not int for k in pk_mjcf.JOINT_TYPE_MAP):
        pk_mjcf.JOINT_TYPE_MAP = {int(k): v for k, v in pk_mjcf.JOINT_TYPE_MAP.items()}
    pk_mjcf.JOINT_TYPE_MAP.setdefault(int(mujoco.mjtJoint.mjJNT_FREE), "fixed")
    return pk.build_chain_from_mjcf(Path(xml_path).read_text(encoding="utf-8")).to(dtype=dtype)


class SelfCollision:
    """Signed distances of the robot's near geom pairs as a differentiable function of its joints."""

    def __init__(self, robot, joint_names: Sequence[str], margin: float = 0.01, device="cpu",
                 body_pairs: Sequence[tuple[str, str]] | None = None):
        import mujoco

        from retargetkit.robots.collision_pairs import _compatible, collidable_geoms, collision_body_pairs

        self._mj = mujoco
        kin = robot.kinematics
        self.model = kin.model
        self.data = mujoco.MjData(self.model)
        self.qadr = kin.qpos_adr
        self.dof_adr = kin.dof_adr
        if list(joint_names) != list(robot.joint_names):
            raise ValueError("joint values must be in the bundle's joint order")
        if body_pairs is None:
            body_pairs = collision_body_pairs(self.model, robot, kin.qpos_adr)
        self.body_pairs = list(body_pairs)
        self.margin = float(margin)
        self.device = torch.device(device)
        self.chain = pk_chain(robot.model_path).to(device=self.device)
        order = self.chain.get_joint_parameter_names()
        self.perm = torch.tensor([list(joint_names).index(n) for n in order], device=self.device)
        geoms = collidable_geoms(self.model)
        m = self.model
        pairs = [(g1, g2) for a, b in self.body_pairs for g1 in geoms.get(m.body(a).id, [])
                 for g2 in geoms.get(m.body(b).id, []) if _compatible(m, g1, g2)]
        self.g1 = np.array([a for a, _ in pairs], dtype=int)
        self.g2 = np.array([b for _, b in pairs], dtype=int)
        self.b1 = m.geom_bodyid[self.g1] if pairs else np.zeros(0, int)
        self.b2 = m.geom_bodyid[self.g2] if pairs else np.zeros(0, int)
        self.reach = (m.geom_rbound[self.g1] + m.geom_rbound[self.g2]) if pairs else np.zeros(0)
        self.body_names = [m.body(i).name for i in range(m.nbody)]
        self._fromto = np.zeros(6)
        self._jp = np.zeros((2, 3, m.nv))
        self._pairs = [(int(a), int(b), int(c), int(e)) for a, b, c, e in zip(self.g1, self.g2, self.b1, self.b2)]
        self._all_q = bool(np.array_equal(np.sort(self.qadr), np.arange(m.nq)))
        self.data.qpos[:] = m.qpos0

    @property
    def n_pairs(self) -> int:
        return len(self.g1)

    def near_contacts(self, q: np.ndarray, within: float | None = None
                      ) -> list[tuple[int, int, int, np.ndarray, np.ndarray, np.ndarray, float]]:
        """For joint values ``(N, n)``: ``(frame, body a, body b, witness a, witness b (body frames), n, d0)``
        of every geom pair nearer than ``within`` (default: the margin)."""
        mj, m, d = self._mj, self.model, self.data
        within = self.margin if within is None else float(within)
        out = []
        for t in range(len(q)):
            d.qpos[:] = m.qpos0
            d.qpos[self.qadr] = q[t]
            mj.mj_kinematics(m, d)
            gap = np.linalg.norm(d.geom_xpos[self.g1] - d.geom_xpos[self.g2], axis=1) - self.reach
            for k in np.nonzero(gap < within)[0]:
                g1, g2 = int(self.g1[k]), int(self.g2[k])
                dist = mj.mj_geomDistance(m, d, g1, g2, within, self._fromto)
                if dist >= within:
                    continue
                pa, pb = self._fromto[:3].copy(), self._fromto[3:].copy()
                v = pb - pa
                nv = np.linalg.norm(v)
                if nv > 1e-9:
                    n = v / nv * (1.0 if dist >= 0 else -1.0)
                else:
                    c = d.geom_xpos[g2] - d.geom_xpos[g1]
                    n = c / max(np.linalg.norm(c), 1e-9)
                ba, bb = int(self.b1[k]), int(self.b2[k])
                la = d.xmat[ba].reshape(3, 3).T @ (pa - d.xpos[ba])
                lb = d.xmat[bb].reshape(3, 3).T @ (pb - d.xpos[bb])
                out.append((t, ba, bb, la, lb, n, float(dist)))
        return out

    def contact_rows(self, q: np.ndarray, within: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """For one configuration ``(n,)``: rows ``(K, n)`` and distances ``(K,)`` of the pairs nearer than
        ``within``, so that to first order ``d(q + dq) = d + rows @ dq`` (MuJoCo's point Jacobians at
        the witness points). The streaming step's path: one ``mj_kinematics``, the bounding-sphere
        prefilter, then per near pair its distance and two ``mj_jac`` calls, nothing else."""
        mj, m, d = self._mj, self.model, self.data
        within = self.margin if within is None else float(within)
        if not self._all_q:
            d.qpos[:] = m.qpos0
        d.qpos[self.qadr] = q
        mj.mj_kinematics(m, d)
        gx = d.geom_xpos
        delta = gx[self.g1] - gx[self.g2]
        near = np.flatnonzero(np.sqrt(np.einsum("ij,ij->i", delta, delta)) - self.reach < within)
        rows, dist = [], []
        jp = self._jp
        ft = self._fromto
        com = False
        pairs = self._pairs
        for k in near.tolist():
            g1, g2, b1, b2 = pairs[k]
            dk = mj.mj_geomDistance(m, d, g1, g2, within, ft)
            if dk >= within:
                continue
            if not com:
                mj.mj_comPos(m, d)  # mj_jac needs the com-based quantities of this configuration
                com = True
            v = ft[3:] - ft[:3]
            nv = float(np.sqrt(v @ v))
            if nv > 1e-9:
                n = v * ((1.0 if dk >= 0 else -1.0) / nv)
            else:
                c = gx[g2] - gx[g1]
                n = c / max(float(np.sqrt(c @ c)), 1e-9)
            mj.mj_jac(m, d, jp[0], None, ft[:3], b1)
            mj.mj_jac(m, d, jp[1], None, ft[3:], b2)
            rows.append(n @ (jp[1] - jp[0]))
            dist.append(dk)
        if not rows:
            return np.zeros((0, len(self.qadr))), np.zeros(0)
        return np.array(rows)[:, self.dof_adr], np.array(dist)

    def cost(self, q: torch.Tensor) -> torch.Tensor:
        """``sum over near pairs of max(0, margin - d(q))^2`` / frames, for joint values ``(N, n)``."""
        qn = q.detach().cpu().numpy().astype(np.float64)
        contacts = self.near_contacts(qn)
        if not contacts:
            return q.sum() * 0.0
        frames = sorted({c[0] for c in contacts})
        row = {t: i for i, t in enumerate(frames)}
        bodies = sorted({c[1] for c in contacts} | {c[2] for c in contacts})
        col = {b: i for i, b in enumerate(bodies)}
        tf = self.chain.forward_kinematics(q[frames][:, self.perm])
        mats = torch.stack([tf[self.body_names[b]].get_matrix() for b in bodies], 1)  # (F, Bd, 4, 4)
        f = lambda a: torch.as_tensor(np.asarray(a), dtype=q.dtype, device=q.device)
        r = torch.tensor([row[c[0]] for c in contacts], device=q.device)
        ia = torch.tensor([col[c[1]] for c in contacts], device=q.device)
        ib = torch.tensor([col[c[2]] for c in contacts], device=q.device)
        la, lb, n = f([c[3] for c in contacts]), f([c[4] for c in contacts]), f([c[5] for c in contacts])
        d0 = f([c[6] for c in contacts])
        Ma, Mb = mats[r, ia], mats[r, ib]
        pa = (Ma[:, :3, :3] @ la[:, :, None])[..., 0] + Ma[:, :3, 3]
        pb = (Mb[:, :3, :3] @ lb[:, :, None])[..., 0] + Mb[:, :3, 3]
        sep = ((pb - pa) * n).sum(-1)
        d = d0 + sep - sep.detach()
        return (self.margin - d).clamp_min(0.0).pow(2).sum() / q.shape[0]
