"""Fuzzing pipeline files for ``retargetkit run``, ``batch`` and ``teleop``.

Valid pipelines (a 5-frame clip of the demo onto Torobo, IK retargeters, files / udp / mujoco sinks,
``safety:`` and ``teleop:`` sections, a mocopi source for teleop) are mutated: keys deleted, renamed or
added, values of the wrong type, NaN, huge or negative, values nested one level deeper, list items
duplicated, ``--set`` overrides, and the YAML text itself broken (tabs, unclosed brackets, duplicate keys,
anchors, an alias bomb). Whatever the file, the command succeeds or exits non-zero with one line (``error:``
on exit 2; ``failed: CLIP: ...`` for batch's one clip; one ``error:`` per held retargeter or failed sink for
teleop) naming what is wrong, never a traceback, a crash's ``TypeError: ...`` or a hang.

The CLI runs in-process (:mod:`fuzzing`); batch runs its clip in this process, not in a worker (the
pipeline and the clip are the same), and teleop waits at most 0.3 s for a live source's first frame.
"""

from __future__ import annotations

import copy
import re
import shutil
from pathlib import Path

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import (CRASH, assert_one_error_line, cli, forget_bundles, fresh, fuzz_settings, key_paths, mutate_yaml_data,
                     working_dir)

DEMO = Path(__file__).resolve().parents[1] / "retargetkit" / "data" / "demo.bvh"
COMMANDS = ("run", "batch", "teleop")


def tiny_clip(path: Path, frames: int = 5) -> Path:
    """The demo clip's first ``frames`` frames (0.1 s at 50 fps)."""
    lines = DEMO.read_text().splitlines()
    m = lines.index("MOTION")
    path.write_text("\n".join(lines[:m + 1] + [f"Frames: {frames}"] + lines[m + 2:m + 3 + frames]) + "\n")
    return path


def bases(clip: Path, out: str) -> dict[str, list[dict]]:
    """Valid pipelines per command (``out``: the output folder, relative to the working directory), with
    many of their keys written out so that edits reach them."""
    src = {"type": "bvh", "path": str(clip)}
    mink = {"type": "mink", "iterations": 2, "first_frame_iterations": 5, "damping": 5.0, "tolerance": 1e-4,
            "velocity_scale": 1.0, "offline_velocity": "nearest", "self_collision": True, "collision_margin": 0.01,
            "collision_distance": 0.05, "heading": "per_frame", "heading_tau": 1.0, "scale": {"all": 1.0},
            "weights": {"head": 8.0, "left_hand": 2.0, "posture": 0.1}, "gains": {"position": 1.0}, "up": None}
    run = [{"source": dict(src), "robot": "torobo", "retargeters": [{"type": "mink"}],
            "sinks": [{"type": "files", "dir": out}]},
           {"name": "fuzz", "description": "a pipeline", "source": {**src, "start": 0.0, "stop": 0.08, "fps": 25,
                                                                     "profile": "mocopi"},
            "robot": "torobo", "retargeters": [{"type": "placo", "name": "p", "iterations": 2}, mink],
            "sinks": [{"type": "files", "dir": out, "bvh": False}, {"type": "udp", "to": "127.0.0.1:9"},
                      {"type": "mujoco", "mode": "kinematic", "frames": 2, "width": 64, "height": 48}]}]
    batch = [{"source": {**src, "start": 0.0, "fps": 50}, "robot": "torobo", "retargeters": [mink]}]
    teleop = [{"source": dict(src), "robot": "torobo", "retargeters": [{"type": "mink", "iterations": 2}],
               "safety": {"enabled": True, "margin": 0.02, "velocity_scale": 1.0, "acceleration_scale": 1.0,
                          "watchdog_s": 0.25, "hold_s": 1.0, "home_speed": 0.3, "startup_speed_scale": 0.25,
                          "startup_s": 5.0, "self_collision": True, "collision_margin": 0.005, "brake_scale": 0.9},
               "teleop": {"rate": 25, "record": None, "duration": None, "loop": False, "max_failures": 10},
               "sinks": [{"type": "files", "dir": out}]},
              {"source": {"type": "mocopi", "bind": "127.0.0.1", "port": 0, "allow": ["127.0.0.1"], "timeout": 0.2,
                          "fps": 50.0, "queue": 256},
               "robot": "torobo", "retargeters": [{"type": "mink"}], "teleop": {"rate": 50},
               "sinks": [{"type": "udp", "to": "127.0.0.1:9", "retargeter": "mink"}]}]
    return {"run": run, "batch": batch, "teleop": teleop}


