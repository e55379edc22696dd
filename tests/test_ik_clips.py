"""mink and placo over real bandai2 clips: limits, NaN, and agreement with each other.

The default run takes 5 clips; `pytest -m slow` runs the 50 of benchmarks/ik_clips.py.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("ik_clips", ROOT / "benchmarks" / "ik_clips.py")
ik_clips = importlib.util.module_from_spec(spec)
spec.loader.exec_module(ik_clips)


def check(n: int) -> None:
    names = ("mink", "placo")
    rows = [ik_clips.evaluate_clip(p, names) for p in ik_clips.pick_clips(n)]
    s = ik_clips.summarise(rows, names)
    for name in names:
        assert s[name]["joint_limit_violations"] == 0
        assert s[name]["velocity_limit_violations"] == 0
        assert s[name]["nan_values"] == 0
    # the two solvers agree with each other better than either follows the human
    assert s["hand_agreement_cm_mean"] < min(s["hand_error_cm_mean"].values())


def test_ik_on_5_real_clips(shared_dir):
    check(5)


@pytest.mark.slow
def test_ik_on_50_real_clips(shared_dir):
    check(50)
