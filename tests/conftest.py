"""Shared fixtures: the real data in ``../shared``, small hand-built skeletons, CLI runner."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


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


@pytest.fixture(scope="session")
def mocopi_files() -> list[Path]:
    d = shared_path("data", "human", "mocopi")
    files = sorted(d.glob("*.bvh"))
    if not files:
        pytest.skip(f"../shared not found: no mocopi BVH files in {d}")
    return files


@pytest.fixture(scope="session")
def bandai_files() -> list[Path]:
    d = shared_path("data", "human", "bandai2")
    files = sorted(d.glob("*.bvh"))
    if not files:
        pytest.skip(f"../shared not found: no Bandai BVH files in {d}")
    return files


@pytest.fixture(scope="session")
def chair_bvh() -> Path:
    return shared_path("data", "human", "mocopi", "chair.bvh")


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
