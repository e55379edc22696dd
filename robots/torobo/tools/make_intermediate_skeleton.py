"""Generate the ``intermediate_skeleton`` block of the Torobo ``robot.yaml``.

Reads ``retargetkit_robot_torobo/torobo.xml`` with MuJoCo, finds the T-pose,
and prints the YAML block (paste it into ``robot.yaml``)::

    python robots/torobo/tools/make_intermediate_skeleton.py > /tmp/block.yaml

Construction (Yagi et al., Section V-A, and the SAN notes on the robot BVH):

* T-pose: torso and head at 0 (upright). Per arm only the two shoulder joints
  move away from the nominal T (``joint_2 = -pi/2``, others 0): they are solved
  (damped least squares) so that the elbow (``link_4``) and the wrist-roll
  frame (``link_7``) are as close as possible to the height of the shoulder
  joint (``link_1``) while ``link_7`` keeps its nominal fore-aft position. Joints
  3..7 stay 0, so the palm faces down and the elbow axis stays vertical, as in
  a human T-pose. (An exact solution with both at shoulder height exists, but it
  needs 0.5-0.6 rad of upper-arm/forearm twist and turns the palm to face
  backwards: the 4.8 cm wrist offset of ``link_7`` always points along the
  palm normal.) The values are rounded to 1e-4 rad.
* Joints: a fixed ``Root`` at ``base_link``; one skeleton joint per robot joint
  at that joint's world position at the T-pose (coincident joints chained with
  zero offsets); a fixed ``Chest`` between the shoulders where the neck and both
  arms branch; fixed end joints one parent-link length beyond their parent
  (the hand ends along ``link_7``'s x axis, the head end straight up).
* BVH frame = ``M @`` robot world (``M`` = ``axes_from_robot``: Y up, facing +Z,
  robot's left = +X), in cm. Offsets are world differences to the parent at the
  T-pose (the rest pose carries no rotations); each actuated joint's axis is
  ``M @`` (world z axis of its body at the T-pose), sign +1.
"""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np

HERE = Path(__file__).resolve().parent
MODEL = HERE.parent / "retargetkit_robot_torobo" / "torobo.xml"
M = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
SIDES = {"left": "Left", "right": "Right"}

#: (skeleton name, robot joint, body it moves) in kinematic order below each branch point.
TORSO = [("WaistPitch", "torso/joint_1"), ("TorsoPitch", "torso/joint_2"), ("TorsoYaw", "torso/joint_3")]
HEAD = [("NeckYaw", "head/joint_1"), ("NeckPitch", "head/joint_2"), ("HeadRoll", "head/joint_3")]
ARM = ["Shoulder1", "Shoulder2", "UpperArmTwist", "Elbow", "ForearmTwist", "Wrist1", "Wrist2"]


class Kin:
    def __init__(self, path: Path):
        self.m = mujoco.MjModel.from_xml_path(str(path))
        self.d = mujoco.MjData(self.m)

    def set(self, q: dict[str, float]) -> None:
        self.d.qpos[:] = 0.0
        for name, v in q.items():
            self.d.qpos[self.m.jnt_qposadr[self.m.joint(name).id]] = v
        mujoco.mj_kinematics(self.m, self.d)

    def pos(self, body: str) -> np.ndarray:
        return self.d.xpos[self.m.body(body).id].copy()

    def rot(self, body: str) -> np.ndarray:
        return self.d.xmat[self.m.body(body).id].reshape(3, 3).copy()

    def joint_body(self, joint: str) -> str:
        return self.m.body(self.m.jnt_bodyid[self.m.joint(joint).id]).name


def solve_arm(kin: Kin, side: str) -> dict[str, float]:
    """Shoulder joints 1-2 putting link_4 and link_7 at shoulder height (least squares)."""
    a = f"{side}_arm"
    names = [f"{a}/joint_1", f"{a}/joint_2"]
    x = np.array([0.0, -np.pi / 2])
    kin.set(dict(zip(names, x)))
    z_shoulder = kin.pos(f"{a}/link_1")[2]
    x7_nominal = kin.pos(f"{a}/link_7")[0]

    def residual(v: np.ndarray) -> np.ndarray:
        kin.set(dict(zip(names, v)))
        p4, p7 = kin.pos(f"{a}/link_4"), kin.pos(f"{a}/link_7")
        return np.array([p4[2] - z_shoulder, p7[2] - z_shoulder, p7[0] - x7_nominal])

    for _ in range(100):  # Levenberg-Marquardt with a numerical Jacobian
        r = residual(x)
        J = np.stack([(residual(x + e) - r) / 1e-7 for e in np.eye(2) * 1e-7], axis=1)
        step = np.linalg.solve(J.T @ J + 1e-9 * np.eye(2), -J.T @ r)
        x = x + step
        if np.linalg.norm(step) < 1e-12:
            break
    return {n: round(float(v), 4) for n, v in zip(names, x)}


def top_of_head(kin: Kin) -> float:
    """Highest point of the head geoms (m) at the current pose."""
    m, d = kin.m, kin.d
    top = -np.inf
    for g in range(m.ngeom):
        if not m.body(m.geom_bodyid[g]).name.startswith("head/"):
            continue
        c, R, s = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
        t = m.geom_type[g]
        if t == mujoco.mjtGeom.mjGEOM_BOX:
            h = np.abs(R[2]) @ s
        elif t == mujoco.mjtGeom.mjGEOM_SPHERE:
            h = s[0]
        elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            h = abs(R[2, 2]) * s[1] + s[0]
        elif t == mujoco.mjtGeom.mjGEOM_CYLINDER:
            h = abs(R[2, 2]) * s[1] + np.sqrt(max(0.0, 1 - R[2, 2] ** 2)) * s[0]
        else:
            raise ValueError(f"unexpected geom type {t} on a head body")
        top = max(top, c[2] + h)
    return float(top)


