# Bandai Namco Research Motion Dataset (1 and 2): 21 joints below a fixed joint_Root, Y-up.
name: bandai
description: Bandai Namco Research motion dataset, 22 joints incl. joint_Root, Y-up, performer facing +Z
units: cm
up: Y
forward: Z
joints: [joint_Root, Hips, Spine, Chest, Neck, Head, Shoulder_L, UpperArm_L, LowerArm_L, Hand_L,
         Shoulder_R, UpperArm_R, LowerArm_R, Hand_R, UpperLeg_L, LowerLeg_L, Foot_L, Toes_L,
         UpperLeg_R, LowerLeg_R, Foot_R, Toes_R]
spine_chain: [Spine, Chest]
roles:
  pelvis: Hips
  spine: Spine
  chest: Chest
  neck: Neck
  head: Head
  left_shoulder: Shoulder_L
  left_upper_arm: UpperArm_L
  left_forearm: LowerArm_L
  left_hand: Hand_L
  right_shoulder: Shoulder_R
  right_upper_arm: UpperArm_R
  right_forearm: LowerArm_R
  right_hand: Hand_R
  left_upper_leg: UpperLeg_L
  left_lower_leg: LowerLeg_L
  left_foot: Foot_L
  left_toes: Toes_L
  right_upper_leg: UpperLeg_R
  right_lower_leg: LowerLeg_R
  right_foot: Foot_R
  right_toes: Toes_R
end_effectors: {head: Head, left_hand: Hand_L, right_hand: Hand_R, left_foot: Foot_L, right_foot: Foot_R}
