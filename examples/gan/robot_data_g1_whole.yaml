# Robot motion set for the whole-body gan on the G1 (examples/gan/train_g1_whole.yaml): mink's
# whole-body IK (floating base, legs, planted feet) of the robot-source clips of
# splits/whole_body.json, with each clip's root pose. No random joint motions: a random leg on a
# floating base is not a motion the robot could make. Usage:
#   retargetkit robot-data examples/gan/robot_data_g1_whole.yaml     # resumes; about 10 min here
robot: g1
out: runs/robot_data/g1_whole
human_dir: [../shared/data/human/bandai2, ../shared/data/human/bandai1]
profile: bandai
split: plugins/retargetkit_gan/splits/whole_body.json
ik:
  enabled: true
  retargeter: mink
  config: {}
random:
  clips: 0
