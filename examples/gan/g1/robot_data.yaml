# Robot motion set for the upper-body Unitree G1 (g1_upper) leave-content-out model (the Torobo recipe, examples/gan/robot_data_content.yaml): mink IK of the robot-source clips of
# splits/bandai_content.json (bandai2 + bandai1, no clip of an unseen content) + smooth random
# joint motions. Usage:
#   retargetkit robot-data examples/gan/g1/robot_data.yaml
robot: g1_upper
out: runs/robot_data/g1_content
human_dir: [../shared/data/human/bandai2, ../shared/data/human/bandai1]
profile: bandai
split: plugins/retargetkit_gan/splits/bandai_content.json
ik:
  enabled: true
  retargeter: mink
  config: {iterations: 4}
random:
  clips: 60
  seconds: 8.0
  fps: 30.0
  seed: 0
  velocity_scale: 0.5
  margin: 0.05
