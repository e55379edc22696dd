"""``retargetkit eval``: a tiny GAN trained on the fly next to mink on synthetic Bandai-layout clips."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

torch = pytest.importorskip("torch")

from retargetkit.kinematics import rotations as rot  # noqa: E402
from retargetkit.cli.main import main  # noqa: E402
from retargetkit.kinematics.motion import Motion  # noqa: E402
from retargetkit.kinematics.skeleton import Skeleton  # noqa: E402
from test_gan import _tiny_config, _tiny_datasets, bandai_like, tpose_reference  # noqa: E402

ROLES = ("head", "left_hand", "right_hand")
FEET = [("Foot_L", "LowerLeg_L", (40, 0, 0)), ("Toes_L", "Foot_L", (0, 0, 12)),
        ("Foot_R", "LowerLeg_R", (-40, 0, 0)), ("Toes_R", "Foot_R", (0, 0, 12))]


def bandai_skeleton() -> Skeleton:
    """:func:`bandai_like` plus feet and toes, so that the real ``bandai`` profile applies."""
    sk = bandai_like()
    names, parents, offsets = list(sk.names), list(sk.parents), list(sk.offsets)
    for name, parent, off in FEET:
        parents.append(names.index(parent))
        names.append(name)
        offsets.append(np.array(off, float))
    return Skeleton(tuple(names), tuple(parents), np.array(offsets), "cm")


def arm_motion(sk: Skeleton, frames: int, seed: int) -> Motion:
    """A T-pose with both arms swinging and the head nodding (30 fps)."""
    base = tpose_reference(sk, noise=0.0).rotations[0]
    t = np.arange(frames) / 30.0
    q = np.repeat(base[None], frames, 0)
    rng = np.random.default_rng(seed)
    for name, amp in (("UpperArm_L", 0.8), ("UpperArm_R", 0.8), ("LowerArm_L", 0.6), ("LowerArm_R", 0.6), ("Neck", 0.3)):
        j = sk.index(name)
        axis = rng.normal(size=3)
        wob = rot.from_axis_angle(axis / np.linalg.norm(axis), amp * np.sin(2 * np.pi * (0.4 + rng.random()) * t))
        q[:, j] = rot.multiply(q[:, j], wob)
    root = np.zeros((frames, 3))
    root[:, 1] = 90.0
    return Motion(sk, q, root, 30.0)


@pytest.fixture(scope="module")
def setup(tmp_path_factory, robot):
    """A tiny trained checkpoint, two BVH clips and an evaluation file naming gan + mink."""
    from retargetkit.formats.bvh import write_bvh
    from retargetkit_gan.human import build_upper_body
    from retargetkit_gan.training.trainer import Trainer

    tmp = tmp_path_factory.mktemp("eval")
    sk = bandai_like()
    upper = build_upper_body(sk, tpose_reference(sk))
    cfg = _tiny_config(tmp)
    tr = Trainer(cfg, progress=False, datasets=_tiny_datasets(upper, robot, np.random.default_rng(0)))
    for _ in range(2):
        tr.train_step()
    tr.save()
    clips = tmp / "clips"
    clips.mkdir()
    full = bandai_skeleton()
    for i, n in enumerate((70, 40)):
        write_bvh(arm_motion(full, n, i), clips / f"clip_{i}.bvh")
    cfg_path = tmp / "eval.yaml"
    cfg_path.write_text(yaml.safe_dump({
        "robot": "torobo",
        "human": {"dir": str(clips), "profile": "bandai", "names": ["clip_0.bvh", "clip_1.bvh"]},
        "retargeters": [{"type": "gan", "checkpoint": str(tr.run_dir / "model.safetensors")},
                        {"type": "mink", "iterations": 2}],
    }))
    return {"trainer": tr, "config": cfg_path, "clips": clips, "tmp": tmp}


def _run(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_eval_json_end_to_end(setup, capsys, tmp_path):
    rc, out, err = _run(capsys, "eval", str(setup["config"]), "--json", "--out", str(tmp_path / "r.json"))
    assert rc == 0, err
    res = json.loads(out)
    assert json.loads((tmp_path / "r.json").read_text()) == res
    assert res["robot"] == "torobo" and res["human"]["clips"] == ["clip_0.bvh", "clip_1.bvh"]
    assert list(res["retargeters"]) == ["gan", "mink"]
    from retargetkit.evaluation.limb_error import robot_limbs
    from retargetkit.robots.bundle import get_robot

    # two vectors no longer than the robot's limb are at most twice its length apart
    bound = {limb.role: 200.0 * limb.length for limb in robot_limbs(get_robot("torobo"))}
    for name, r in res["retargeters"].items():
        s = r["summary"]
        assert s["clips"] == 2 and s["frames"] == 110
        assert set(s["ee_error_cm"]) == set(ROLES) and set(s["ee_target_error_cm"]) == set(ROLES)
        assert all(math.isfinite(v) and 0.0 <= v < bound[k] for k, v in s["ee_error_cm"].items()), (name, s)
        # measured: at most 15.0 cm (gan, right hand; mink 12.7 cm): twice that
        assert all(math.isfinite(v) and 0.0 <= v < 30.0 for v in s["ee_target_error_cm"].values()), (name, s)
        assert s["joint_limit_violations"] == 0 and s["nan_values"] == 0
        assert math.isfinite(s["jerk_rms"]) and s["jerk_rms"] >= 0 and s["ms_per_frame"] > 0
        assert [c["clip"] for c in r["clips"]] == ["clip_0.bvh", "clip_1.bvh"]
    # only the gan can map its robot motion back to the human
    gan, mink = res["retargeters"]["gan"]["summary"], res["retargeters"]["mink"]["summary"]
    assert 0.0 < gan["cycle_error_mm"] < 120.0  # measured 57.7 mm after the two training steps: about twice that
    assert mink["cycle_error_mm"] is None
    assert all(c["cycle_error_mm"] is None for c in res["retargeters"]["mink"]["clips"])
    # the clip-length-weighted mean of the per-clip cycle errors
    per = [(c["cycle_error_mm"], c["frames"]) for c in res["retargeters"]["gan"]["clips"]]
    assert gan["cycle_error_mm"] == pytest.approx(sum(v * n for v, n in per) / sum(n for _, n in per))
    # mink follows its own IK targets more closely than an untrained GAN does
    assert np.mean(list(mink["ee_target_error_cm"].values())) < np.mean(list(gan["ee_target_error_cm"].values()))


def test_eval_table_and_human_dir(setup, capsys):
    rc, out, err = _run(capsys, "eval", str(setup["config"]), "--human-dir", str(setup["clips"]), "--clips", "1",
                        "--set", "retargeters=[{type: mink, iterations: 2}]")
    assert rc == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("1 clips (70 frames)")
    assert any(line.startswith("mink ") for line in lines) and "cycle" in out and "L hand" in out


def test_stream_mode_feeds_each_retargeter_frame_by_frame(setup, capsys):
    """``mode: stream`` scores the step() path: the same figures, from one frame at a time."""
    args = ("eval", str(setup["config"]), "--json", "--set", "human.names=[clip_1.bvh]")
    rc, out, err = _run(capsys, *args)
    assert rc == 0, err
    offline = json.loads(out)
    rc, out, err = _run(capsys, *args, "--set", "mode=stream")
    assert rc == 0, err
    stream = json.loads(out)
    assert offline["mode"] == "offline" and stream["mode"] == "stream"
    for name in ("gan", "mink"):
        a, b = offline["retargeters"][name]["summary"], stream["retargeters"][name]["summary"]
        assert b["frames"] == a["frames"] == 40 and b["joint_limit_violations"] == 0
        assert all(math.isfinite(v) for v in b["ee_error_cm"].values())
        assert b["ee_error_cm"] != a["ee_error_cm"], name  # another path: not the offline figures again
    rc, out, err = _run(capsys, *args, "--set", "mode=live")
    assert rc == 2 and "mode" in err and "offline" in err and len(err.strip().splitlines()) == 1


def test_cycle_error_is_the_trainers_validation_cycle(setup):
    from retargetkit_gan.evaluate import window_cycle_errors_mm

    tr = setup["trainer"]
    clips = [f for _, f in tr.val_clips]
    with tr.averaged_weights():  # validation uses the averaged weights (train.ema)
        per = window_cycle_errors_mm(tr.setup, clips)
    n = [len(f) for f in clips]
    assert np.dot(per, n) / sum(n) == pytest.approx(tr.validate()["cycle_mm"], rel=1e-5)


def test_default_clips_are_the_trainers_validation_clips():
    from retargetkit.evaluation.runner import spread
    from retargetkit_gan.data import load_split, validation_subset
    from retargetkit_gan.evaluate import SPLIT

    names = load_split(SPLIT)["eval"]
    assert spread(names, 20) == validation_subset(names, 20)
    assert spread(names[:5], 20) == sorted(names[:5])


def test_old_entry_point_is_an_alias(setup, capsys):
    from retargetkit_gan.evaluate import main as old_main

    ckpt = str(setup["trainer"].run_dir / "model.safetensors")
    rc = old_main([ckpt, "--human-dir", str(setup["clips"]), "--names", "clip_1.bvh", "--baseline", ""])
    out = capsys.readouterr().out
    assert rc == 0 and out.startswith("1 clips (40 frames)") and "\ngan " in out


@pytest.mark.parametrize("text, expect", [
    ("robot: torobo\nhuman: {dir: DIR, profle: bandai}\nretargeters: [mink]\n", "human.profle: unknown key"),
    ("robot: torobo\nhuman: {dir: DIR, names: [nope.bvh]}\nretargeters: [mink]\n", "clip nope.bvh not found"),
    ("robot: torobo\nhuman: {dir: DIR}\nretargeters: [{type: nope}]\n", "retargeters[0].type: unknown retargeter"),
    ("robot: torobo\nhuman: {dir: /no/such/dir}\nretargeters: [mink]\n", "human.dir: human clip folder"),
    ("robot: torobo\nhuman: {dir: DIR, split: no.json}\nretargeters: [mink]\n", "human.split: split file"),
    ("robot: torobo\nhuman: {dir: DIR}\nretargeters: [{type: gan, checkpoint: no.safetensors}]\n", "checkpoint"),
])
def test_user_errors_exit_2_with_one_line(setup, capsys, tmp_path, text, expect):
    p = tmp_path / "bad.yaml"
    p.write_text(text.replace("DIR", str(setup["clips"])))
    rc, out, err = _run(capsys, "eval", str(p))
    assert rc == 2 and out == ""
    assert err.startswith("error: ") and err.count("\n") == 1 and expect in err, err
    rc, _, err = _run(capsys, "eval", str(tmp_path / "missing.yaml"))
    assert rc == 2 and "file not found" in err and err.count("\n") == 1


def test_json_is_strict():
    from retargetkit.evaluation.runner import to_json

    assert json.loads(to_json({"a": float("nan"), "b": [1.5, float("inf")], "c": {"d": None}})) == \
        {"a": None, "b": [1.5, None], "c": {"d": None}}


def test_run_reports_evals_limb_relative_figures_for_every_retargeter(setup, capsys, tmp_path):
    """``run``'s metrics.json and summary line carry eval's limb-relative errors (not each retargeter's
    error against its own targets), equal to eval's on the same clip, for the gan and mink alike."""
    clip = setup["clips"] / "clip_1.bvh"
    ckpt = setup["trainer"].run_dir / "model.safetensors"
    pipe = tmp_path / "run.yaml"
    pipe.write_text(yaml.safe_dump({
        "source": {"type": "bvh", "path": str(clip), "profile": "bandai"}, "robot": "torobo",
        "retargeters": [{"type": "gan", "checkpoint": str(ckpt)}, {"type": "mink", "iterations": 2}],
        "sinks": [{"type": "files", "dir": str(tmp_path / "out"), "bvh": False}]}))
    rc, out, err = _run(capsys, "run", str(pipe))
    assert rc == 0, err
    rc, ev, err = _run(capsys, "eval", str(setup["config"]), "--json", "--set", "human.names=[clip_1.bvh]")
    assert rc == 0, err
    ev = json.loads(ev)
    for name in ("gan", "mink"):
        m = json.loads((tmp_path / "out" / name / "metrics.json").read_text())
        want = ev["retargeters"][name]["clips"][0]["ee_error_cm"]
        assert m["limb_relative_cm"] == pytest.approx(want, abs=1e-6)
        line = next(ln for ln in out.splitlines() if ln.strip().startswith(name))
        shown = " / ".join(f"{want[k]:.1f}" for k in ROLES)
        assert f"limb-relative as eval) {shown}" in line, line


def test_summary_takes_every_role_any_clip_has():
    """A clip without a usable T-pose has no hand orientation; the summary still has the others' (it used to
    take the roles of the first clip only, so one such clip first blanked the column)."""
    from retargetkit.evaluation.runner import summarise

    base = dict(frames=10, ee_error_cm={"head": 1.0}, ee_target_error_cm={"head": 1.0}, cycle_error_mm=None,
                joint_limit_violations=0, velocity_limit_violations=0, nan_values=0, self_collision_frames=0,
                jerk_rms=1.0, ms_per_frame=1.0)
    rows = [dict(base, hand_orientation_error_deg={}), dict(base, hand_orientation_error_deg={"left_hand": 4.0}),
            dict(base, hand_orientation_error_deg={"left_hand": 6.0, "right_hand": 2.0})]
    s = summarise(rows, 20)
    assert s["hand_orientation_error_deg"] == {"left_hand": 5.0, "right_hand": 2.0}
    assert s["ee_error_cm"] == {"head": 1.0} and s["clips"] == 3
