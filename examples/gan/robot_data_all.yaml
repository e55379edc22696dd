# Robot motion set for the all-contents model (examples/gan/train_all.yaml): mink IK of the
# robot-source clips of splits/folds/all.json (bandai2 + bandai1, every content) + smooth random
# joint motions. Usage:
#   retargetkit robot-data examples/gan/robot_data_all.yaml
robot: torobo
out: runs/robot_data/torobo_all
human_dir: [../shared/data/human/bandai2, ../shared/data/human/bandai1]
profile: bandai
split: plugins/retargetkit_gan/splits/folds/all.json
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
