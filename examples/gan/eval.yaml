# The GAN next to both IK retargeters on 20 held-out Bandai clips (the paper's Table I layout).
# Run:  retargetkit eval examples/gan/eval.yaml [--json] [--out out/eval.json]
#         [--set retargeters[0].checkpoint=runs/gan/torobo_bandai2_v1/best.safetensors]
#         [--human-dir DIR]       # every *.bvh of DIR instead of the split
# Paths are relative to the current directory (the repository root), or to this file. See docs/evaluation.md.
name: gan_vs_ik
robot: torobo
human:
  dir: ../shared/data/human/bandai2
  profile: bandai
  split: plugins/retargetkit_gan/splits/bandai2.json   # never used for training: the 'eval' list
  subset: eval
  clips: 20              # spread evenly over the sorted names (the trainer's validation clips)
retargeters:
  - {type: gan, checkpoint: runs/gan/torobo_bandai2/best.safetensors}
  - {type: mink}
  - {type: placo}
