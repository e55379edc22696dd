# The whole-body gan on the G1 next to mink's whole body (issue 21): the held-out clips of
# splits/whole_body.json ('unseen': the gestures family and the running gaits, never trained on;
# 'test': seen contents, clips never trained on), scored with the whole-body metrics (foot sliding,
# floating soles, ground penetration) and the limb-relative hands. Run:
#   retargetkit eval examples/gan/eval_g1_whole.yaml [--set human.clips=10] [--json --out F]
name: gan_whole_vs_mink
robot: g1
human:
  dir: [../shared/data/human/bandai2, ../shared/data/human/bandai1]
  profile: bandai
  split: plugins/retargetkit_gan/splits/whole_body.json
  subsets: [test, unseen]
  clips: 10              # per list, spread evenly over the sorted names (null: all)
retargeters:
  - {type: gan}          # the bundle's shipped model (your own run: checkpoint: runs/gan/g1_whole/model.safetensors)
  - {type: mink}
