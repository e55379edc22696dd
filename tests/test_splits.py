"""Leave-content-out splits (retargetkit.evaluation.splits) and the evaluation's subsets side by side."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from retargetkit.evaluation.splits import clip_content, content_split, hash_side

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "retargetkit" / "data" / "demo.bvh"


@pytest.mark.parametrize("name, content", [
    ("dataset-2_wave-left-hand_active_001.bvh", "wave-left-hand"),
    ("dataset-1_walk-back_not-confident_001.bvh", "walk-back"),
    ("dataset-1_respond_normal_001.bvh", "respond"),
    ("jump.bvh", "jump"), ("kick_02.bvh", "kick"), ("/a/b/Boxing 3.bvh", "Boxing"),
])
def test_content_from_file_name(name, content):
    assert clip_content(name) == content


def _names():
    out = []
    for c in ("walk", "wave-left-hand", "slash", "bye"):
        out += [f"dataset-2_{c}_style{s}_{i:03d}.bvh" for s in range(3) for i in range(20)]
    return out


def test_content_split_keeps_every_held_out_clip_out_of_training():
    names = _names()
    s = content_split(names, ["slash", "bye"], validation_clips=5)
    assert set(s["unseen"]) == {n for n in names if clip_content(n) in ("slash", "bye")}
    for k in ("human_train", "robot_source", "eval", "validation", "test"):
        assert all(clip_content(n) not in ("slash", "bye") for n in s[k]), k
    assert set(s["validation"]) <= set(s["eval"]) and set(s["test"]) == set(s["eval"]) - set(s["validation"])
    assert len(s["validation"]) == 5
    seen = [n for n in names if n not in s["unseen"]]
    assert all(n in s[hash_side(n)] for n in seen)  # the seen clips keep their hash side
    assert s == content_split(list(reversed(names)), ["bye", "slash"], validation_clips=5)  # order-free
    with pytest.raises(ValueError, match="dance"):
        content_split(names, ["dance"])


def test_shipped_content_split_matches_the_rule():
    from conftest import shared_path

    dirs = [shared_path("data", "human", d) for d in ("bandai2", "bandai1")]
    d = json.loads((REPO / "plugins" / "retargetkit_gan" / "splits" / "bandai_content.json").read_text())
    names = [p.name for x in dirs for p in x.glob("*.bvh")]
    again = content_split(names, d["unseen_contents"], len(d["validation"]))
    assert {k: again[k] for k in ("human_train", "robot_source", "eval", "test", "unseen")} == \
           {k: d[k] for k in ("human_train", "robot_source", "eval", "test", "unseen")}


def test_splits_command_writes_a_split(tmp_path):
    import subprocess
    import sys

    for n in _names()[::10]:
        shutil.copy(DEMO, tmp_path / n)
    out = tmp_path / "s.json"
    run = lambda *a: subprocess.run([sys.executable, "-m", "retargetkit.evaluation.splits", str(tmp_path), *a, "--out", str(out)],
                                    capture_output=True, text=True, timeout=60)
    r = run("--hold-out", "slash", "--validation", "1")
    assert r.returncode == 0, r.stderr
    s = json.loads(out.read_text())
    assert s["unseen_contents"] == ["slash"] and all("slash" in n for n in s["unseen"])
    r = run("--hold-out", "dance")
    assert r.returncode == 2 and "dance" in r.stderr and "Traceback" not in r.stderr


def test_eval_reports_each_subset(tmp_path):
    """Two subsets of a content split, each summarised on its own, the table one block per subset."""
    from retargetkit.evaluation.runner import format_table, parse_eval, run_evaluation

    names = ["dataset-2_walk_a_001.bvh", "dataset-2_walk_a_002.bvh", "dataset-2_slash_a_001.bvh"]
    for folder, n in zip(("a", "a", "b"), names):
        (tmp_path / folder).mkdir(exist_ok=True)
        shutil.copy(DEMO, tmp_path / folder / n)
    split = {"test": names[:2], "unseen": names[2:]}
    (tmp_path / "split.json").write_text(json.dumps(split))
    spec = parse_eval({"robot": "torobo",
                       "human": {"dir": [str(tmp_path / "a"), str(tmp_path / "b")], "split": str(tmp_path / "split.json"),
                                 "subsets": ["test", "unseen"]},
                       "retargeters": [{"type": "mink", "iterations": 1}]})
    assert spec.subsets == split and spec.clip_path(names[2]) == tmp_path / "b" / names[2]
    res = run_evaluation(spec)
    subs = res["retargeters"]["mink"]["subsets"]
    assert subs["test"]["clips"] == 2 and subs["unseen"]["clips"] == 1
    assert res["retargeters"]["mink"]["summary"]["clips"] == 3
    assert {k: v["clips"] for k, v in res["retargeters"]["mink"]["contents"].items()} == {"walk": 2, "slash": 1}
    table = format_table(res)
    assert "subset test: 2 clips" in table and "subset unseen: 1 clips" in table
    with pytest.raises(Exception, match="subset or subsets"):
        parse_eval({"robot": "torobo", "human": {"dir": str(tmp_path / "a"), "split": str(tmp_path / "split.json"),
                                                  "subset": "test", "subsets": ["test"]},
                    "retargeters": [{"type": "mink"}]})
