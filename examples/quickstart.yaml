# retargetkit quickstart: the shipped demo clip (mocopi skeleton, made by
# examples/make_demo.py) retargeted onto Torobo by the learned GAN retargeter
# (the bundle's pretrained mocopi model, picked for this mocopi input, refined at
# inference) next to both IK retargeters.
# Run:  retargetkit run examples/quickstart.yaml
# Then open out/quickstart/<retargeter>/contact_sheet.png or render.mp4.
source: {type: bvh, path: retargetkit/data/demo.bvh}
robot: torobo
retargeters:
  - {type: gan}          # robots/torobo/retargetkit_robot_torobo/models/gan_mocopi.safetensors (refine: false for the pure network)
  - {type: mink}
  - {type: placo}
sinks:
  - {type: files, dir: out/quickstart}
  - {type: mujoco, render: out/quickstart/render.mp4}
