"""Evaluation: metrics of a retargeted motion, limb-relative errors, splits, ``retargetkit eval`` and the report.

The eval runner's names (``run_evaluation``, ``load_eval``, ``format_table``, ...) import from here,
lazily, so importing ``retargetkit.evaluation.metrics`` does not load the eval runner.
"""

import importlib
from typing import Any


def __getattr__(name: str) -> Any:
    if name.startswith("__"):
        raise AttributeError(name)
    runner = importlib.import_module("retargetkit.evaluation.runner")
    try:
        return getattr(runner, name)
    except AttributeError:
        raise AttributeError(f"module 'retargetkit.evaluation' has no attribute {name!r}") from None
