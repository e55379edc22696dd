# A held-out Bandai clip retargeted by the GAN (trained with examples/gan/train.yaml) next to mink.
# Run:  retargetkit run examples/gan/pipeline.yaml [--set retargeters[0].checkpoint=runs/gan/torobo_bandai2/best.safetensors]
source: {type: bvh, path: ../shared/data/human/bandai2/dataset-2_wave-both-hands_normal_006.bvh, profile: bandai}
robot: torobo
retargeters:
  - {type: gan, checkpoint: runs/gan/torobo_bandai2/model.safetensors}
  - {type: mink}
sinks:
  - {type: files, dir: out/gan_demo}
