"""Shared fixtures: the real data in ``../shared``, small hand-built skeletons, CLI runner."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
#: the shipped demo clip (no ../shared needed)
DEMO_BVH = REPO / "retargetkit" / "data" / "demo.bvh"


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nobody listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def demo_source():
    """A MotionSource of the shipped demo clip."""
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.source import MotionSource

    class DemoSource(MotionSource):
        def __init__(self):
            self.motion = read_bvh(DEMO_BVH)

        @property
        def skeleton(self):
            return self.motion.skeleton

        def read(self):
            return self.motion

    return DemoSource()


def default_sigint() -> None:
    """``preexec_fn`` for children that are sent Ctrl-C: a shell that started the tests in the background
    leaves SIGINT ignored, and Python then installs no KeyboardInterrupt handler."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
SHARED = Path(__file__).resolve().parents[1].parent / "shared"
HUMAN = SHARED / "data" / "human"


def shared_path(*parts: str) -> Path:
    """A path under ``../shared``; skips the calling test when it is absent."""
    p = SHARED.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"../shared not found: {p} is absent (real data lives next to the repository)")
    return p


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """``../shared`` next to the repository (skips when absent)."""
    return shared_path()


def shared_bvh_files(folder: str, what: str) -> list[Path]:
    """The BVH files of ``../shared/data/human/FOLDER``, sorted; skips the calling test when there are none."""
    d = shared_path("data", "human", folder)
    files = sorted(d.glob("*.bvh"))
    if not files:
        pytest.skip(f"../shared not found: no {what} BVH files in {d}")
    return files


@pytest.fixture(scope="session")
def mocopi_files() -> list[Path]:
    return shared_bvh_files("mocopi", "mocopi")


@pytest.fixture(scope="session")
def bandai_files() -> list[Path]:
    return shared_bvh_files("bandai2", "Bandai")


@pytest.fixture(scope="session")
def chair_bvh() -> Path:
    return shared_path("data", "human", "mocopi", "chair.bvh")


def shared_clip(rel: str, seconds: float):
    """The first ``seconds`` of ``../shared/data/human/REL`` (``bandai2/NAME.bvh``), with its profile;
    skips the calling test when the file is absent."""
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import with_profile

    motion = read_bvh(shared_path("data", "human", *rel.split("/")))
    motion = motion.with_skeleton(with_profile(motion.skeleton))
    return motion.slice(0, int(round(seconds * motion.fps)))


def load_robot(name: str = "torobo"):
    """The robot bundle ``name``: an installed robot (``torobo``, ``g1``, ``g1_upper``: shipped in robots/) or a bundle
    folder / ``robot.yaml``. A bundle that does not load fails the test, so a broken loader cannot pass for
    a missing package; the only skip is for a bundle under ``../shared`` that is absent there."""
    from retargetkit.robots.bundle import get_robot, is_bundle_path

    if is_bundle_path(name):
        p, shared = Path(name).resolve(), SHARED.resolve()
        if shared in p.parents and not p.exists():
            shared_path(*p.relative_to(shared).parts)  # skips, naming the absent path
    return get_robot(name)


@pytest.fixture(scope="session")
def robot(request):
    """The shipped Torobo bundle (see :func:`load_robot`: never skipped). Another robot for one test:
    ``@pytest.mark.parametrize("robot", ["g1_upper"], indirect=True)``."""
    return load_robot(getattr(request, "param", "torobo"))


def bvh_text(root: tuple, frame_time: str, frames: list[str]) -> str:
    """A BVH file's text, tab-indented. ``root`` and each joint below it is ``(name, offset, channels,
    below)``: the offset and channel names as written (``"0 10 0"``, ``"Zrotation Xrotation Yrotation"``),
    ``below`` a list of joints, or the offset of the joint's End Site."""
    lines = ["HIERARCHY"]

    def joint(j: tuple, depth: int) -> None:
        name, offset, channels, below = j
        pad = "\t" * depth
        lines.extend([f"{pad}{'JOINT' if depth else 'ROOT'} {name}", pad + "{", f"{pad}\tOFFSET {offset}",
                      f"{pad}\tCHANNELS {len(channels.split())} {channels}"])
        if isinstance(below, str):
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {below}", f"{pad}\t}}"])
        else:
            for child in below:
                joint(child, depth + 1)
        lines.append(pad + "}")

    joint(root, 0)
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time}", *frames]
    return "\n".join(lines) + "\n"


def sample_evenly(items: list, n: int) -> list:
    """``n`` items spread over ``items`` (deterministic)."""
    if len(items) <= n:
        return list(items)
    idx = np.linspace(0, len(items) - 1, n).round().astype(int)
    return [items[i] for i in idx]


def random_quats(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    q = rng.normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def run_cli(*args: str, python: str | os.PathLike = sys.executable, env: dict | None = None,
            cwd: str | os.PathLike | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m retargetkit.cli ARGS`` in a real subprocess."""
    full_env = dict(os.environ)
    full_env.pop("RETARGETKIT_LOAD_PLUGINS", None)
    full_env.pop("RETARGETKIT_STRICT_PLUGINS", None)
    if env:
        full_env.update(env)
    return subprocess.run(
        [str(python), "-m", "retargetkit.cli", *args],
        capture_output=True, text=True, env=full_env, cwd=cwd, timeout=timeout,
    )


def cli_json(*args: str, **kw) -> dict:
    proc = run_cli(*args, **kw)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture
def fresh_plugins(monkeypatch):
    """Reload plugins (and registries) before and after the test."""
    from retargetkit.registry import reset_plugins

    reset_plugins()
    yield monkeypatch
    reset_plugins()


def stream_trajectory(rt, motion, window: int = 4):
    """A floating-base IK retargeter's live steps over ``motion`` (each from the last ``window`` frames,
    only the past), as a trajectory with the root poses it reached."""
    from retargetkit.trajectory import JointTrajectory

    rt.reset()
    q, root = [], []
    for t in range(motion.n_frames):
        q.append(rt.step(motion.slice(max(0, t - window + 1), t + 1)))
        root.append(rt._root.copy())
    root = np.array(root)
    return JointTrajectory(rt.robot.joint_names, motion.times, np.array(q), root_pos=root[:, :3], root_quat=root[:, 3:])
