"""A small floating-base robot bundle for tests: a free joint on the pelvis, two 3-hinge legs, a
waist, two 2-hinge arms and a head; its intermediate skeleton computed from the model at the
T-pose (q = 0: arms straight out sideways). The pelvis's reference orientation (the body's quat,
MuJoCo ``qpos0``) is turned 90 degrees about z and its children turned back, so that the rest pose
faces +x while ``R0`` is not the identity."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

#: BVH = M @ robot: robot y (left) -> BVH x, z (up) -> y, x (forward) -> z
AXES_FROM_ROBOT = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
PELVIS_Z = 0.9
#: the pelvis's reference quaternion (w, x, y, z): 90 degrees about z
PELVIS_QUAT = (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))
BACK = (PELVIS_QUAT[0], 0.0, 0.0, -PELVIS_QUAT[3])  # the pelvis's children turned back to world axes

# body, parent, offset from the parent in world axes at the rest pose (m), hinge (name, world axis, range) or None
BODIES = [
    ("left_hip_link", "pelvis", (0.0, 0.1, -0.05), ("left_hip_pitch_joint", (0, 1, 0), (-2.0, 2.0))),
    ("left_knee_link", "left_hip_link", (0.0, 0.0, -0.4), ("left_knee_joint", (0, 1, 0), (0.0, 2.5))),
    ("left_ankle_link", "left_knee_link", (0.0, 0.0, -0.4), ("left_ankle_joint", (0, 1, 0), (-1.0, 1.0))),
    ("right_hip_link", "pelvis", (0.0, -0.1, -0.05), ("right_hip_pitch_joint", (0, 1, 0), (-2.0, 2.0))),
    ("right_knee_link", "right_hip_link", (0.0, 0.0, -0.4), ("right_knee_joint", (0, 1, 0), (0.0, 2.5))),
    ("right_ankle_link", "right_knee_link", (0.0, 0.0, -0.4), ("right_ankle_joint", (0, 1, 0), (-1.0, 1.0))),
    ("torso_link", "pelvis", (0.0, 0.0, 0.1), ("waist_yaw_joint", (0, 0, 1), (-1.0, 1.0))),
    ("left_shoulder_link", "torso_link", (0.0, 0.2, 0.3), ("left_shoulder_roll_joint", (1, 0, 0), (-1.5, 1.5))),
    ("left_elbow_link", "left_shoulder_link", (0.0, 0.25, 0.0), ("left_elbow_joint", (0, 0, 1), (-2.0, 2.0))),
    ("left_hand_link", "left_elbow_link", (0.0, 0.25, 0.0), None),
    ("right_shoulder_link", "torso_link", (0.0, -0.2, 0.3), ("right_shoulder_roll_joint", (1, 0, 0), (-1.5, 1.5))),
    ("right_elbow_link", "right_shoulder_link", (0.0, -0.25, 0.0), ("right_elbow_joint", (0, 0, 1), (-2.0, 2.0))),
    ("right_hand_link", "right_elbow_link", (0.0, -0.25, 0.0), None),
    ("head_link", "torso_link", (0.0, 0.0, 0.45), ("head_yaw_joint", (0, 0, 1), (-1.0, 1.0))),
]
# frame: body, offset in the body (m); the bodies below the pelvis keep world axes at rest
FRAMES = {
    "pelvis": ("pelvis", (0.0, 0.0, 0.0)), "waist": ("torso_link", (0.0, 0.0, 0.0)),
    "torso": ("torso_link", (0.0, 0.0, 0.2)), "left_hip": ("left_hip_link", (0.0, 0.0, 0.0)),
    "right_hip": ("right_hip_link", (0.0, 0.0, 0.0)),
    "head": ("head_link", (0.0, 0.0, 0.15)), "left_shoulder": ("left_shoulder_link", (0.0, 0.0, 0.0)),
    "right_shoulder": ("right_shoulder_link", (0.0, 0.0, 0.0)), "left_elbow": ("left_elbow_link", (0.0, 0.0, 0.0)),
    "right_elbow": ("right_elbow_link", (0.0, 0.0, 0.0)), "left_hand": ("left_hand_link", (0.0, 0.0, 0.0)),
    "right_hand": ("right_hand_link", (0.0, 0.0, 0.0)), "left_knee": ("left_knee_link", (0.0, 0.0, 0.0)),
    "right_knee": ("right_knee_link", (0.0, 0.0, 0.0)), "left_ankle": ("left_ankle_link", (0.0, 0.0, 0.0)),
    "right_ankle": ("right_ankle_link", (0.0, 0.0, 0.0)), "left_foot": ("left_ankle_link", (0.03, 0.0, -0.05)),
    "right_foot": ("right_ankle_link", (0.03, 0.0, -0.05)),
}
SKELETON_NAMES = {  # body -> skeleton joint name
    "pelvis": "Pelvis", "left_hip_link": "LeftHip", "left_knee_link": "LeftKnee", "left_ankle_link": "LeftAnkle",
    "right_hip_link": "RightHip", "right_knee_link": "RightKnee", "right_ankle_link": "RightAnkle",
    "torso_link": "Waist", "left_shoulder_link": "LeftShoulder", "left_elbow_link": "LeftElbow",
    "left_hand_link": "LeftHand", "right_shoulder_link": "RightShoulder", "right_elbow_link": "RightElbow",
    "right_hand_link": "RightHand", "head_link": "Neck",
}
END_SITES = {"head": ("Head", "Neck"), "left_foot": ("LeftFoot", "LeftAnkle"), "right_foot": ("RightFoot", "RightAnkle")}


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in v)


def _rotate_back(v) -> np.ndarray:
    """A world-axes vector in the pelvis's reference frame (turned 90 degrees about z)."""
    x, y, z = v
    return np.array([y, -x, z])


