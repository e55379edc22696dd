"""The gan's family k-fold protocol: the family table, the fold splits and ``retargetkit gan-folds``.

Split checks read the committed files in ``plugins/retargetkit_gan/splits/folds`` against the clip
names in ``../shared`` (skipped where it is absent); the end-to-end test runs the real command on one
fold at a tiny budget in a temporary folder, kills it during training and runs it again.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import REPO, run_cli, shared_path

from retargetkit.evaluation.splits import clip_content

SPLITS = REPO / "plugins" / "retargetkit_gan" / "splits" / "folds"
TRAINING_LISTS = ("human_train", "robot_source", "eval", "validation", "test")


@pytest.fixture(scope="module")
def human_root() -> Path:
    return shared_path("data", "human")


@pytest.fixture(scope="module")
def families():
    from retargetkit_gan.folds.families import load_families

    return load_families()


@pytest.fixture(scope="module")
def names(families, human_root) -> list[str]:
    from retargetkit_gan.folds.splits import dataset_names

    return dataset_names(families, human_root)


def committed(fold: str) -> dict:
    return json.loads((SPLITS / f"{fold}.json").read_text(encoding="utf-8"))


def test_every_content_in_exactly_one_family(families, names):
    contents = {clip_content(n) for n in names}
    families.check_contents(contents)  # raises for a content in none or in two
    for c in contents:
        assert sum(c in v for v in families.families.values()) == 1, c
    listed = {c for v in families.families.values() for c in v}
    assert listed == contents, f"contents in the table but not in the data: {sorted(listed - contents)}"
    assert set(families.families) == {"gestures", "arms", "locomotion", "trunk_strike"}


def test_a_content_in_two_families_is_refused(tmp_path, families):
    from retargetkit.errors import ConfigError
    from retargetkit_gan.folds.families import FAMILIES_FILE, load_families

    d = json.loads(FAMILIES_FILE.read_text(encoding="utf-8"))
    d["families"]["gestures"].append("slash")
    bad = tmp_path / "families.json"
    bad.write_text(json.dumps(d))
    with pytest.raises(ConfigError, match=r"families.trunk_strike: content .slash. is in families gestures and trunk_strike"):
        load_families(bad)
    with pytest.raises(ConfigError, match=r"motion content 'jump' is in 0 families"):
        families.check_contents(["bye", "jump"])


@pytest.mark.parametrize("fold", ["gestures", "arms", "locomotion", "trunk_strike"])
def test_a_fold_holds_out_whole_families(fold, families, names):
    s = committed(fold)
    assert s["fold"] == fold and s["held_out_families"] == families.folds[fold]
    held = set(families.held_contents(fold))
    for lst in TRAINING_LISTS:
        assert not [n for n in s[lst] if clip_content(n) in held], f"{fold}: {lst} has a held-out clip"
    assert sorted(s["unseen"]) == sorted(n for n in names if clip_content(n) in held)
    assert sorted(s["human_train"] + s["robot_source"] + s["eval"] + s["unseen"]) == sorted(names)
    assert set(s["validation"]) | set(s["test"]) == set(s["eval"]) and not set(s["validation"]) & set(s["test"])
    ext = families.external
    assert s["unseen_external"] == sorted(k for k, f in ext.items() if f in s["held_out_families"])
    assert sorted(s["unseen_external"] + s["external"]) == sorted(ext)
    for lst in TRAINING_LISTS:  # external clips are never trained on
        assert not set(s[lst]) & set(ext)
    assert s["counts"] == {k: len(s[k]) for k in s["counts"]}


def test_every_family_is_unseen_in_exactly_one_fold(families):
    folds = [committed(f) for f in families.folds]
    assert len(folds) >= 4
    for fam in families.families:
        assert sum(fam in s["held_out_families"] for s in folds) == 1, fam
    for fam, contents in families.families.items():
        assert sum(set(contents) <= set(s["unseen_contents"]) for s in folds) == 1, fam


def test_the_all_split_trains_every_content(families, names):
    s = committed("all")
    assert s["unseen"] == [] and s["held_out_families"] == [] and s["unseen_external"] == []
    assert sorted(s["human_train"] + s["robot_source"] + s["eval"]) == sorted(names)
    trained = {clip_content(n) for n in s["human_train"] + s["robot_source"]}  # respond: 1 clip, hashed to one side
    assert trained == {c for v in families.families.values() for c in v}
    assert sorted(s["external"]) == sorted(families.external)


def test_the_files_match_a_regeneration(human_root, tmp_path):
    from retargetkit_gan.folds.splits import make_splits, split_text, write_splits

    made = make_splits(human_root)
    assert sorted(made) == sorted(p.stem for p in SPLITS.glob("*.json"))
    for fold, s in made.items():
        assert (SPLITS / f"{fold}.json").read_text(encoding="utf-8") == split_text(s), fold
    write_splits(tmp_path, human_root=human_root)  # written again: the same bytes
    for p in SPLITS.glob("*.json"):
        assert (tmp_path / p.name).read_bytes() == p.read_bytes()
    r = subprocess.run([sys.executable, "-m", "retargetkit_gan.folds.splits", "--human-root", str(human_root), "--check"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr


def test_the_external_clips_are_there_and_read(families, human_root):
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import profile_motion

    for rel in families.external:
        m = profile_motion(read_bvh(human_root / families.external_dir / rel), None)
        assert m.n_frames >= 64 and all(m.skeleton.has_role(r) for r in ("neck", "head", "left_hand", "right_hand")), rel


# -- the command -----------------------------------------------------------------------
def tiny_config(tmp_path: Path, steps: int) -> Path:
    """One fold at a tiny budget, every output under ``tmp_path``."""
    cfg = {
        "name": "tiny_folds",
        "run_root": str(tmp_path / "runs"),
        "splits": str(SPLITS),
        "folds": ["gestures"],
        "training": {"recipe": str(REPO / "examples" / "gan" / "train_content.yaml"),
                     "overrides": {"train.steps": steps, "train.batch": 4, "human.max_clips": 4,
                                   "human.augment": {"mirror": False, "time_scale": []}, "validate.every": 1000,
                                   "checkpoint.every": 2, "log.every": 2, "cache_dir": str(tmp_path / "cache")}},
        "robot_data": {"recipe": str(REPO / "examples" / "gan" / "robot_data_content.yaml"),
                       "overrides": {"random.clips": 3, "random.seconds": 4.0, "ik.max_clips": 2}},
        "evaluation": {"lists": ["test", "unseen", "external"], "clips": 2,
                       "retargeters": [{"type": "gan", "refine": False}, {"type": "mink"}]},
    }
    p = tmp_path / "folds.yaml"
    p.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return p


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "retargetkit.cli", *args]


def test_the_protocol_runs_resumes_after_a_kill_and_skips_done_stages(tmp_path, human_root):
    fold = tmp_path / "runs" / "gestures"
    # 1. robot data, then a long training killed once it has written a checkpoint
    cfg = tiny_config(tmp_path, steps=5000)
    env = {k: v for k, v in os.environ.items() if not k.startswith("RETARGETKIT_")}
    proc = subprocess.Popen(cli("gan-folds", str(cfg), "--quiet", "--stage", "robot-data", "--stage", "train"),
                            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    last = fold / "checkpoints" / "last.json"
    t0 = time.time()
    while not last.is_file() and proc.poll() is None and time.time() - t0 < 120:
        time.sleep(0.2)
    killed = proc.poll() is None
    os.killpg(proc.pid, signal.SIGKILL)
    out = proc.communicate()[0]
    assert killed and last.is_file(), out
    assert (fold / "stages" / "robot-data.json").is_file() and not (fold / "stages" / "train.json").exists()
    k = json.loads(last.read_text())["step"]
    assert 2 <= k < 5000

    # 2. the whole protocol: robot data skipped, the training resumed from the kill, evaluation, report
    cfg = tiny_config(tmp_path, steps=k + 4)
    t0 = time.time()
    r = run_cli("gan-folds", str(cfg), "--quiet", cwd=REPO, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "fold gestures: robot-data already done" in r.stdout
    m = re.search(r"resumed at step (\d+)", r.stdout)
    assert m and int(m.group(1)) >= k, r.stdout
    assert json.loads((fold / "checkpoints" / "last.json").read_text())["step"] == k + 4
    for stage in ("robot-data", "train", "eval"):
        assert json.loads((fold / "stages" / f"{stage}.json").read_text())["fold"] == "gestures"
    result = json.loads((fold / "eval.json").read_text())
    assert {s: len(v) for s, v in result["human"]["subsets"].items()} == {"test": 2, "unseen": 2, "external": 2}
    split = committed("gestures")
    assert set(result["human"]["subsets"]["unseen"]) <= set(split["unseen"])
    assert result["retargeters"]["gan"]["config"]["checkpoint"] == str(fold / "model.safetensors")
    summary = json.loads((tmp_path / "runs" / "summary.json").read_text())
    assert [(x["fold"], x["list"]) for x in summary["rows"]] == [("gestures", "test"), ("gestures", "unseen"),
                                                                 ("gestures", "external")]
    assert {(x["fold"], x["list"]) for x in summary["aggregate"]} == {(w, s) for w in ("mean", "worst")
                                                                      for s in ("test", "unseen", "external")}
    un = next(x for x in summary["rows"] if x["list"] == "unseen")
    gan, mink = result["retargeters"]["gan"]["subsets"]["unseen"], result["retargeters"]["mink"]["subsets"]["unseen"]
    assert un["hand_l_ratio"] == pytest.approx(gan["ee_error_cm"]["left_hand"] / mink["ee_error_cm"]["left_hand"])
    assert un["jerk_ratio"] == pytest.approx(gan["jerk_rms"] / mink["jerk_rms"])
    assert un["cycle_mm"] == pytest.approx(gan["cycle_error_mm"]) and un["cycle_mm"] > 0
    assert {a["criterion"] for a in summary["acceptance"]} >= {"cycle <= 30 mm", "0 self-collision frames"}
    assert "| gestures | unseen | 2 |" in (tmp_path / "runs" / "summary.md").read_text()
    first = time.time() - t0

    # 3. again: every stage skipped, nothing trained or evaluated anew
    mtime = (fold / "eval.json").stat().st_mtime_ns
    t0 = time.time()
    r = run_cli("gan-folds", str(cfg), "--quiet", cwd=REPO, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    for stage in ("robot-data", "train", "eval"):
        assert f"fold gestures: {stage} already done" in r.stdout
    assert "resumed" not in r.stdout and (fold / "eval.json").stat().st_mtime_ns == mtime
    assert time.time() - t0 < first


@pytest.mark.parametrize("setting, key", [
    ("training.overrides.train.stepz=3", "train.stepz: unknown key"),
    ("robot_data.overrides.random.clipz=3", "random.clipz: unknown key"),
    ("evaluation.retargeters=[{type: gan, chekpoint: x}]", "evaluation.retargeters[0].chekpoint: unknown key"),
    ("evaluation.clip=3", "evaluation.clip: unknown key"),
    ("folds=[gesture]", "unknown fold 'gesture'"),
])
def test_a_bad_key_is_one_line_naming_it(tmp_path, setting, key):
    cfg = tiny_config(tmp_path, steps=2)
    r = run_cli("gan-folds", str(cfg), "--set", setting, cwd=REPO)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and lines[0].startswith(f"error: {cfg}"), r.stderr
    assert not (tmp_path / "runs").exists()  # nothing ran


def test_a_failing_stage_names_the_fold_and_the_stage(tmp_path):
    cfg = tiny_config(tmp_path, steps=2)
    r = run_cli("gan-folds", str(cfg), "--stage", "eval", cwd=REPO)
    assert r.returncode == 2
    assert r.stderr.strip() == (f"error: gan-folds: fold gestures, stage eval: {tmp_path / 'runs' / 'gestures' / 'model.safetensors'}"
                                ": no model to evaluate (run the train stage first)")


def summary_of(ori: float, hand: float, jerk: float, coll: int, cycle: float | None) -> dict:
    return {"clips": 2, "frames": 100, "hand_orientation_error_deg": {"left_hand": ori, "right_hand": ori + 1},
            "ee_error_cm": {"left_hand": hand, "right_hand": hand}, "jerk_rms": jerk,
            "self_collision_frames": coll, "cycle_error_mm": cycle}


def test_the_report_gives_the_mean_and_the_worst_fold():
    from retargetkit_gan.folds.report import acceptance, aggregate, fold_rows

    def result(gan: dict, mink: dict) -> dict:
        return {"human": {"subsets": {"unseen": ["a.bvh", "b.bvh"]}},
                "retargeters": {"gan": {"type": "gan", "subsets": {"unseen": gan}},
                                "mink": {"type": "mink", "subsets": {"unseen": mink}}}}

    rows = (fold_rows("arms", result(summary_of(10, 8, 100, 0, 20), summary_of(2, 10, 200, 0, None)), "mink")
            + fold_rows("gestures", result(summary_of(20, 12, 300, 3, 40), summary_of(2, 10, 200, 0, None)), "mink")
            + fold_rows("all", result(summary_of(90, 90, 900, 9, 90), summary_of(2, 10, 200, 0, None)), "mink"))
    agg = {r["fold"]: r for r in aggregate(rows)}
    assert agg["mean"]["folds"] == 2 and agg["mean"]["clips"] == 4  # 'all' is left out
    assert agg["mean"]["ori_l"] == pytest.approx(15) and agg["worst"]["ori_r"] == pytest.approx(21)
    assert agg["mean"]["hand_l_ratio"] == pytest.approx(1.0) and agg["worst"]["hand_l_ratio"] == pytest.approx(1.2)
    assert agg["mean"]["jerk_ratio"] == pytest.approx(1.0) and agg["worst"]["jerk_ratio"] == pytest.approx(1.5)
    assert agg["worst"]["self_collision_frames"] == 3 and agg["worst"]["cycle_mm"] == pytest.approx(40)
    verdict = {a["criterion"]: a["pass"] for a in acceptance(list(agg.values()), folds_total=2)}
    assert not any(verdict.values())  # every criterion fails in the worst fold
    assert all(v is None for v in (a["pass"] for a in acceptance(list(agg.values()), folds_total=4)))  # incomplete


def test_merge_takes_nested_and_dotted_keys():
    from retargetkit_gan.folds.runner import merge

    base = {"train": {"steps": 4500, "lr": 2e-4}, "human": {"augment": {"mirror": True}}}
    out = merge(base, {"train.steps": 20, "human": {"augment": {"time_scale": []}}, "log.every": 5})
    assert out == {"train": {"steps": 20, "lr": 2e-4}, "human": {"augment": {"mirror": True, "time_scale": []}},
                   "log": {"every": 5}}
    assert base["train"]["steps"] == 4500  # the recipe itself untouched
