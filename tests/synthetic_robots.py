"""Synthetic humanoid MJCFs for the robot generator's tests: arms of 4-7 hinges, with and without a
waist, a head or legs, opaque names, rotated body frames, a floating base, missing meshes; legs of
3 hinges (hip, knee, ankle) or 6 (hip pitch, roll, yaw, knee, ankle pitch, roll), with or without
a toe hinge, foot geometry, or a foot tilted at q = 0."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ARM_AXES = {  # per arm hinge: local axis with the arm hanging down (-z); the robot faces +x
    4: ["0 1 0", "1 0 0", "0 0 1", "0 1 0"],
    5: ["0 1 0", "1 0 0", "0 0 1", "0 1 0", "0 0 1"],
    6: ["0 1 0", "1 0 0", "0 0 1", "0 1 0", "0 0 1", "0 1 0"],
    7: ["0 1 0", "1 0 0", "0 0 1", "0 1 0", "0 0 1", "0 1 0", "1 0 0"],
}


def _quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """w, x, y, z of a rotation matrix."""
    w = np.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    if w > 1e-6:
        return w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)
    raise ValueError("180 degree rotations are not used here")


@dataclass
class Humanoid:
    arm_dof: int = 7
    waist: int = 3             # hinges between the pelvis and the chest (below the arms)
    neck_above_arms: int = 0   # hinges above the arm attachment that move the head only
    head: int = 2
    legs: bool = True
    floating: bool = True
    scale: float = 1.0
    opaque_names: bool = False  # joints j0.., bodies b0..: nothing to read from the names
    rotated_frames: bool = False  # arm bodies' frames rotated; axes given in them
    missing_mesh: bool = False
    elbow_straight_at_zero: bool = True  # False: the zero pose has the forearms forward (as G1)
    leg_dof: int = 3           # 3: hip pitch, knee, ankle; 6: hip pitch, roll, yaw, knee, ankle pitch, roll (as G1)
    toe: bool = False          # a toe hinge at the front of the foot
    foot_geom: str = "capsule"  # the foot's collision geometry: capsule, box (a sole plate) or none
    foot_tilt: float = 0.0     # rad: the foot body pitched by this at q = 0 (its ankle levels it)

    def name(self) -> str:
        legs = ""
        if self.legs:
            legs = (f"_legs{self.leg_dof}{'_toe' if self.toe else ''}{'' if self.foot_geom == 'capsule' else '_' + self.foot_geom}"
                    f"{f'_tilt{self.foot_tilt:g}' if self.foot_tilt else ''}{'' if self.floating else '_nofree'}")
        return (f"arm{self.arm_dof}_waist{self.waist}_neck{self.neck_above_arms}_head{self.head}"
                f"{legs}{'_opaque' if self.opaque_names else ''}"
                f"{'_rot' if self.rotated_frames else ''}{'_mesh' if self.missing_mesh else ''}"
                f"{'' if self.elbow_straight_at_zero else '_bent'}_s{self.scale:g}")

    def xml(self) -> str:
        s = self.scale
        counter = {"j": 0, "b": 0}

        def jn(name: str) -> str:
            if self.opaque_names:
                counter["j"] += 1
                return f"j{counter['j']}"
            return name

        def bn(name: str) -> str:
            if self.opaque_names:
                counter["b"] += 1
                return f"b{counter['b']}"
            return name

        def geom(fromto, r) -> str:
            return f'<geom type="capsule" fromto="{" ".join(f"{x:.4f}" for x in fromto)}" size="{r:.4f}"/>'

        def inertial() -> str:
            return '<inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>'

        def arm(side: str, sign: float) -> str:
            """Described in world axes at q = 0 (hanging down), written in each body's own frame."""
            names = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll", "wrist_pitch", "wrist_yaw"]
            ranges = {"shoulder_pitch": (-3.0, 2.0), "shoulder_roll": (-0.5, 3.0) if sign > 0 else (-3.0, 0.5),
                      "shoulder_yaw": (-2.0, 2.0), "elbow": (-0.2, 2.5) if self.elbow_straight_at_zero else (-1.0, 1.7),
                      "wrist_roll": (-2.0, 2.0), "wrist_pitch": (-1.5, 1.5), "wrist_yaw": (-1.5, 1.5)}
            fore = np.array([0.0, 0.0, -1.0]) if self.elbow_straight_at_zero else np.array([1.0, 0.0, 0.0])
            down = np.array([0.0, 0.0, -1.0])
            axes = {"shoulder_pitch": [0, 1, 0], "shoulder_roll": [1, 0, 0], "shoulder_yaw": [0, 0, 1], "elbow": [0, 1, 0],
                    "wrist_roll": fore, "wrist_pitch": [0, 1, 0], "wrist_yaw": np.cross([0, 1, 0], fore)}
            offsets = [np.array([0.0, sign * 0.18 * s, 0.3 * s]), np.array([0.0, sign * 0.03 * s, -0.02 * s]),
                       np.array([0.0, 0.0, -0.03 * s]), 0.26 * s * down, 0.25 * s * fore, 0.04 * s * fore, 0.04 * s * fore]
            spin = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # +90 deg about z
            R_parent = np.eye(3)
            out, close = [], []
            n_joints = self.arm_dof
            for k in range(n_joints + 1):  # the last one: the hand body (no joint)
                R_rel = spin if self.rotated_frames and k % 2 == 1 else np.eye(3)
                R = R_parent @ R_rel
                pos = R_parent.T @ (offsets[k] if k < n_joints else 0.04 * s * (fore if n_joints > 3 else down))
                if k == n_joints and n_joints == 4:
                    pos = R_parent.T @ (0.25 * s * fore)
                w, x, y, z = _quat(R_rel)
                head = (f'<body name="{bn(f"{side}_{names[k]}_link" if k < n_joints else f"{side}_hand")}" '
                        f'pos="{" ".join(f"{v:.5f}" for v in pos)}" quat="{w:.7f} {x:.7f} {y:.7f} {z:.7f}">{inertial()}')
                out.append(head)
                close.append("</body>")
                if k < n_joints:
                    n = names[k]
                    ax = R.T @ np.asarray(axes[n], dtype=float)
                    out.append(f'<joint name="{jn(f"{side}_{n}_joint")}" axis="{" ".join(f"{v:.6f}" for v in ax)}" '
                               f'range="{ranges[n][0]} {ranges[n][1]}"/>')
                    nxt = offsets[k + 1] if k + 1 < n_joints else (0.25 * s * fore if n_joints == 4 else 0.04 * s * fore)
                    seg = R.T @ nxt
                else:
                    seg = R.T @ (0.08 * s * fore)
                if np.linalg.norm(seg) > 1e-6:
                    out.append(geom([0.0, 0.0, 0.0] + list(seg), 0.035 * s))
                R_parent = R
            return "".join(out) + "".join(reversed(close))

        def leg(side: str, sign: float) -> str:
            """Hip, thigh (0.4 s), shin (0.4 s, its capsule ending above the ankle), foot; body frames
            in world axes at q = 0 but the foot's (pitched by ``foot_tilt``)."""
            hips = [("hip_pitch", "0 1 0", "-2 2")]
            if self.leg_dof == 6:
                hips += [("hip_roll", "1 0 0", "-0.5 0.5" if sign > 0 else "-0.5 0.5"), ("hip_yaw", "0 0 1", "-1 1")]
            ankles = [("ankle_pitch" if self.leg_dof == 6 else "ankle", "0 1 0", "-1 1")]
            if self.leg_dof == 6:
                ankles.append(("ankle_roll", "1 0 0", "-0.4 0.4"))
            parts, close = [], []
            for k, (n, axis, rng) in enumerate(hips):
                pos = f"0 {sign * 0.09 * s:.4f} -0.05" if k == 0 else "0 0 0"
                parts.append(f'<body name="{bn(f"{side}_{n}_link")}" pos="{pos}">{inertial()}'
                             f'<joint name="{jn(f"{side}_{n}_joint")}" axis="{axis}" range="{rng}"/>')
                close.append("</body>")
            parts.append(geom([0, 0, 0, 0, 0, -0.4 * s], 0.05 * s))
            parts.append(f'<body name="{bn(f"{side}_knee_link")}" pos="0 0 {-0.4 * s:.4f}">{inertial()}'
                         f'<joint name="{jn(f"{side}_knee_joint")}" axis="0 1 0" range="0 2.5"/>'
                         f'{geom([0, 0, 0, 0, 0, -0.34 * s], 0.045 * s)}')
            close.append("</body>")
            c, sn = np.cos(self.foot_tilt), np.sin(self.foot_tilt)
            for k, (n, axis, rng) in enumerate(ankles):
                pos = f"0 0 {-0.4 * s:.4f}" if k == 0 else "0 0 0"
                last = k == len(ankles) - 1
                quat = f' quat="{np.cos(self.foot_tilt / 2):.7f} 0 {np.sin(self.foot_tilt / 2):.7f} 0"' if last and self.foot_tilt else ""
                ax = axis
                if last and self.foot_tilt:  # the axis in the pitched foot frame
                    w = np.array([float(v) for v in axis.split()])
                    ax = " ".join(f"{v:.6f}" for v in np.array([[c, 0, -sn], [0, 1, 0], [sn, 0, c]]) @ w)
                parts.append(f'<body name="{bn(f"{side}_{n}_link")}" pos="{pos}"{quat}>{inertial()}'
                             f'<joint name="{jn(f"{side}_{n}_joint")}" axis="{ax}" range="{rng}"/>')
                close.append("</body>")
            length = 0.15 if self.toe else 0.1
            if self.foot_geom == "capsule":
                parts.append(geom([0, 0, 0, length * s, 0, 0], 0.03 * s))
            elif self.foot_geom == "box":
                parts.append(f'<geom type="box" pos="{0.04 * s:.4f} 0 {-0.05 * s:.4f}" size="{0.09 * s:.4f} {0.04 * s:.4f} '
                             f'{0.01 * s:.4f}"/>')
            if self.toe:  # its plate's underside level with the sole's
                toe_z = (-0.03 if self.foot_geom == "capsule" else -0.06) + 0.005
                parts.append(f'<body name="{bn(f"{side}_toe_link")}" pos="{length * s:.4f} 0 {toe_z * s:.4f}">{inertial()}'
                             f'<joint name="{jn(f"{side}_toe_joint")}" axis="0 1 0" range="-0.5 0.8"/>'
                             f'<geom type="box" pos="{0.025 * s:.4f} 0 0" size="{0.025 * s:.4f} {0.03 * s:.4f} {0.005 * s:.4f}"/></body>')
            return "".join(parts) + "".join(reversed(close))

        waist_axes = ["0 0 1", "1 0 0", "0 1 0"]
        head_axes = ["0 0 1", "0 1 0"]
        body = [f'<body name="{bn("pelvis")}" pos="0 0 {0.9 * s:.4f}">{inertial()}']
        if self.floating:
            body.append('<freejoint name="floating_base"/>')
        body.append(geom([0, 0.09 * s, 0, 0, -0.09 * s, 0], 0.08 * s))
        if self.missing_mesh:
            body.append('<geom type="mesh" mesh="pelvis_mesh"/>')
        if self.legs:
            body += [leg("left", 1.0), leg("right", -1.0)]
        close = ["</body>"]
        for k in range(self.waist):
            z = 0.1 * s if k == 0 else 0.0
            body.append(f'<body name="{bn(f"waist_{k}_link")}" pos="0 0 {z:.4f}">{inertial()}'
                        f'<joint name="{jn(f"waist_{k}_joint")}" axis="{waist_axes[k]}" range="-0.6 0.6"/>')
            close.append("</body>")
        chest_z = 0.0 if self.waist else 0.1 * s
        body.append(f'<body name="{bn("torso_link")}" pos="0 0 {chest_z:.4f}">{inertial()}'
                    f'{geom([0, 0, 0.05 * s, 0, 0, 0.3 * s], 0.1 * s)}')
        close.append("</body>")
        body += [arm("left", 1.0), arm("right", -1.0)]
        head_parent_close = []
        for k in range(self.neck_above_arms):
            body.append(f'<body name="{bn(f"upper_torso_{k}_link")}" pos="0 0 {0.33 * s if k == 0 else 0:.4f}">{inertial()}'
                        f'<joint name="{jn(f"upper_torso_{k}_joint")}" axis="0 0 1" range="-1 1"/>')
            head_parent_close.append("</body>")
        zhead = (0.08 if self.neck_above_arms else 0.41) * s
        for k in range(self.head):
            body.append(f'<body name="{bn(f"head_{k}_link")}" pos="0 0 {zhead if k == 0 else 0.0:.4f}">{inertial()}'
                        f'<joint name="{jn(f"head_{k}_joint")}" axis="{head_axes[k]}" range="-1 1"/>')
            head_parent_close.append("</body>")
        if self.head:
            body.append(f'<geom type="sphere" pos="0 0 {0.1 * s:.4f}" size="{0.1 * s:.4f}"/>')
        else:
            body.append(f'<body name="{bn("head_link")}" pos="0 0 {zhead + 0.1 * s:.4f}">{inertial()}'
                        f'<geom type="sphere" size="{0.1 * s:.4f}"/></body>')
        body += head_parent_close
        body += list(reversed(close))
        asset = '<asset><mesh name="pelvis_mesh" file="missing_pelvis.stl"/></asset>' if self.missing_mesh else ""
        return (f'<mujoco model="{self.name()}"><compiler angle="radian"/>{asset}<worldbody>'
                f'<geom type="plane" size="2 2 0.1"/>{"".join(body)}</worldbody></mujoco>')