def mjcf() -> str:
    """The model: the pelvis with a free joint, every other body in world axes at rest."""
    inertial = '<inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>'
    children: dict[str, list[str]] = {}
    for body, parent, _, _ in BODIES:
        children.setdefault(parent, []).append(body)
    spec = {b: (p, off, hinge) for b, p, off, hinge in BODIES}

    def body_xml(name: str) -> str:
        parent, off, hinge = spec[name]
        if parent == "pelvis":
            head = f'<body name="{name}" pos="{_fmt(_rotate_back(off))}" quat="{_fmt(BACK)}">'
        else:
            head = f'<body name="{name}" pos="{_fmt(off)}">'
        joint = "" if hinge is None else (f'<joint name="{hinge[0]}" axis="{_fmt(hinge[1])}" '
                                          f'range="{hinge[2][0]} {hinge[2][1]}"/>')
        geom = '<geom type="sphere" size="0.02"/>'
        return head + inertial + joint + geom + "".join(body_xml(c) for c in children.get(name, [])) + "</body>"

    pelvis = (f'<body name="pelvis" pos="0 0 {PELVIS_Z}" quat="{_fmt(PELVIS_QUAT)}">{inertial}'
              '<freejoint name="floating_base"/><geom type="sphere" size="0.05"/>'
              + "".join(body_xml(c) for c in children["pelvis"]) + "</body>")
    return (f'<mujoco model="floater"><compiler angle="radian"/><worldbody>{pelvis}</worldbody>'
            '<contact><exclude body1="pelvis" body2="torso_link"/></contact></mujoco>')


