# g1_upper robot bundle for retargetkit. Schema: retargetkit/robots/schema.py.
# Drafted by `retargetkit robot init g1_mocap_29dof.xml --name g1_upper --upper-body`: what it guessed is
# listed in ../README.md; check it with `retargetkit robot check` after any edit.
#
name: g1_upper
model: g1_upper.xml
license: BSD-3-Clause, from g1_mocap_29dof.xml's licence (LICENSE, kept in this package)
description: 'g1_upper: upper body drafted by `retargetkit robot init` from g1_mocap_29dof.xml: 3 waist,
  0 head and 2 x 7 arm hinges (17 in all) on a fixed base. Faces +x, left = +y, z up.'
height: 1.3347
base_body: pelvis
velocity_limits:
  default: 3.0
acceleration_limits:
  default: 15.0
home: {}
frames:                     # body + offset in the body frame (m)
  head: {body: torso_link, pos: [0.0, 0.0, 0.4]}
  left_hand: {body: left_wrist_yaw_link, pos: [0.046, 0.0, 0.0]}
  left_wrist: {body: left_wrist_pitch_link}
  left_elbow: {body: left_elbow_link}
  left_shoulder: {body: left_shoulder_pitch_link}
  right_hand: {body: right_wrist_yaw_link, pos: [0.046, 0.0, 0.0]}
  right_wrist: {body: right_wrist_pitch_link}
  right_elbow: {body: right_elbow_link}
  right_shoulder: {body: right_shoulder_pitch_link}
  torso: {body: torso_link, pos: [0.003956, 5.0e-06, 0.24778]}
  waist: {body: waist_yaw_link}
end_effectors:
  head: head
  left_hand: left_hand
  right_hand: right_hand
intermediate_skeleton:
  units: cm
  axes_from_robot: [[0, 1, 0], [0, 0, 1], [1, 0, 0]]   # BVH = M @ robot: Y up, facing +Z, robot's left = +X
  tpose:
    waist_yaw_joint: 0.0
    waist_roll_joint: 0.0
    waist_pitch_joint: 0.0
    left_shoulder_pitch_joint: 0.0006
    left_shoulder_roll_joint: 1.5555
    left_shoulder_yaw_joint: 0.0
    left_elbow_joint: 1.5708
    left_wrist_roll_joint: 0.0
    left_wrist_pitch_joint: 0.0
    left_wrist_yaw_joint: 0.0
    right_shoulder_pitch_joint: 0.0006
    right_shoulder_roll_joint: -1.5555
    right_shoulder_yaw_joint: 0.0
    right_elbow_joint: 1.5708
    right_wrist_roll_joint: 0.0
    right_wrist_pitch_joint: 0.0
    right_wrist_yaw_joint: 0.0
  joints:
    - {name: Root, offset: [0.0, 79.3, 0.0]}
    - {name: WaistYaw, parent: Root, offset: [0.0, 0.0, 0.0], robot_joint: waist_yaw_joint, axis: [0.0, 1.0, 0.0], sign: 1}
    - {name: WaistRoll, parent: WaistYaw, offset: [0.0, 4.4, -0.3963], robot_joint: waist_roll_joint, axis: [0.0, 0.0, 1.0], sign: 1}
    - {name: WaistPitch, parent: WaistRoll, offset: [0.0, 0.0, 0.0], robot_joint: waist_pitch_joint, axis: [1.0, 0.0, 0.0], sign: 1}
    - {name: Chest, parent: WaistPitch, offset: [0.0005, 24.778, 0.3956]}
    - {name: HeadEnd, parent: Chest, offset: [-0.0005, 15.222, -0.3956], end_effector: head}
    - {name: LeftShoulderPitch, parent: Chest, offset: [10.0215, 0.0, 0.0], robot_joint: left_shoulder_pitch_joint, axis: [0.961246, 0.275692, 0.000199], sign: 1}
    - {name: LeftShoulderRoll, parent: LeftShoulderPitch, offset: [4.034, -0.2819, -0.0001], robot_joint: left_shoulder_roll_joint, axis: [-2.6e-05, -0.000632, 1.0], sign: 1}
    - {name: LeftShoulderYaw, parent: LeftShoulderRoll, offset: [10.3283, 0.4667, 0.0006], robot_joint: left_shoulder_yaw_joint, axis: [-0.999884, 0.015237, -1.7e-05], sign: 1}
    - {name: LeftElbow, parent: LeftShoulderYaw, offset: [8.0508, -0.1237, 1.5784], robot_joint: left_elbow_joint, axis: [0.015237, 0.999884, 0.000632], sign: 1}
    - {name: LeftWristRoll, parent: LeftElbow, offset: [10.0017, 0.037, -0.9998], robot_joint: left_wrist_roll_joint, axis: [0.999884, -0.015237, 1.3e-05], sign: 1}
    - {name: LeftWristPitch, parent: LeftWristRoll, offset: [3.7996, -0.0579, 0.0], robot_joint: left_wrist_pitch_joint, axis: [0.015237, 0.999884, 0.000632], sign: 1}
    - {name: LeftWristYaw, parent: LeftWristPitch, offset: [4.5995, -0.0701, 0.0001], robot_joint: left_wrist_yaw_joint, axis: [-2.3e-05, -0.000632, 1.0], sign: 1}
    - {name: LeftHandEnd, parent: LeftWristYaw, offset: [4.5995, -0.0701, 0.0001], end_effector: left_hand}
    - {name: RightShoulderPitch, parent: Chest, offset: [-10.0215, 0.0, 0.0], robot_joint: right_shoulder_pitch_joint, axis: [0.961246, -0.275692, -0.000199], sign: 1}
    - {name: RightShoulderRoll, parent: RightShoulderPitch, offset: [-4.034, -0.2819, -0.0001], robot_joint: right_shoulder_roll_joint, axis: [2.6e-05, -0.000632, 1.0], sign: 1}
    - {name: RightShoulderYaw, parent: RightShoulderRoll, offset: [-10.3283, 0.4667, 0.0006], robot_joint: right_shoulder_yaw_joint, axis: [0.999884, 0.015237, -1.7e-05], sign: 1}
    - {name: RightElbow, parent: RightShoulderYaw, offset: [-8.0508, -0.1237, 1.5784], robot_joint: right_elbow_joint, axis: [0.015237, -0.999884, -0.000632], sign: 1}
    - {name: RightWristRoll, parent: RightElbow, offset: [-10.0017, 0.037, -0.9998], robot_joint: right_wrist_roll_joint, axis: [-0.999884, -0.015237, 1.3e-05], sign: 1}
    - {name: RightWristPitch, parent: RightWristRoll, offset: [-3.7996, -0.0579, 0.0], robot_joint: right_wrist_pitch_joint, axis: [0.015237, -0.999884, -0.000632], sign: 1}
    - {name: RightWristYaw, parent: RightWristPitch, offset: [-4.5995, -0.0701, 0.0001], robot_joint: right_wrist_yaw_joint, axis: [2.3e-05, -0.000632, 1.0], sign: 1}
    - {name: RightHandEnd, parent: RightWristYaw, offset: [-4.5995, -0.0701, 0.0001], end_effector: right_hand}
  roles:
    pelvis: Root
    chest: Chest
    spine: WaistYaw
    head: HeadEnd
    left_shoulder: LeftShoulderPitch
    left_upper_arm: LeftShoulderRoll
    left_forearm: LeftElbow
    left_hand: LeftWristPitch
    right_shoulder: RightShoulderPitch
    right_upper_arm: RightShoulderRoll
    right_forearm: RightElbow
    right_hand: RightWristPitch
