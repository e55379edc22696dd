# VMC protocol (Virtual Motion Capture, OSC over UDP): the 22 Unity HumanBodyBones of the body,
# converted to right-handed Y up (plugins/retargetkit_vmc/convert.py). Rest: the T-pose, every local
# rotation identity (VRM-normalised avatars). Bones a sender leaves out have no length.
name: vmc
description: VMC protocol (Unity humanoid bones), 22 joints, m, Y-up, performer facing +Z
units: m
up: Y
forward: Z
joints: [Hips, Spine, Chest, UpperChest, Neck, Head,
         LeftShoulder, LeftUpperArm, LeftLowerArm, LeftHand, RightShoulder, RightUpperArm, RightLowerArm, RightHand,
         LeftUpperLeg, LeftLowerLeg, LeftFoot, LeftToes, RightUpperLeg, RightLowerLeg, RightFoot, RightToes]
spine_chain: [Spine, Chest, UpperChest]
roles:
  pelvis: Hips
  spine: Spine
  chest: UpperChest
  neck: Neck
  head: Head
  left_shoulder: LeftShoulder
  left_upper_arm: LeftUpperArm
  left_forearm: LeftLowerArm
  left_hand: LeftHand
  right_shoulder: RightShoulder
  right_upper_arm: RightUpperArm
  right_forearm: RightLowerArm
  right_hand: RightHand
  left_upper_leg: LeftUpperLeg
  left_lower_leg: LeftLowerLeg
  left_foot: LeftFoot
  left_toes: LeftToes
  right_upper_leg: RightUpperLeg
  right_lower_leg: RightLowerLeg
  right_foot: RightFoot
  right_toes: RightToes
end_effectors: {head: Head, left_hand: LeftHand, right_hand: RightHand, left_foot: LeftFoot, right_foot: RightFoot}
