"""A third party's robot distribution and retargeter distribution, installed into a fresh venv,
pass the contract suite there (as a third party would run it under pytest).

The fresh venv sees this environment's libraries (torch, mujoco, retargetkit ...) through a
``.pth`` file, so nothing is downloaded; the two new distributions are built and installed
into it by pip, found through their entry points only, and are absent from this environment.
"""

from __future__ import annotations

import json
import os
import subprocess
import textwrap
from pathlib import Path

import pytest

from synthetic_robots import Humanoid
from venvs import chained_venv, plugin_pyproject, write_distribution

from retargetkit.robots.generator.package import draft_bundle, write_bundle

RETARGETER_PY = '''
"""A third-party retargeter: placo's solution, low-pass filtered (a smoother for teleoperation)."""
from retargetkit import registry
from retargetkit.hookspecs import hookimpl
from retargetkit.retargeter import Retargeter
from retargetkit.trajectory import JointTrajectory


class SmoothedIK(Retargeter):
    required_roles = ()

    def __init__(self, robot, human, inner, alpha):
        super().__init__(robot, human)
        self.inner, self.alpha, self._q = inner, alpha, None

    def reset(self, q0=None):
        self.inner.reset(q0)
        self._q = None

    def step(self, motion):
        q = self.inner.step(motion)
        self._q = q if self._q is None else self._q + self.alpha * (q - self._q)
        return self.robot.clamp(self._q.copy())

    def retarget(self, motion, progress=None):
        traj = self.inner.retarget(motion, progress=progress)
        q = traj.q.copy()
        for t in range(1, len(q)):
            q[t] = q[t - 1] + self.alpha * (q[t] - q[t - 1])
        return JointTrajectory(traj.joint_names, traj.times, self.robot.clamp(q))


def build(config, context):
    inner = registry.build("retargeter", "placo", {"type": "placo"}, context)
    return SmoothedIK(context.robot, context.human, inner, float(config.get("alpha", 0.6)))


@hookimpl
def retargetkit_register_retargeters(register):
    register("smoothed_ik", build, description="placo, low-pass filtered (third party)")
'''

TEST_PY = '''
from retargetkit.testing import check_retargeter, check_robot_bundle


def test_the_robot_bundle():
    report = check_robot_bundle("acmebot", seconds=3.0)
    assert report.ok


def test_the_retargeter_on_the_robot():
    check_retargeter("smoothed_ik", "acmebot", seconds=3.0)


def test_the_retargeter_on_torobo():
    check_retargeter("smoothed_ik", "torobo", seconds=3.0)
'''


@pytest.fixture(scope="module")
def fresh_python(tmp_path_factory) -> Path:
    return chained_venv(tmp_path_factory.mktemp("third_party") / "venv")


def _run(python: Path, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PIP_NO_INDEX"] = "1"
    return subprocess.run([str(python), *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=900)


def test_third_party_robot_and_retargeter_pass_in_a_fresh_venv(fresh_python, tmp_path):
    from retargetkit import registry

    # the robot: drafted by robot init from the third party's MJCF
    src = tmp_path / "acmebot.xml"
    src.write_text(Humanoid(arm_dof=6, waist=1, head=1, scale=0.8).xml())
    robot_pkg = write_bundle(draft_bundle(src, "acmebot", upper_body=True), tmp_path / "retargetkit-robot-acmebot")
    # the retargeter: its own distribution with an entry point
    rt_pkg = write_distribution(tmp_path / "acme-retargeter",
                                plugin_pyproject("acme-retargeter", "acme_retargeter", "acme", version="1.0"),
                                "acme_retargeter", textwrap.dedent(RETARGETER_PY))
    r = _run(fresh_python, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "-q", str(robot_pkg), str(rt_pkg))
    assert r.returncode == 0, r.stderr[-2000:]
    # found through entry points in the fresh venv, not here
    assert "acmebot" not in registry.all_registered("robot") and "smoothed_ik" not in registry.all_registered("retargeter")
    r = _run(fresh_python, "-m", "retargetkit.cli", "robots", "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    rows = {row["name"]: row for row in json.loads(r.stdout)["robots"]}
    assert rows["acmebot"]["distribution"] == "retargetkit-robot-acmebot" and rows["acmebot"]["error"] is None
    (tmp_path / "test_acme.py").write_text(textwrap.dedent(TEST_PY))
    r = _run(fresh_python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_acme.py", cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "3 passed" in r.stdout
