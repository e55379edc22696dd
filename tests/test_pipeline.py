"""The offline pipeline end to end: `retargetkit run` with real mink, files sink, bad input."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from retargetkit.errors import ConfigError
from retargetkit.config import apply_overrides
from retargetkit.pipeline import load_pipeline

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "retargetkit" / "data" / "demo.bvh"


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "retargetkit.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)


def write_pipeline(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "pipeline.yaml"
    p.write_text(body)
    return p


def test_overrides_dotted_and_indexed():
    data = {"source": {"type": "bvh", "path": "a"}, "retargeters": [{"type": "mink"}]}
    out = apply_overrides(data, ["source.path=b.bvh", "retargeters[0].iterations=4", "retargeters.1={type: placo}"])
    assert out["source"]["path"] == "b.bvh"
    assert out["retargeters"][0]["iterations"] == 4
    assert out["retargeters"][1] == {"type": "placo"}
    assert data["source"]["path"] == "a"  # the original is untouched
    with pytest.raises(ConfigError, match="expected dotted.key=value"):
        apply_overrides(data, ["nonsense"])


def test_yaml_floats_without_a_dot_are_numbers(tmp_path):
    """PyYAML's YAML 1.1 rules read ``5e-5`` as a string; ours read it as YAML 1.2 does."""
    from retargetkit.config import load_yaml, parse_yaml

    assert parse_yaml("lr: 5e-5\nb: 1E3\nc: -2e+2\nd: 1.5e-3\ne: '5e-5'\nf: 1e\n") == {
        "lr": 5e-5, "b": 1000.0, "c": -200.0, "d": 1.5e-3, "e": "5e-5", "f": "1e"}
    assert apply_overrides({}, ["train.lr=5e-5"]) == {"train": {"lr": 5e-5}}
    p = tmp_path / "c.yaml"
    p.write_text("lr: 2e-4\n")
    assert load_yaml(p) == {"lr": 2e-4}


def test_schema_errors_name_key_and_choices(tmp_path):
    p = write_pipeline(tmp_path, "source: {type: bvh, path: x.bvh}\nrobot: torobo\nretargeters: [{type: minc}]\n")
    with pytest.raises(ConfigError) as e:
        load_pipeline(p)
    msg = str(e.value)
    assert "retargeters[0].type" in msg and "minc" in msg and "mink" in msg and "placo" in msg
    p = write_pipeline(tmp_path, "source: {type: bvh, path: x.bvh}\nrobot: robbie\nretargeters: [mink]\n")
    with pytest.raises(ConfigError, match=r"robot: unknown robot 'robbie' \(installed: .*torobo"):
        load_pipeline(p)
    p = write_pipeline(tmp_path, "source: {type: bvh, path: x.bvh}\nrobot: torobo\nretargeters: [mink]\nsinkz: []\n")
    with pytest.raises(ConfigError, match="sinkz: unknown key"):
        load_pipeline(p)


def test_run_writes_public_outputs(tmp_path):
    out = tmp_path / "out"
    p = write_pipeline(tmp_path, f"""
source: {{type: bvh, path: {DEMO}, stop: 4.0}}
robot: torobo
retargeters: [{{type: mink}}]
sinks: [{{type: files, dir: {out}}}]
""")
    r = run_cli("run", str(p), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    folder = out / "mink"
    with open(folder / "joints.csv") as f:
        rows = list(csv.reader(f))
    from retargetkit.robots.bundle import get_robot

    robot = get_robot("torobo")
    assert rows[0] == ["time", *robot.joint_names]
    data = np.array(rows[1:], dtype=float)
    assert len(data) == 200 and np.allclose(np.diff(data[:, 0]), 0.02, atol=1e-5)
    q = data[:, 1:]
    assert np.all(q >= robot.joint_ranges[:, 0] - 1e-6) and np.all(q <= robot.joint_ranges[:, 1] + 1e-6)
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["joint_limit_violations"] == 0
    assert set(metrics["ee_error_cm"]) == {"head", "left_hand", "right_hand"}
    # motion.bvh is the robot on its intermediate skeleton: joint angles come back by twist
    from retargetkit.formats.bvh import read_bvh

    m = read_bvh(folder / "motion.bvh")
    assert m.skeleton.names == robot.intermediate.skeleton.names
    q_back = robot.intermediate.q_from_rotations(m.rotations, list(robot.joint_names))
    assert np.abs(q_back - q).max() < 1e-3


@pytest.mark.parametrize("case", ["missing_file", "unknown_robot", "missing_role"])
def test_bad_input_one_line_nothing_written(tmp_path, case):
    out = tmp_path / "out"
    src = DEMO
    robot = "torobo"
    if case == "missing_file":
        src = tmp_path / "nope.bvh"
    elif case == "unknown_robot":
        robot = "robbie"
    else:
        # a skeleton the mocopi profile is forced onto, lacking the arm joints a task needs
        text = DEMO.read_text()
        bad = tmp_path / "noarms.bvh"
        bad.write_text(text.replace("l_hand", "l_paw"))
        src = bad
    p = write_pipeline(tmp_path, f"""
source: {{type: bvh, path: {src}{', profile: mocopi' if case == 'missing_role' else ''}}}
robot: {robot}
retargeters: [{{type: mink}}]
sinks: [{{type: files, dir: {out}}}]
""")
    r = run_cli("run", str(p), cwd=tmp_path)
    assert r.returncode != 0
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), r.stderr
    assert "Traceback" not in r.stderr
    assert not (out / "mink").exists()
    if case == "missing_file":
        assert "nope.bvh" in lines[0] and "not found" in lines[0]
    elif case == "unknown_robot":
        assert "robbie" in lines[0] and "torobo" in lines[0]
    else:
        assert "l_hand" in lines[0]


