# The whole-body gan on the Unitree G1 (issue 21, docs/gan.md "The whole body"): the human's legs
# and the robot's floating base in both domains (model.body: whole), the pelvis's travel and turn
# as root channels (model.root: velocity, loss.root), the feet as end effectors. Trained on
# splits/whole_body.json: the gestures family and the running gaits (dash, run) never seen, for
# the held-out scoring next to mink's whole body. Usage:
#   retargetkit robot-data examples/gan/robot_data_g1_whole.yaml   # once (mink's whole body)
#   retargetkit train examples/gan/train_g1_whole.yaml [--resume]  # resumable from its checkpoint
name: g1_whole
run_dir: runs/gan/g1_whole
robot: g1
human:
  dir: [../shared/data/human/bandai2, ../shared/data/human/bandai1]
  profile: bandai
  split: plugins/retargetkit_gan/splits/whole_body.json
  augment: {mirror: true, time_scale: [0.8, 1.25]}
robot_data: runs/robot_data/g1_whole
cache_dir: runs/cache
model:
  window: 64
  kernel: 15
  pools: [pair, pair, collapse]
  body: whole            # legs and feet in both domains, a floating base
  root: velocity         # the pelvis's velocity and turn in its heading frame (retargetkit_gan/root.py)
  fps: 30.0
loss:
  rec1: 5.0
  rec2: 2000.0
  rec3: 1000.0
  ltc: 5.0
  adv: 3.5
  ee: 225.0
  limb: 200.0            # head, hands and feet, each from its limb base / limb length
  ee_velocity: per_frame
  ee_normalise: chain
  rec3_on_retargeted: true
  limits: 100.0
  cycle: 2000.0
  orient: 20.0
  root: 20.0             # x_hr's pelvis velocity per leg length and turn rate vs x_h's (and x_rh vs x_r)
train:
  steps: 2000           # about 1 h beside another training on the 2-core dev machine (resume to go on)
  batch: 32
  lr: 2.0e-4
  lr_decay_start: 0.6
  lr_final: 0.1
  betas: [0.9, 0.999]
  seed: 0
  reverse_p: 0.5
  history: 50
  threads: 1
  device: auto
  ema: 0.998
validate:
  every: 250
  clips: 20
checkpoint:
  every: 250
  keep: 3
log:
  every: 25
