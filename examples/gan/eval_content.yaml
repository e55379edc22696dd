# The generalisation protocol: retargeters on the leave-content-out split's in-distribution 'test'
# clips (contents the model was trained on, clips it never saw) next to its 'unseen' clips (motion
# contents never trained on: bye, byebye, respond, slash, wave-both-hands). Run:
#   retargetkit eval examples/gan/eval_content.yaml [--json] [--out out/eval_content.json]
#     [--set retargeters[0].checkpoint=runs/gan/torobo_bandai_content/model.safetensors]
# See docs/evaluation.md.
name: gan_vs_ik_content
robot: torobo
human:
  dir: [../shared/data/human/bandai2, ../shared/data/human/bandai1]
  profile: bandai
  split: plugins/retargetkit_gan/splits/bandai_content.json
  subsets: [test, unseen]
  clips: null            # all of each list; N: that many of each, spread evenly over the sorted names
retargeters:
  - {type: gan}
  - {type: mink}
  - {type: placo}
