# Robot motion set for GAN training: mink IK of the robot-source clips of the
# bandai2 split + smooth random joint motions. Usage:
#   retargetkit robot-data examples/gan/robot_data.yaml
robot: torobo
out: runs/robot_data/torobo
human_dir: ../shared/data/human/bandai2
profile: bandai
ik:
  enabled: true
  retargeter: mink
  config: {iterations: 4}
random:
  clips: 60          # 60 x 8 s x 30 fps = 14.4k frames (IK gives about 45k)
  seconds: 8.0
  fps: 30.0
  seed: 0
  velocity_scale: 0.5
  margin: 0.05
