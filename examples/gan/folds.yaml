# The gan's family k-fold protocol (docs/evaluation.md, "The family k-fold protocol"): per fold of
# plugins/retargetkit_gan/splits/families.json (gestures, arms, locomotion, trunk_strike: each holds
# out whole motion families), robot data and a training without any clip of the held-out families,
# then the model next to mink on the fold's in-distribution 'test', its 'unseen' (held-out) contents
# and the external rigs; a report of every fold, the mean and the worst. One resumable command:
#   retargetkit gan-folds examples/gan/folds.yaml [--fold NAME ...] [--stage robot-data|train|eval|report ...]
#     [--set training.overrides.train.steps=20] [--set evaluation.clips=5]
# Outputs: runs/gan/folds/<fold>/ (robot_data/, the training run, eval.json, the effective recipes,
# stages/*.json) and runs/gan/folds/summary.json, summary.md.
name: gan_folds
run_root: runs/gan/folds
splits: plugins/retargetkit_gan/splits/folds    # <fold>.json: python -m retargetkit_gan.folds.splits
folds: null              # every fold of the family table; or e.g. [gestures, arms]; 'all' = every content
training:
  recipe: examples/gan/train_content.yaml       # hyper-parameters; split, run_dir, robot_data set per fold
  overrides: {}          # merged over the recipe, e.g. {train.steps: 20} or {train: {device: cuda}}
robot_data:
  recipe: examples/gan/robot_data_content.yaml  # split and out set per fold
  overrides: {}          # e.g. {random.clips: 4, ik.max_clips: 3}
evaluation:
  lists: [test, unseen, unseen_external, external]   # empty lists of a fold are skipped
  clips: 20              # per list, spread evenly over the sorted names (null: all)
  external_dir: ../shared/data/human/external
  checkpoint: model.safetensors                 # of <run_root>/<fold>/, given to the gan
  retargeters:
    - {type: gan}
    - {type: mink}
  baseline: mink         # the ratios (hands, jerk) are the gan's over this retargeter's
