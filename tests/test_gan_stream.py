"""The gan retargeter's fast streaming step equals the reference computation (retargetkit_gan.fast)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from retargetkit.kinematics import rotations as rot  # noqa: E402
from retargetkit.kinematics.motion import Motion  # noqa: E402
from test_gan import bandai_like, tpose_reference, upper  # noqa: E402,F401  (fixtures)

TOL = 1e-4  # rad
# float32 rounding (~1e-6 in the network's quaternions, in either path) moves a twist angle by about
# 2e-6 / h with h = hypot(w, v.a): on the random model h drops to 0.02 on some frames, so there the
# bound is relaxed in proportion; the trained checkpoint is held to TOL everywhere
H_OK = 0.1


def _random_checkpoint(path: Path, upper, robot, root: str) -> Path:
    """A tiny-model checkpoint with random weights, biases and statistics (stds down to 1e-3)."""
    from retargetkit_gan import checkpoint as ckpt
    from retargetkit_gan.model import GANSetup, ModelConfig

    torch.manual_seed(0)
    cfg = ModelConfig(root=root)
    s = GANSetup(robot, upper, cfg, "cpu", with_discriminators=False)
    rng = np.random.default_rng(1)
    with torch.no_grad():
        for name, p in s.G.named_parameters():
            p.add_(torch.randn_like(p) * (0.1 if name.endswith("bias") else 0.3 * p.abs().mean() + 1e-3))
    C_h, C_r = s.dom_h.n_channels, s.dom_r.n_channels
    t = ckpt.module_state("G", s.G)
    t["stats.human.mean"] = torch.tensor(rng.normal(0, 0.3, C_h), dtype=torch.float32)
    t["stats.human.std"] = torch.tensor(10 ** rng.uniform(-3, 0, C_h), dtype=torch.float32)
    t["stats.robot.mean"] = torch.tensor(rng.normal(0, 0.3, C_r), dtype=torch.float32)
    t["stats.robot.std"] = torch.tensor(10 ** rng.uniform(-2, 0, C_r), dtype=torch.float32)
    meta = s.identity_meta()
    meta["kind"] = "model"
    ckpt.save(path, t, meta)
    return path


def _motion(sk, T: int, fps: float, seed: int) -> Motion:
    """Smooth motion with large rotations (hemisphere changes, limits) and a wandering root."""
    rng = np.random.default_rng(seed)
    base = tpose_reference(sk, noise=0.0).rotations[0]
    t = np.arange(T)[:, None] / fps
    ax = rng.normal(size=(sk.n_joints, 3))
    ax /= np.linalg.norm(ax, axis=-1, keepdims=True)
    ang = 1.5 * np.sin(2 * np.pi * (0.2 + 0.8 * rng.random(sk.n_joints)) * t + 6 * rng.random(sk.n_joints))
    q = rot.multiply(base[None], rot.from_axis_angle(ax[None], ang))
    root = np.cumsum(rng.normal(size=(T, 3)), 0) + np.array([0.0, 90.0, 0.0])
    return Motion(sk, q, root, fps)


def _build(robot, sk, checkpoint, stream):
    from retargetkit import registry
    from retargetkit.context import BuildContext

    # the network's two streaming paths, without the refinement (which amplifies 1e-5 differences)
    return registry.build("retargeter", "gan", {"checkpoint": str(checkpoint), "stream": stream, "stream_refine": False},
                          BuildContext(robot=robot, human=sk, fps=30.0))


def _stream_both(fast, ref, motion, steps, context=1, conditioned=False):
    """Largest |fast - reference| over the steps (rad); with ``conditioned`` scaled by
    ``min(1, h / H_OK)`` per joint (see H_OK)."""
    fast.reset()
    ref.reset()
    worst = 0.0
    for i in range(steps):
        t = i % motion.n_frames
        m = motion.slice(max(0, t - context + 1), t + 1)
        a, b = fast.step(m), ref.step(m)
        assert np.isfinite(a).all()
        d = np.abs(a - b)
        if conditioned:
            q = ref._translate(ref._ring[ref._head:ref._head + ref.window][None])[0][-1]
            h = fast._frame_angles.raw(q)[2]
            d = d * np.minimum(1.0, h / H_OK)
        worst = max(worst, float(np.max(d)))
    assert fast._beyond == ref._beyond
    return worst


@pytest.mark.parametrize("root", ["none", "window"])
def test_fast_step_equals_reference_random_model(tmp_path, upper, robot, root):
    from retargetkit_gan.fast import FrameFeatures

    sk = bandai_like()
    path = _random_checkpoint(tmp_path / "random.safetensors", upper, robot, root)
    fast, ref = _build(robot, sk, path, "fast"), _build(robot, sk, path, "reference")
    assert fast._net is not None and ref._net is None
    # only the last frame's receptive field of the decoder is computed
    assert fast._net.dec_frames == [7, 5, 1]
    # features of one frame, incl. the root channels
    m = _motion(sk, 40, 30.0, 3)
    ff = FrameFeatures(fast.upper, fast.setup.dom_h, sk)
    for t in range(0, 40, 3):
        np.testing.assert_allclose(ff(m.slice(t, t + 1)), ref._features(m.slice(t, t + 1))[0], atol=1e-12)
    # the network: the last frame of the whole-window translation
    rng = np.random.default_rng(4)
    feat = ref._features(_motion(sk, 64, 30.0, 5))
    for _ in range(3):
        w = feat * np.repeat(np.where(rng.random(ref.n_slots) < 0.3, -1.0, 1.0), 4)[None]
        np.testing.assert_allclose(fast._net(np.ascontiguousarray(w)), ref._translate(w[None])[0][-1], atol=2e-5)
    # whole streaming steps: the model's rate, faster input (not every step pushes), slower input
    # (some steps push twice), several frames per call
    for fps, context in ((30.0, 1), (60.0, 1), (24.0, 4)):
        worst = _stream_both(fast, ref, _motion(sk, 90, fps, 6), 100, context, conditioned=True)
        assert worst <= TOL, (fps, worst)


def test_stream_mode_is_checked(tmp_path, upper, robot):
    from retargetkit.errors import ConfigError

    path = _random_checkpoint(tmp_path / "random.safetensors", upper, robot, "none")
    with pytest.raises(ConfigError):
        _build(robot, bandai_like(), path, "fastest")


def test_fast_step_equals_reference_shipped_model(robot):
    from conftest import shared_path
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import with_profile

    from retargetkit_gan.retargeter import default_checkpoint

    model = default_checkpoint(robot)  # the bundle's shipped model
    if model is None:
        pytest.skip("the torobo bundle ships no GAN model")
    clips = sorted(shared_path("data", "human", "bandai2").glob("dataset-2_wave-both-hands_normal_*.bvh"))
    if not clips:
        pytest.skip("no bandai clip")
    motion = read_bvh(clips[0])
    motion = motion.with_skeleton(with_profile(motion.skeleton))
    fast, ref = _build(robot, motion.skeleton, model, "fast"), _build(robot, motion.skeleton, model, "reference")
    worst = _stream_both(fast, ref, motion, 150)
    assert worst <= TOL, worst