def test_failed_run_leaves_no_result(tmp_path):
    """A sink error mid-run: the files sink removes its staging, no result folder appears."""
    from retargetkit.pipeline import build_pipeline, parse_pipeline, run_offline
    from retargetkit.sink import RobotSink

    out = tmp_path / "out"
    spec = parse_pipeline({"source": {"type": "bvh", "path": str(DEMO), "stop": 1.0}, "robot": "torobo",
                           "retargeters": [{"type": "mink"}], "sinks": [{"type": "files", "dir": str(out)}]})
    built = build_pipeline(spec)

    class Exploding(RobotSink):
        def write_result(self, result):
            raise RuntimeError("disk full")

    built.sinks.append(Exploding())
    with pytest.raises(RuntimeError):
        run_offline(built, show_progress=False)
    assert not (out / "mink").exists()
    assert not any(out.glob(".retargetkit-partial*"))


def _built_with_files(out: Path):
    from retargetkit.pipeline import build_pipeline, parse_pipeline

    spec = parse_pipeline({"source": {"type": "bvh", "path": str(DEMO), "stop": 1.0}, "robot": "torobo",
                           "retargeters": [{"type": "mink"}], "sinks": [{"type": "files", "dir": str(out)}]})
    return build_pipeline(spec)


def test_sink_metrics_are_declared_and_reach_every_sink(tmp_path):
    """A sink's metrics() are merged before any write_result: a sink after the files sink still gets its figures
    into metrics.json, and every sink's write_result sees the merged metrics."""
    from retargetkit.pipeline import run_offline
    from retargetkit.sink import RobotSink

    seen = []

    class Measuring(RobotSink):
        def metrics(self, result):
            assert "measuring" not in result.metrics  # declared, the runner merges
            return {"measuring": {"frames": result.trajectory.n_frames}}

        def write_result(self, result):
            seen.append(dict(result.metrics))

    out = tmp_path / "out"
    built = _built_with_files(out)
    built.sinks.append(Measuring())  # after the files sink
    results = run_offline(built, show_progress=False)
    m = json.loads((out / "mink" / "metrics.json").read_text())
    assert m["measuring"] == {"frames": 50} == results[0].metrics["measuring"]
    assert "ee_error_cm" in m and list(m)[-1] == "measuring"
    assert len(seen) == 1 and seen[0]["measuring"] == {"frames": 50}


def test_a_metrics_key_two_sinks_claim_is_an_error(tmp_path):
    from retargetkit.errors import RetargetkitError
    from retargetkit.pipeline import run_offline
    from retargetkit.sink import RobotSink

    class Claims(RobotSink):
        def __init__(self, key):
            self.key = key

        def metrics(self, result):
            return {self.key: 1}

    out = tmp_path / "out"
    built = _built_with_files(out)
    built.sinks += [Claims("x"), Claims("x")]
    with pytest.raises(RetargetkitError, match=r"'x' of result 'mink' is claimed by both sinks\[1\] \(Claims\) and "
                                               r"sinks\[2\] \(Claims\)"):
        run_offline(built, show_progress=False)
    assert not (out / "mink").exists()
    built = _built_with_files(out)
    built.sinks.append(Claims("ee_error_cm"))  # the evaluation's own key
    with pytest.raises(RetargetkitError, match="claimed by both the evaluation and sinks"):
        run_offline(built, show_progress=False)


def test_a_sink_of_the_old_abc_keeps_working(tmp_path):
    """A sink written before metrics() existed: only write_result; figures it adds there stay in the results
    (with a DeprecationWarning), and the files sink before it is unaffected."""
    from retargetkit.pipeline import run_offline
    from retargetkit.sink import RobotSink

    class OldStyle(RobotSink):
        def write_result(self, result):
            result.metrics["old"] = 1

    out = tmp_path / "out"
    built = _built_with_files(out)
    built.sinks.append(OldStyle())
    with pytest.warns(DeprecationWarning, match=r"OldStyle.write_result added metrics \['old'\]"):
        results = run_offline(built, show_progress=False)
    assert results[0].metrics["old"] == 1
    assert (out / "mink" / "joints.csv").is_file() and "ee_error_cm" in json.loads((out / "mink" / "metrics.json").read_text())
