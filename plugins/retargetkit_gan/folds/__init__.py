"""The family k-fold protocol of the gan retargeter (docs/evaluation.md, "The family k-fold protocol").

* :mod:`.families`: the family table ``splits/families.json`` (motion content -> family, the folds,
  the external clips and their families), read and checked;
* :mod:`.splits`: one split file per fold (whole families held out) and the ``all`` split, made with
  :func:`retargetkit.evaluation.splits.content_split` (``python -m retargetkit_gan.folds.splits``);
* :mod:`.config`: the protocol file (``examples/gan/folds.yaml``);
* :mod:`.runner`: ``retargetkit gan-folds``: per fold robot data, training, evaluation, each stage
  skipped once done, then :mod:`.report` (every fold, the mean and the worst).
"""

#: the stages of ``retargetkit gan-folds``, in order
STAGES = ("robot-data", "train", "eval", "report")