# -- the YAML text ------------------------------------------------------------------------------------
#: a mapping whose aliases expand to 9^9 strings ("billion laughs")
BOMB = "{a: &a [x, x, x, x, x, x, x, x, x], " + ", ".join(
    f"{k}: &{k} [{', '.join([f'*{p}'] * 9)}]" for p, k in zip("abcdefgh", "bcdefghi")) + "}"


SPECIAL = {"bomb": BOMB, "deep": "[" * 3000 + "]" * 3000, "recursive": "&r {a: [*r]}"}
PLACEHOLDER = "SPECIALVALUE"


def special_value(data, doc) -> str | None:
    """Sometimes (1 in 6) a top-level value to replace by an alias bomb, a value nested 3000 deep or one that
    contains itself: the text to put where :data:`PLACEHOLDER` is."""
    if not isinstance(doc, dict) or data.draw(st.integers(0, 5), label="special") != 0:
        return None
    key = data.draw(st.sampled_from(["safety", "teleop", "description", "retargeters", "source", "sinks"]), label="key")
    doc[key] = PLACEHOLDER
    return SPECIAL[data.draw(st.sampled_from(sorted(SPECIAL)), label="what")]


def mutate_text(data, text: str) -> str:
    """1 or 2 edits of the file's text: YAML syntax broken, a key duplicated, an undefined alias, odd characters."""
    for _ in range(data.draw(st.integers(1, 2), label="n_text_edits")):
        kind = data.draw(st.sampled_from(["tab", "unclosed", "duplicate_key", "alias", "truncate", "bytes",
                                          "document"]), label="text_edit")
        lines = text.splitlines() or [""]
        i = data.draw(st.integers(0, len(lines) - 1), label="line")
        if kind == "tab":
            lines[i] = "\t" + lines[i]
        elif kind == "unclosed":
            lines[i] += data.draw(st.sampled_from(["[", "{", "'", '"', ": :", "- ", "&", "*", "!!python/object:os.system"]),
                                  label="junk")
        elif kind == "duplicate_key":
            lines.append(lines[i])
        elif kind == "alias":
            lines.append("extra: *nowhere")
        elif kind == "truncate":
            text = text[: data.draw(st.integers(0, len(text)), label="cut")]
            continue
        elif kind == "bytes":
            lines[i] += data.draw(st.sampled_from(["\x00", "\ufeff", "\xed\xb3\xbf", "\x85", "\u2028"]), label="char")
        else:
            lines.append(data.draw(st.sampled_from(["---", "...", "--- !!map", "%YAML 1.1"]), label="marker"))
        text = "\n".join(lines) + "\n"
    return text


def overrides(data, doc) -> list[str]:
    """1 or 2 ``--set KEY=VALUE`` arguments."""
    out = []
    for _ in range(data.draw(st.integers(1, 2), label="n_set")):
        known = [".".join(str(k) if isinstance(k, str) else f"[{k}]" for k in p).replace(".[", "[")
                 for p in key_paths(doc)] if isinstance(doc, (dict, list)) else []
        odd = ["", ".", "a..b", "[0]", "retargeters[9].x", "sinks[-1]", "source.path.x", "x[0][1]", "retargeters[0][0]",
               "teleop.rate.x"]
        key = data.draw(st.sampled_from(known if known and data.draw(st.booleans(), label="known_key") else odd),
                        label="set_key")
        value = data.draw(st.sampled_from(["", "null", "nan", "1e309", "[", "{a: 1}", "-1", "x", "[1, 2]", "true",
                                           "'unterminated", "*alias"]), label="set_value")
        out += ["--set", key if data.draw(st.integers(0, 4), label="equals") == 0 else f"{key}={value}"]
    return out


# -- running ------------------------------------------------------------------------------------------
TELEOP_LINE = re.compile(r"^(error: |waiting for |teleop: stopped before)")


