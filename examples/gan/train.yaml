# Train the GAN retargeter (human upper body <-> Torobo). Usage:
#   retargetkit robot-data examples/gan/robot_data.yaml     # once: the robot motion set
#   retargetkit train examples/gan/train.yaml [--resume] [--set train.steps=1000]
# Paths are relative to the current directory (the repository root), or to this file.
# The paper's weights plus the limb-relative end-effector term, a joint-limit hinge and a direct
# cycle term through the executable robot motion (docs/gan.md).
name: torobo_bandai2
run_dir: runs/gan/torobo_bandai2
robot: torobo
human:
  dir: ../shared/data/human/bandai2
  profile: bandai
  split: null            # default: plugins/retargetkit_gan/splits/bandai2.json
robot_data: runs/robot_data/torobo
cache_dir: runs/cache
model:
  window: 64
  kernel: 15
  pools: [pair, pair, collapse]
  root: none             # fixed-base robot: no root channels
  fps: 30.0
loss:
  rec1: 5.0
  rec2: 2000.0
  rec3: 1000.0
  ltc: 5.0
  adv: 3.5
  ee: 225.0
  limb: 200.0            # limb-relative end-effector position consistency (not in the paper)
  ee_velocity: per_frame # displacement per frame ...
  ee_normalise: chain    # ... divided by each end effector's limb length
  rec3_on_retargeted: true  # f_r consistency on x_hr too (the robot executes x_hr; paper: x_rr only)
  limits: 100.0          # joint-limit hinge on the twist angles of x_hr and x_rr (not in the paper)
  cycle: 2000.0          # h -> r (executable) -> h position cycle, trained directly (not in the paper)
train:
  steps: 7000             # the shipped model's budget (about 1.7 h on one core of the 2-core dev machine)
  batch: 32              # windows per domain
  lr: 2.0e-4
  lr_decay_start: 0.6     # from 60 % of the steps, linear down to ...
  lr_final: 0.1           # ... 0.1 x lr at the last step
  betas: [0.9, 0.999]
  seed: 0
  reverse_p: 0.5
  history: 50
  threads: 1             # 1: on a shared, busy CPU two OpenMP threads spin-wait (7x the CPU per step measured)
  device: auto
  ema: 0.998              # validation and the exported models use an exponential moving average of G's weights
validate:
  every: 500
  clips: 20
checkpoint:
  every: 500
  keep: 3
log:
  every: 25
