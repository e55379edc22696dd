# Sony mocopi: 27 bones (ids 0..26), as streamed over UDP and written to BVH by the app.
name: mocopi
description: Sony mocopi, 27 joints, Y-up, performer facing +Z
units: cm
up: Y
forward: Z
# the rest pose is the T-pose (no tpose: table needed); the solver keeps every forearm untwisted and
# turns the hand about it instead
forearm_twist: hand
joints: [root, torso_1, torso_2, torso_3, torso_4, torso_5, torso_6, torso_7, neck_1, neck_2, head,
         l_shoulder, l_up_arm, l_low_arm, l_hand, r_shoulder, r_up_arm, r_low_arm, r_hand,
         l_up_leg, l_low_leg, l_foot, l_toes, r_up_leg, r_low_leg, r_foot, r_toes]
spine_chain: [torso_1, torso_2, torso_3, torso_4, torso_5, torso_6, torso_7]
roles:
  pelvis: root
  spine: torso_1
  chest: torso_7
  neck: neck_1
  head: head
  left_shoulder: l_shoulder
  left_upper_arm: l_up_arm
  left_forearm: l_low_arm
  left_hand: l_hand
  right_shoulder: r_shoulder
  right_upper_arm: r_up_arm
  right_forearm: r_low_arm
  right_hand: r_hand
  left_upper_leg: l_up_leg
  left_lower_leg: l_low_leg
  left_foot: l_foot
  left_toes: l_toes
  right_upper_leg: r_up_leg
  right_lower_leg: r_low_leg
  right_foot: r_foot
  right_toes: r_toes
end_effectors: {head: head, left_hand: l_hand, right_hand: r_hand, left_foot: l_foot, right_foot: r_foot}