@pytest.fixture(scope="module")
def tmp(tmp_path_factory) -> Path:
    """The examples' folder, also the working directory (relative outputs land there)."""
    with working_dir(tmp_path_factory.mktemp("pipeline_fuzz")) as d:
        yield d


@pytest.fixture(scope="module")
def clip(tmp) -> Path:
    (tmp / "clips").mkdir()
    return tiny_clip(tmp / "clips" / "tiny.bvh")


@pytest.fixture(autouse=True, scope="module")
def in_process(tmp):
    """Batch: the clip in this process (the workers' pool is not under test); teleop: a live source waits
    at most 0.3 s for its first frame (no device streams here)."""
    from retargetkit.live import teleop
    from retargetkit.pipeline import batch

    def run_here(clips, workers, init_args):
        runner = batch.ClipRunner(*init_args)
        for c in clips:
            yield runner.run(c)

    real_wait = teleop.wait_for_source

    def wait_briefly(source, say, every=3.0):
        if source.live and (source.timeout is None or source.timeout > 0.3):
            source.timeout = 0.3
        return real_wait(source, say, every)

    mp = pytest.MonkeyPatch()
    mp.setattr(batch, "run_local", run_here)
    mp.setattr(teleop, "wait_for_source", wait_briefly)
    yield
    mp.undo()


def run_command(command: str, d: Path, clip: Path, text: str, extra: list[str]) -> None:
    """``retargetkit COMMAND`` on the pipeline ``text``: success, or the failure lines the module docstring lists."""
    pipeline = d / "pipeline.yaml"
    pipeline.write_text(text, encoding="utf-8", errors="surrogateescape")
    args = {"run": ["run", str(pipeline), "--quiet"],
            "batch": ["batch", str(pipeline), "--inputs", str(clip.parent), "--out", str(d / "batch"), "--quiet"],
            "teleop": ["teleop", str(pipeline), "--duration", "0.3", "--no-record", "--quiet"]}[command]
    try:
        with working_dir(d):  # relative outputs land in the example's folder
            code, out, err = cli(*args, *extra)
    finally:
        forget_bundles()
        shutil.rmtree(d, ignore_errors=True)
    assert "Traceback" not in out + err, out + err
    if code == 0:
        return
    if code == 2:
        assert_one_error_line(code, err)
        return
    assert code == 1, (code, err)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and not any(ln.startswith("error: unexpected") or CRASH.search(ln) for ln in lines), err
    if command == "batch":
        assert len(lines) == 1 and lines[0].startswith(f"failed: {clip}: "), err
    elif command == "teleop":
        assert all(TELEOP_LINE.match(ln) for ln in lines), err
    else:
        raise AssertionError(f"run exited 1: {err}")


def _mutated_pipeline(data, tmp: Path, clip: Path) -> None:
    d = fresh(tmp)
    command = data.draw(st.sampled_from(COMMANDS), label="command")
    doc = copy.deepcopy(data.draw(st.sampled_from(bases(clip, "out")[command]), label="base"))
    doc = mutate_yaml_data(data, doc, most=2)
    special = special_value(data, doc)
    text = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
    if special is not None:
        text = text.replace(PLACEHOLDER, special)
    if data.draw(st.integers(0, 3), label="break_text") == 0:
        text = mutate_text(data, text)
    run_command(command, d, clip, text, overrides(data, doc) if data.draw(st.integers(0, 3), label="set") == 0 else [])