def _intermediate(model_path: Path) -> dict:
    """The intermediate skeleton from the model at q = 0: one joint per body (hinge bodies drive
    their hinge), end sites for the head and the feet; offsets in BVH cm."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(model_path))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    M = AXES_FROM_ROBOT

    def world(body: str) -> np.ndarray:
        return data.xpos[model.body(body).id].copy()

    def frame_world(frame: str) -> np.ndarray:
        body, pos = FRAMES[frame]
        b = model.body(body).id
        return data.xpos[b] + data.xmat[b].reshape(3, 3) @ np.asarray(pos)

    joints = [{"name": "Pelvis", "offset": (100 * M @ world("pelvis")).tolist()}]
    for body, parent, _, hinge in BODIES:
        j = {"name": SKELETON_NAMES[body], "parent": SKELETON_NAMES[parent],
             "offset": (100 * M @ (world(body) - world(parent))).tolist()}
        if hinge is not None:
            axis = data.xaxis[model.joint(hinge[0]).id]
            j.update(robot_joint=hinge[0], axis=(M @ axis / np.linalg.norm(axis)).tolist())
        if body in ("left_hand_link", "right_hand_link"):
            j["end_effector"] = body.replace("_link", "")
        joints.append(j)
    for role, (name, parent) in END_SITES.items():
        parent_body = next(b for b, n in SKELETON_NAMES.items() if n == parent)
        joints.append({"name": name, "parent": parent, "end_effector": role,
                       "offset": (100 * M @ (frame_world(role) - world(parent_body))).tolist()})
    roles = {"pelvis": "Pelvis", "spine": "Waist", "neck": "Neck", "head": "Head",
             "left_shoulder": "LeftShoulder", "right_shoulder": "RightShoulder", "left_forearm": "LeftElbow",
             "right_forearm": "RightElbow", "left_hand": "LeftHand", "right_hand": "RightHand",
             "left_upper_leg": "LeftHip", "right_upper_leg": "RightHip", "left_lower_leg": "LeftKnee",
             "right_lower_leg": "RightKnee", "left_foot": "LeftAnkle", "right_foot": "RightAnkle"}
    return {"units": "cm", "axes_from_robot": M.tolist(), "tpose": {}, "joints": joints, "roles": roles}


def write_floating_bundle(folder: Path) -> Path:
    """The bundle ``floater`` in ``folder`` (created); returns its ``robot.yaml``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "floater.xml").write_text(mjcf())
    y = {
        "name": "floater", "model": "floater.xml", "height": 1.55, "base_body": "pelvis", "base": "floating",
        "feet": {"left": {"frame": "left_foot", "size": [0.2, 0.08]},
                 "right": {"frame": "right_foot", "size": [0.2, 0.08]}},
        "legs": {"left": ["left_hip_pitch_joint", "left_knee_joint", "left_ankle_joint"],
                 "right": ["right_hip_pitch_joint", "right_knee_joint", "right_ankle_joint"]},
        "frames": {k: {"body": b, "pos": list(p)} for k, (b, p) in FRAMES.items()},
        "end_effectors": {"head": "head", "left_hand": "left_hand", "right_hand": "right_hand",
                          "left_foot": "left_foot", "right_foot": "right_foot"},
        "intermediate_skeleton": _intermediate(folder / "floater.xml"),
    }
    path = folder / "robot.yaml"
    path.write_text(yaml.safe_dump(y, sort_keys=False))
    return path


def moving_trajectory(robot, frames: int = 40, fps: float = 50.0, seed: int = 0):
    """A trajectory of ``robot`` whose root walks forward, bobs and turns (yaw ~1 rad, some roll and
    pitch) while every joint moves smoothly inside its range."""
    from retargetkit.kinematics import rotations as rot
    from retargetkit.trajectory import JointTrajectory

    t = np.arange(frames) / fps
    rng = np.random.default_rng(seed)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    mid, amp = (lo + hi) / 2, (hi - lo) / 2 * 0.8
    phase = rng.uniform(0, 2 * np.pi, robot.n_joints)
    q = mid + amp * np.sin(2 * np.pi * 0.7 * t[:, None] + phase)
    root_pos = np.stack([0.8 * t, 0.1 * np.sin(3 * t), PELVIS_Z + 0.05 * np.sin(5 * t)], axis=1)
    yaw = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.pi / 2 + 1.2 * t)
    tilt = rot.from_axis_angle(np.array([1.0, 0.0, 0.0]), 0.3 * np.sin(4 * t))
    pitch = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), 0.2 * np.sin(2 * t))
    root_quat = rot.multiply(yaw, rot.multiply(tilt, pitch))
    return JointTrajectory(robot.joint_names, t, q, root_pos=root_pos, root_quat=root_quat)
