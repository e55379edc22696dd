# retargetkit quickstart: the shipped demo clip (mocopi skeleton, made by
# examples/make_demo.py) retargeted onto Torobo by the learned GAN retargeter
# (the bundle's pretrained model, trained on Bandai clips; the mocopi input goes
# through the human-skeleton adapter) next to both IK retargeters.
# Run:  retargetkit run examples/quickstart.yaml
# Then open out/quickstart/<retargeter>/contact_sheet.png or render.mp4.
source: {type: bvh, path: examples/data/demo.bvh}
robot: torobo
retargeters:
  - {type: gan}          # robots/torobo/retargetkit_robot_torobo/models/gan.safetensors
  - {type: mink}
  - {type: placo}
sinks:
  - {type: files, dir: out/quickstart}
  - {type: mujoco, render: out/quickstart/render.mp4}
