"""What the CLI fuzzers share (tests/test_robot_init_fuzz.py, tests/test_pipeline_fuzz.py): hypothesis
settings, the in-process CLI under a hard deadline, what an acceptable failure looks like, and edits of
YAML documents.

The default run is derandomised (the same examples every run, so a CI failure comes with the commit that
caused it); the ``slow`` variants (``pytest -m slow``) draw ten times as many, at random.
``RETARGETKIT_FUZZ_EXAMPLES=N`` sets the count of both.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import math
import os
import re
import signal
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

EXAMPLES = int(os.environ.get("RETARGETKIT_FUZZ_EXAMPLES", "200"))
DEADLINE_S = 30.0  # per CLI call: longer is a hang and fails the example

#: a crash of our code reported as a message (``Type: message``: the contract report's, a batch row's, a
#: held retargeter's) rather than a finding
CRASH = re.compile(r"\b(IndexError|KeyError|TypeError|ValueError|AttributeError|ZeroDivisionError|RecursionError|"
                   r"OverflowError|FloatingPointError|LinAlgError|UnboundLocalError|NameError|StopIteration|"
                   r"MemoryError|RuntimeError|AssertionError|UnicodeError\w*|NotImplementedError):")


def fuzz_settings(slow: bool):
    """``max_examples`` of :data:`EXAMPLES` (ten times that, at random, for ``slow``), no timing deadline
    (:func:`hard_deadline` guards hangs)."""
    return settings(max_examples=EXAMPLES * (10 if slow else 1), deadline=None, derandomize=not slow,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


class Hang(BaseException):
    """A CLI call ran past its deadline (a BaseException: the code's ``except Exception`` must not swallow it)."""


@contextlib.contextmanager
def hard_deadline(seconds: float):
    """Raise :class:`Hang` in the main thread after ``seconds``."""
    def on_alarm(signum, frame):
        raise Hang(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def cli(*args: str, deadline: float = DEADLINE_S) -> tuple[int, str, str]:
    """``retargetkit ARGS`` in-process: exit code, stdout, stderr (an exception escaping ``main`` fails the
    example with its traceback)."""
    from retargetkit.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), hard_deadline(deadline):
        code = main(list(args))
    return code, out.getvalue(), err.getvalue()


def assert_one_error_line(code: int, err: str) -> None:
    """Exit 2 and one ``error:`` line naming what is wrong, not a crash (``error: unexpected ...``, ``TypeError: ...``)."""
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), (code, err)
    assert not lines[0].startswith("error: unexpected") and not CRASH.search(lines[0]), lines[0]


_count = itertools.count()


def fresh(tmp: Path) -> Path:
    """A new folder under ``tmp`` per example (bundles and outputs are cached or kept by path)."""
    d = tmp / f"ex{next(_count)}"
    d.mkdir()
    return d


def forget_bundles() -> None:
    """Empty the loaded-bundle cache (a bundle per example would pile up)."""
    from retargetkit.robots import discovery

    discovery._bundle_cache.clear()


@contextlib.contextmanager
def working_dir(d: Path):
    """Run in ``d`` (MuJoCo writes MUJOCO_LOG.TXT into the working directory; relative outputs land there)."""
    cwd = os.getcwd()
    os.chdir(d)
    try:
        yield d
    finally:
        os.chdir(cwd)


# -- edits of YAML documents ------------------------------------------------------------------------
YAML_VALUES = st.one_of(
    st.sampled_from([None, True, False, 0, -1, 1e309, -1e309, math.nan, 1e300, "", "nan", "x", [], {}, [1, 2], [[1]],
                     {"a": 1}, [math.nan, 0, 0], [0, 0, 1e309], "left_hand", "torso", "world", "../../x", "/", "~",
                     "mink", "bvh", "files", 10**30, -10**30, "1e309", "0x10"]),
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**20, 10**20), st.text(max_size=8),
)
NEW_KEYS = st.sampled_from(["bogus", "Name", "default", "left", "x y", 1, None, True, "type", "name", "path", "robot"])


def key_paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Key paths of every node below ``node`` (dict keys and list indices)."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out += key_paths(v, prefix + (k,))
    return out


def _at(doc: Any, path: tuple) -> Any:
    for k in path:
        doc = doc[k]
    return doc


def mutate_yaml_data(data, doc: Any, most: int = 4) -> Any:
    """1 to ``most`` edits of a YAML document, drawn by hypothesis: keys deleted, renamed or added, values
    replaced (wrong types, NaN, huge), values wrapped in a mapping or a list, list items duplicated. Half the
    edits go to a leaf (a value deep in the document, where a well-formed file reaches the code that uses it)."""
    for _ in range(data.draw(st.integers(1, most), label="n_edits")):
        paths = key_paths(doc)
        if not paths or not isinstance(doc, (dict, list)):
            return data.draw(YAML_VALUES, label="whole")
        leaves = [p for p in paths if not isinstance(_at(doc, p), (dict, list))]
        if leaves and data.draw(st.booleans(), label="leaf"):
            paths = leaves
        path = paths[data.draw(st.integers(0, len(paths) - 1), label="path")]
        node = _at(doc, path[:-1])
        key = path[-1]
        kind = data.draw(st.sampled_from(["delete", "replace", "rename", "add", "nest", "duplicate"]), label="edit")
        if kind == "delete":
            del node[key]
        elif kind == "replace":
            node[key] = data.draw(YAML_VALUES, label="value")
        elif kind == "rename" and isinstance(node, dict):
            node[data.draw(NEW_KEYS, label="new_key")] = node.pop(key)
        elif kind == "add" and isinstance(node, dict):
            node[data.draw(NEW_KEYS, label="new_key")] = data.draw(YAML_VALUES, label="value")
        elif kind == "nest":
            node[key] = {"nested": node[key]} if data.draw(st.booleans(), label="as_map") else [node[key]]
        elif kind == "duplicate" and isinstance(node, list):
            node.append(node[key])
    return doc