def fmt(v, nd: int = 4) -> str:
    return "[" + ", ".join(f"{x:.{nd}f}".rstrip("0").rstrip(".") if abs(x) >= 0.5 * 10**-nd else "0" for x in v) + "]"


def main() -> int:
    kin = Kin(MODEL)
    kin.set({})
    height = top_of_head(kin)
    tpose = {kin.m.joint(j).name: 0.0 for j in range(kin.m.njnt)}
    for side in SIDES:
        tpose.update(solve_arm(kin, side))
    kin.set(tpose)

    joints: list[dict] = []  # name, parent, world position (m), robot joint, axis, end effector, comment
    def add(name, parent, p, robot_joint=None, body=None, end_effector=None):
        axis = None
        if robot_joint is not None:
            z = M @ kin.rot(body)[:, 2]
            z = np.round(z / np.linalg.norm(z), 6)
            axis = z / np.linalg.norm(z)
        joints.append(dict(name=name, parent=parent, p=np.asarray(p, float), robot_joint=robot_joint,
                           axis=axis, end_effector=end_effector))

    add("Root", None, kin.pos("base_link"))
    parent = "Root"
    for name, rj in TORSO:
        add(name, parent, kin.pos(kin.joint_body(rj)), rj, kin.joint_body(rj))
        parent = name
    # fixed Chest between the shoulders (the shoulder height on torso/link_3's axis)
    chest = kin.pos("torso/link_3") + kin.rot("torso/link_3") @ np.array([0.0, 0.0, 0.418519])
    add("Chest", parent, chest)
    # neck / head chain
    parent = "Chest"
    for name, rj in HEAD:
        add(name, parent, kin.pos(kin.joint_body(rj)), rj, kin.joint_body(rj))
        parent = name
    last = joints[-1]["p"]
    length = np.linalg.norm(last - joints[-2]["p"])
    add("HeadEnd", parent, last + length * np.array([0.0, 0.0, 1.0]), end_effector="head")
    for side, Side in SIDES.items():
        parent = "Chest"
        for k, short in enumerate(ARM, start=1):
            rj = f"{side}_arm/joint_{k}"
            add(f"{Side}{short}", parent, kin.pos(kin.joint_body(rj)), rj, kin.joint_body(rj))
            parent = f"{Side}{short}"
        b7 = f"{side}_arm/link_7"
        length = np.linalg.norm(joints[-1]["p"] - joints[-2]["p"])
        add(f"{Side}HandEnd", parent, kin.pos(b7) + length * kin.rot(b7)[:, 0], end_effector=f"{side}_hand")

    # residual heights of the T-pose (for the record)
    z_sh = {s: kin.pos(f"{s}_arm/link_1")[2] for s in SIDES}
    out = []
    out.append("# generated by robots/torobo/tools/make_intermediate_skeleton.py from torobo.xml")
    out.append(f"# height (top of head at q = 0): {height:.4f} m")
    for s in SIDES:
        dz = {b: kin.pos(f"{s}_arm/{b}")[2] - z_sh[s] for b in ("link_4", "link_5", "link_7")}
        out.append(f"# T-pose {s}: height above the shoulder joint (link_1): "
                   + ", ".join(f"{b} {v * 100:+.2f} cm" for b, v in dz.items()))
    out.append("intermediate_skeleton:")
    out.append("  units: cm")
    out.append("  axes_from_robot: [[0, 1, 0], [0, 0, 1], [1, 0, 0]]   # BVH = M @ robot: Y up, facing +Z, robot's left = +X")
    out.append("  tpose:")
    for n, v in tpose.items():
        out.append(f"    {n}: {v:.4f}".rstrip("0").rstrip(".") if v != 0 else f"    {n}: 0")
    out.append("  joints:")
    pos = {j["name"]: j["p"] for j in joints}
    for j in joints:
        off = (M @ j["p"]) * 100.0 if j["parent"] is None else (M @ (j["p"] - pos[j["parent"]])) * 100.0
        items = [f"name: {j['name']}"]
        if j["parent"] is not None:
            items.append(f"parent: {j['parent']}")
        items.append(f"offset: {fmt(off)}")
        if j["robot_joint"] is not None:
            items += [f"robot_joint: {j['robot_joint']}", f"axis: {fmt(j['axis'], 6)}", "sign: 1"]
        if j["end_effector"] is not None:
            items.append(f"end_effector: {j['end_effector']}")
        out.append("    - {" + ", ".join(items) + "}")
    roles = {"pelvis": "Root", "spine": "WaistPitch", "chest": "Chest", "neck": "NeckYaw", "head": "HeadRoll"}
    for side, Side in SIDES.items():
        roles.update({f"{side}_shoulder": f"{Side}Shoulder1", f"{side}_upper_arm": f"{Side}Shoulder2",
                      f"{side}_forearm": f"{Side}Elbow", f"{side}_hand": f"{Side}Wrist1"})
    out.append("  roles:")
    for k, v in roles.items():
        out.append(f"    {k}: {v}")
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
