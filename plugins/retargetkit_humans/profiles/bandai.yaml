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
# World rotation (w, x, y, z) of each joint at the T-pose (facing +Z, arms sideways, palms down,
# feet flat; joints not listed, the left arm, rest in it): the files rest with every bone along +-X,
# so the rest pose is not a T-pose. Trunk, arms and legs: the axis permutations found from standing
# frames (the GAN's rest rotations C_j; the same on every clip checked). Clavicles, feet and toes:
# their mean over the first (standing) frame of 60 (feet: 51) clips; the clavicles sit 16-17 degrees
# back from the nearest axis permutation (spread 5 degrees), as in a relaxed T-pose. Hands: the
# permutation turned 5.2 (left) / 5.8 (right) degrees about the forearm, the hands' median twist
# over 2,000 frames (10-90 % range: 10 and 4 degrees): Bandai keeps the twist in the forearm.
tpose:
  Hips: [0.70710678, 0, 0, 0.70710678]
  Spine: [0.5, 0.5, 0.5, 0.5]
  Chest: [0.5, 0.5, 0.5, 0.5]
  Neck: [0.5, 0.5, 0.5, 0.5]
  Head: [0.5, 0.5, 0.5, 0.5]
  Shoulder_L: [0.989, -0.004, 0.1454, -0.0278]
  Hand_L: [0.99897, 0.04536, 0, 0]
  Shoulder_R: [0.0065, 0.9906, 0.0607, 0.122]
  UpperArm_R: [0, 1, 0, 0]
  LowerArm_R: [0, 1, 0, 0]
  Hand_R: [-0.05059, 0.99872, 0, 0]
  UpperLeg_L: [0.70710678, 0, 0, -0.70710678]
  LowerLeg_L: [0.70710678, 0, 0, -0.70710678]
  Foot_L: [0.659, -0.3275, -0.2678, -0.6219]
  Toes_L: [0.6161, -0.41, -0.3569, -0.57]
  UpperLeg_R: [0, 0.70710678, 0.70710678, 0]
  LowerLeg_R: [0, 0.70710678, 0.70710678, 0]
  Foot_R: [0.3261, 0.6778, 0.6149, -0.2371]
  Toes_R: [0.4113, 0.6353, 0.5624, -0.333]
