"""The gan retargeter on another profile's skeleton: a Bandai-layout model fed mocopi motions (tiny model, no runs/)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from retargetkit import registry  # noqa: E402
from retargetkit.formats.bvh import read_bvh  # noqa: E402
from retargetkit.context import BuildContext  # noqa: E402
from retargetkit.errors import CheckpointError  # noqa: E402
from retargetkit.humans.profiles import with_profile  # noqa: E402
from test_gan import _tiny_config, _tiny_datasets, bandai_like, upper  # noqa: E402,F401  (fixtures)

DEMO = Path(__file__).resolve().parents[1] / "retargetkit" / "data" / "demo.bvh"


@pytest.fixture(scope="module")
def model(tmp_path_factory, upper, robot):
    """An untrained model of the test Bandai-layout human (weights do not matter here), saved for inference."""
    from retargetkit_gan.training.trainer import Trainer

    cfg = _tiny_config(tmp_path_factory.mktemp("gan_inputs"))
    tr = Trainer(cfg, progress=False, datasets=_tiny_datasets(upper, robot, np.random.default_rng(1)))
    tr.save()
    return tr.run_dir / "model.safetensors"


@pytest.fixture(scope="module")
def demo():
    m = read_bvh(str(DEMO))
    return m.with_skeleton(with_profile(m.skeleton, "mocopi"))


def build(model, robot, human):
    return registry.build("retargeter", "gan", {"checkpoint": str(model)}, BuildContext(robot=robot, human=human, fps=50.0))


def test_mocopi_input_is_adapted_and_in_range(model, robot, demo, caplog):
    with caplog.at_level(logging.INFO, logger="retargetkit.gan"):
        g = build(model, robot, demo.skeleton)
    assert sum("adapted by roles" in r.getMessage() for r in caplog.records) == 1  # said once, at build time
    assert g._input.adapter is not None and g.upper.skeleton.names[0] == "Hips"
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    clip = demo.slice(0, 120)
    traj = g.retarget(clip)
    assert traj.q.shape == (clip.n_frames, robot.n_joints) and np.isfinite(traj.q).all()
    assert ((traj.q >= lo - 1e-9) & (traj.q <= hi + 1e-9)).all()
    g.reset()
    qs = np.array([g.step(clip.slice(t, t + 1)) for t in range(12)])
    assert np.isfinite(qs).all() and ((qs >= lo - 1e-9) & (qs <= hi + 1e-9)).all()
    # the model's own layout goes in as it is
    assert build(model, robot, bandai_like())._input.adapter is None


def test_skeleton_without_the_models_roles_is_refused(model, robot, demo):
    sk = demo.skeleton
    roles = {r: j for r, j in sk.roles.items() if r not in ("neck", "left_shoulder")}
    with pytest.raises(CheckpointError, match="lacks roles neck, left_shoulder"):
        build(model, robot, sk.with_roles(roles, sk.end_effectors, sk.spine_chain, sk.profile))
