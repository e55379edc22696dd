"""Every config error, from any place that reads configuration, names the file and the key path in one
form: ``<file>: <key.path>: <what was expected>`` (the generic reader, :class:`retargetkit.config.Config`)."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from retargetkit import registry
from retargetkit.config import load_yaml
from retargetkit.context import BuildContext
from retargetkit.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
TOROBO = REPO / "robots" / "torobo" / "retargetkit_robot_torobo"


def _expect(error: ConfigError | str, path: Path, key: str, expected: str) -> None:
    """The one form: the file, the key path, then what was expected (on one line)."""
    text = str(error)
    assert text.startswith(f"{path}: {key}: ") and expected in text[len(f"{path}: {key}: "):], text
    assert "\n" not in text
    if isinstance(error, ConfigError):
        assert (error.path, error.key) == (str(path), key)


def _write(tmp_path: Path, text: str, name: str = "p.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _build_stage(path: Path, kind: str, key: str):
    """The stage at ``key`` (``retargeters[0]``) of the pipeline file ``path``, built as a pipeline builds it."""
    data = load_yaml(path)
    section, _, index = key.partition("[")
    item = data[section] if not index else data[section][int(index.rstrip("]"))]
    return registry.build(kind, item["type"], item, BuildContext(config_path=path, key=key, mode="live"))


PIPELINE = "source: {{type: bvh, path: x.bvh}}\nrobot: torobo\nretargeters: [{retargeter}]\nsinks: [{sink}]\n"


@pytest.mark.parametrize("stage, key, expected", [
    ("{type: mink, weights: {hed: 1.0}}", "retargeters[0].weights.hed", "unknown key (allowed: head,"),
    ("{type: mink, iterations: 0}", "retargeters[0].iterations", "expected an integer in [1, 1000], got 0"),
    ("{type: mink, solver: nosuch}", "retargeters[0].solver", "expected one of "),
    ("{type: placo, solver: daqp}", "retargeters[0].solver", "unknown key (allowed: type, name, weights,"),
    ("{type: placo, gains: {position: 2}}", "retargeters[0].gains.position", "expected a number in [0.0, 1.0], got 2"),
    ("{type: mujoco, width: 321}", "sinks[0].width", "expected an even number (H.264 video), got 321"),
    ("{type: mujoco, render: out/video.avi}", "sinks[0].render", "expected a .mp4 file name"),
    ("{type: mujoco, frames: 0}", "sinks[0].frames", "expected an integer in [1, 100], got 0"),
])
def test_a_pipeline_stage(tmp_path, stage, key, expected):
    kind = "retargeter" if key.startswith("retargeters") else "sink"
    text = PIPELINE.format(retargeter=stage, sink="") if kind == "retargeter" else PIPELINE.format(retargeter="mink", sink=stage)
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        _build_stage(p, kind, key.split(".")[0])
    _expect(e.value, p, key, expected)


@pytest.mark.parametrize("source, key, expected", [
    ("{type: mocopi, port: 70000}", "source.port", "expected an integer in [0, 65535], got 70000"),
    ("{type: mocopi, bind: 0.0.0.0}", "source.allow", "required when bind is not a loopback address"),
    ("{type: mocopi, allow: [127.0.0.1, nope]}", "source.allow[1]", "expected an IPv4 address or network"),
])
def test_the_mocopi_source(tmp_path, source, key, expected):
    p = _write(tmp_path, f"source: {source}\nrobot: torobo\nretargeters: [mink]\n")
    with pytest.raises(ConfigError) as e:
        _build_stage(p, "source", "source")
    _expect(e.value, p, key, expected)


def test_the_pipeline_file_itself(tmp_path):
    from retargetkit.pipeline import load_pipeline

    p = _write(tmp_path, "source: bvh\nrobot: torobo\nretargeters: mink\n")
    with pytest.raises(ConfigError) as e:
        load_pipeline(p)
    _expect(e.value, p, "retargeters", "expected a list, got 'mink'")


@pytest.mark.parametrize("section, key, expected", [
    ("teleop: {rate: 0.5}", "teleop.rate", "expected a number in [1.0, 1000.0], got 0.5"),
    ("teleop: {max_failures: 0}", "teleop.max_failures", "expected an integer >= 1, got 0"),
    ("teleop: {rat: 25}", "teleop.rat", "unknown key (allowed: rate, record, duration, loop, max_failures)"),
    ("safety: {margin: 0.9}", "safety.margin", "expected a number in [0.0, 0.5], got 0.9"),
    ("safety: {enabled: yes please}", "safety.enabled", "expected bool, got 'yes please'"),
])
def test_the_teleop_and_safety_sections(tmp_path, capsys, section, key, expected):
    """Read by ``retargetkit teleop`` before anything is built (no device needed)."""
    from retargetkit.cli import main

    p = _write(tmp_path, f"source: {{type: mocopi, port: 0}}\nrobot: torobo\nretargeters: [mink]\n{section}\n")
    assert main(["teleop", str(p), "--no-record", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    _expect(err[len("error: "):].rstrip("\n"), p, key, expected)


@pytest.mark.parametrize("human, key, expected", [
    ("{dir: ., clips: 0}", "human.clips", "expected an integer >= 1, got 0"),
    ("{dir: ., heading: sideways}", "human.heading", "expected one of low_pass, per_frame,"),
    ("{dir: ., profle: bandai}", "human.profle", "unknown key (allowed: dir, profile, split,"),
    ("{dir: 3}", "human.dir", "expected str or list, got 3"),
    ("{dir: [., 3]}", "human.dir[1]", "expected str, got 3"),
    ("{dir: []}", "human.dir", "expected a non-empty list, got []"),
    ("{dir: [., no_such_folder]}", "human.dir[1]", "human clip folder no_such_folder not found"),
    ("{dir: ., names: [a.bvh], split: s.json}", "human.names", "give either names or split, not both"),
    ("{dir: ., names: []}", "human.names", "expected a non-empty list of BVH file names"),
    ("{dir: ., names: [a.bvh, 2]}", "human.names[1]", "expected str, got 2"),
    ("{dir: ., split: s.json, subset: eval, subsets: [test]}", "human.subsets", "give either subset or subsets"),
    ("{dir: ., subsets: [test]}", "human.subsets", "expected a non-empty list of the split's list names (needs split:)"),
    ("{dir: ., split: s.json, subsets: []}", "human.subsets", "expected a non-empty list of the split's list names"),
])
def test_the_eval_file(tmp_path, human, key, expected):
    from retargetkit.evaluation import load_eval

    p = _write(tmp_path, f"robot: torobo\nhuman: {human}\nretargeters: [mink]\n", "eval.yaml")
    with pytest.raises(ConfigError) as e:
        load_eval(p)
    _expect(e.value, p, key, expected)


def _set(data: dict, key: str, value) -> None:
    *parents, last = key.split(".")
    node = data
    for part in parents:
        node = node[int(part)] if isinstance(node, list) else node[part]
    node[last] = value


@pytest.mark.parametrize("key, value, where, expected", [
    ("height", 0, "height", "expected a number >= 0.01, got 0"),
    ("velocity_limits.default", "fast", "velocity_limits.default", "expected a number, got 'fast'"),
    ("frames.head.pos", [0, 0], "frames.head.pos", "expected a list of 3 numbers, got [0, 0]"),
    ("intermediate_skeleton.units", "inch", "intermediate_skeleton.units", "expected one of cm, m, mm"),
    ("intermediate_skeleton.joints.1.sign", 2, "intermediate_skeleton.joints[1].sign", "expected one of 1, -1, got 2"),
    ("intermediate_skeleton.joints.1.colour", 1, "intermediate_skeleton.joints[1].colour", "unknown key"),
])
def test_robot_yaml(tmp_path, key, value, where, expected):
    from retargetkit.errors import RobotBundleError
    from retargetkit.robots.bundle import load_robot_bundle

    data = copy.deepcopy(yaml.safe_load((TOROBO / "robot.yaml").read_text()))
    data["model"] = str(TOROBO / "torobo.xml")
    _set(data, key, value)
    p = _write(tmp_path, yaml.safe_dump(data, sort_keys=False), "robot.yaml")
    with pytest.raises(RobotBundleError) as e:
        load_robot_bundle(p)
    _expect(e.value, p, where, expected)


@pytest.mark.parametrize("key, value, where, expected", [
    ("units", "inch", "units", "expected one of m, cm, mm, in, cmu, got 'inch'"),
    ("forearm_twist", "elbow", "forearm_twist", "expected one of forearm, hand, got 'elbow'"),
    ("colour", "red", "colour", "unknown key (allowed: name, description, units, up, forward, joints,"),
    ("joints", "root", "joints", "expected a list, got 'root'"),
    ("joints", ["root", 3], "joints[1]", "expected str, got 3"),
    ("roles", ["root"], "roles", "expected a mapping, got list"),
    ("roles.pelvis", "hips", "roles.pelvis", "joint 'hips' is not in 'joints'"),
    ("roles.tail", "root", "roles.tail", "unknown role (allowed: "),
    ("end_effectors.noggin", "head", "end_effectors.noggin", "unknown end-effector role (allowed: "),
    ("spine_chain", ["torso_1", "tail"], "spine_chain[1]", "joint 'tail' is not in 'joints'"),
    ("tpose", {"root": [1, 0, 0]}, "tpose.root", "expected a unit quaternion [w, x, y, z]"),
    ("tpose", {"root": [2, 0, 0, 0]}, "tpose.root", "expected a unit quaternion [w, x, y, z]"),
])
def test_a_human_profile(tmp_path, key, value, where, expected):
    from retargetkit.humans.profiles import load_profile

    data = yaml.safe_load((REPO / "plugins" / "retargetkit_humans" / "profiles" / "mocopi.yaml").read_text())
    _set(data, key, value)
    p = _write(tmp_path, yaml.safe_dump(data, sort_keys=False), "profile.yaml")
    with pytest.raises(ConfigError) as e:
        load_profile(p)
    _expect(e.value, p, where, expected)


@pytest.mark.parametrize("stage, key, expected", [
    ("{type: gan, stride: 0}", "retargeters[0].stride", "expected an integer >= 1, got 0"),
    ("{type: gan, stride: 2.5}", "retargeters[0].stride", "expected an integer, got 2.5"),
    ("{type: gan, stream: slow}", "retargeters[0].stream", "expected one of fast, reference, got 'slow'"),
    ("{type: gan, refine: 3}", "retargeters[0].refine", "expected bool or dict, got 3"),
    ("{type: gan, refine: [steps]}", "retargeters[0].refine", "expected bool or dict, got ['steps']"),
    ("{type: gan, refine: {steps: -1}}", "retargeters[0].refine.steps", "expected an integer >= 0, got -1"),
])
def test_the_gan_stage(tmp_path, stage, key, expected):
    p = _write(tmp_path, PIPELINE.format(retargeter=stage, sink=""))
    with pytest.raises(ConfigError) as e:
        _build_stage(p, "retargeter", "retargeters[0]")
    _expect(e.value, p, key, expected)


@pytest.mark.parametrize("command, file, override, key, expected", [
    ("robot-data", "robot_data.yaml", "random.clips=x", "random.clips", "expected a number, got 'x'"),
    ("train", "train.yaml", "train.lr=x", "train.lr", "expected a number, got 'x'"),
    ("train", "train.yaml", "model.nope=1", "model.nope", "unknown key (allowed: "),
])
def test_the_gan_files(tmp_path, capsys, command, file, override, key, expected):
    """The gan plugin's robot-data and train files, read before any work starts."""
    from retargetkit.cli import main

    p = REPO / "examples" / "gan" / file
    extra = ["--out", str(tmp_path / "out")] if command == "robot-data" else []
    assert main([command, str(p), "--set", override, *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    _expect(err[len("error: "):].rstrip("\n"), p, key, expected)
