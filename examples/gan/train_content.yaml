# Train the GAN retargeter on the leave-content-out split (docs/evaluation.md): bandai2 + bandai1
# clips of the seen motion contents, mirrored and time-scaled; the 'unseen' contents (bye, byebye,
# respond, slash, wave-both-hands) are never trained on and are what the model is judged by. Usage:
#   retargetkit robot-data examples/gan/robot_data_content.yaml   # once: robot data without unseen contents
#   retargetkit train examples/gan/train_content.yaml [--resume]
#   retargetkit eval examples/gan/eval_content.yaml --set retargeters[0].checkpoint=runs/gan/torobo_bandai_content/model.safetensors
name: torobo_bandai_content
run_dir: runs/gan/torobo_bandai_content
robot: torobo
human:
  dir: [../shared/data/human/bandai2, ../shared/data/human/bandai1]
  profile: bandai
  split: plugins/retargetkit_gan/splits/bandai_content.json
  augment: {mirror: true, time_scale: [0.8, 1.25]}
robot_data: runs/robot_data/torobo_content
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
  orient: 20.0           # hand orientation against the profile's T-pose (not in the paper; issue 21): at 600 steps
                         # the network's hands 43/42 -> 33/30 deg off on the test list, cycle unchanged. The
                         # leave-content-out models predate it (orient: 0 reproduces them)
train:
  steps: 4500            # two runs side by side on the 2-core dev machine: about 1.7 h each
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
