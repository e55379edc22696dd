# The live path: retargeters on the real mocopi recording chair.bvh (34.8 s, 60 fps; never trained
# on: the mocopi model trains on jump.bvh only). The gan without checkpoint: takes the bundle's
# mocopi model for this mocopi input. Run:
#   retargetkit eval examples/gan/eval_mocopi.yaml [--out out/eval_mocopi.json]
#   retargetkit eval examples/gan/eval_mocopi.yaml --human-dir retargetkit/data   # the quickstart demo clip
name: gan_vs_ik_mocopi
robot: torobo
human:
  dir: ../shared/data/human/mocopi
  profile: mocopi
  names: [chair.bvh]
retargeters:
  - {type: gan}                      # the bundle's model for mocopi input, refined
  - {type: gan, name: gan_pure, refine: false}
  - {type: mink}
  - {type: placo}
