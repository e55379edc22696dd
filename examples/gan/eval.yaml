# The GAN next to both IK retargeters on the 101 held-out Bandai test clips (the paper's Table I layout):
# the split's 'test' list = 'eval' minus the 20 clips the trainer validates on (and picks best.safetensors by).
# Run:  retargetkit eval examples/gan/eval.yaml [--json] [--out out/eval.json]
#         [--set retargeters[0].checkpoint=runs/gan/torobo_bandai2/model.safetensors]
#         [--human-dir DIR]       # every *.bvh of DIR instead of the split
# Paths are relative to the current directory (the repository root), or to this file. See docs/evaluation.md.
name: gan_vs_ik
robot: torobo
human:
  dir: ../shared/data/human/bandai2
  profile: bandai
  split: plugins/retargetkit_gan/splits/bandai2.json   # never used for training: the 'eval' list
  subset: test           # 'eval' for all 121 held-out clips
  clips: null            # all of them; N: that many spread evenly over the sorted names
retargeters:
  - {type: gan}          # the bundle's shipped model (models/gan.safetensors); or checkpoint: runs/gan/<run>/model.safetensors
  # - {type: gan, name: gan_baseline, checkpoint: runs/gan/torobo_bandai2_baseline/model.safetensors}
  - {type: mink}
  - {type: placo}