def test_the_starting_points_are_valid(tmp, clip):
    """Unmutated, every base pipeline runs (exit 0) under each of its commands."""
    for command in COMMANDS:
        for doc in bases(clip, "out")[command]:
            d = fresh(tmp)
            (d / "p.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
            args = {"run": ["run", str(d / "p.yaml"), "--quiet"],
                    "batch": ["batch", str(d / "p.yaml"), "--inputs", str(clip.parent), "--out", str(d / "b"), "--quiet"],
                    "teleop": ["teleop", str(d / "p.yaml"), "--duration", "0.3", "--no-record", "--quiet"]}[command]
            code, out, err = cli(*args)
            if command == "teleop" and doc["source"]["type"] == "mocopi":  # nothing streams: one line, exit 2
                assert code == 2 and "no skeleton from mocopi" in err, err
            else:
                assert code == 0, (command, err)


@fuzz_settings(slow=False)
@given(data=st.data())
def test_mutated_pipelines(data, tmp, clip):
    _mutated_pipeline(data, tmp, clip)


@pytest.mark.slow
@fuzz_settings(slow=True)
@given(data=st.data())
def test_mutated_pipelines_long(data, tmp, clip):
    _mutated_pipeline(data, tmp, clip)


# -- what the fuzzer found (each fixed; kept as plain tests) -------------------------------------------
FOUND = [
    # batch read source.path of a source that is not a mapping (TypeError): a type alone is a stage, else one line
    ("batch", "source: bvh\nrobot: torobo\nretargeters: [{type: mink}]\n", 0, None),
    ("batch", "source: [bvh]\nrobot: torobo\nretargeters: [{type: mink}]\n", 2, "source: expected a mapping, got list"),
    # a key YAML reads as null / an int: batch could not hash the pipeline (TypeError)
    ("batch", "source: {type: bvh, path: CLIP}\nrobot: torobo\nretargeters: [{type: mink, weights: {null: 1}}]\n", 2,
     "retargeters[0].weights: key None is not a string (quote it"),
    # aliases that expand to 9^9 values: batch hashed them (a hang); nesting 3000 deep (RecursionError); a value that
    # contains itself (ValueError: circular reference)
    ("batch", f"safety: {BOMB}\nsource: {{type: bvh, path: CLIP}}\nrobot: torobo\nretargeters: [{{type: mink}}]\n", 2,
     "invalid YAML: its aliases expand to more than 1,000,000 values"),
    ("run", f"source: {SPECIAL['deep']}\nrobot: torobo\nretargeters: [{{type: mink}}]\n", 2, "invalid YAML: nested too deeply"),
    ("batch", "safety: &r {a: [*r]}\nsource: {type: bvh, path: CLIP}\nrobot: torobo\nretargeters: [{type: mink}]\n", 2,
     "invalid YAML: an alias refers to a mapping or list that contains it"),
    # infinite and huge numbers: OverflowError cutting the clip, a resampling to 10^12 frames/s
    ("run", "source: {type: bvh, path: CLIP, start: .inf}\nrobot: torobo\nretargeters: [{type: mink}]\n", 2,
     "source.start: expected a finite number, got inf"),
    ("run", "source: {type: bvh, path: CLIP, fps: 1e12}\nrobot: torobo\nretargeters: [{type: mink}]\n", 2,
     "source.fps: expected a number in [1.0, 1000.0], got 1000000000000.0"),
    ("teleop", "source: {type: mocopi, queue: 100000000000000000000}\nrobot: torobo\nretargeters: [{type: mink}]\n", 2,
     "source.queue: expected an integer of at most 9,223,372,036,854,775,807 in size"),
    # a cut past the clip's end: an empty motion (IndexError in the retargeter)
    ("run", "source: {type: bvh, path: CLIP, start: 5}\nrobot: torobo\nretargeters: [{type: mink}]\n", 2,
     "source.start: start 5 s leaves no frames of"),
    ("batch", "source: {type: bvh, path: CLIP, start: 0.05, stop: 0.01}\nrobot: torobo\nretargeters: [{type: mink}]\n", 1,
     "source.stop: start 0.05 s and stop 0.01 s leave no frames of"),
]


@pytest.mark.parametrize("command, text, code, message", FOUND, ids=[f"{c}-{i}" for i, (c, *_) in enumerate(FOUND)])
def test_found_by_the_fuzzer(tmp, clip, command, text, code, message):
    d = fresh(tmp)
    (d / "p.yaml").write_text(text.replace("CLIP", str(clip)))
    args = {"run": ["run", str(d / "p.yaml"), "--quiet"],
            "batch": ["batch", str(d / "p.yaml"), "--inputs", str(clip.parent), "--out", str(d / "b"), "--quiet"],
            "teleop": ["teleop", str(d / "p.yaml"), "--duration", "0.3", "--no-record", "--quiet"]}[command]
    with working_dir(d):
        got, out, err = cli(*args, deadline=20.0)
    forget_bundles()
    assert got == code, err
    if message is not None:
        assert message in err and len(err.strip().splitlines()) == 1, err
