"""Forward kinematics: a hand-computed chain, batching, torch == numpy, gradcheck."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.fk import forward_kinematics, forward_kinematics_torch

from conftest import random_quats

Z = np.array([0.0, 0.0, 1.0])
X = np.array([1.0, 0.0, 0.0])

# a planar 3-joint arm: root at (1, 2, 3), two links of 2 and 1 along x
PARENTS = (-1, 0, 1)
OFFSETS = np.array([[1.0, 2.0, 3.0], [2.0, 0.0, 0.0], [1.0, 0.0, 0.0]])


def test_chain_rest_pose():
    pos, wrot = forward_kinematics(PARENTS, OFFSETS, rot.identity((3,)))
    np.testing.assert_allclose(pos, [[1, 2, 3], [3, 2, 3], [4, 2, 3]], atol=1e-15)
    np.testing.assert_allclose(wrot, rot.identity((3,)))


def test_chain_known_answer():
    # root turns 90 deg about z, the elbow another 90 deg about z
    r = np.stack([rot.from_axis_angle(Z, np.pi / 2), rot.from_axis_angle(Z, np.pi / 2), rot.identity()])
    pos, wrot = forward_kinematics(PARENTS, OFFSETS, r)
    # link 1 points along +y (length 2), link 2 along -x (length 1)
    np.testing.assert_allclose(pos, [[1, 2, 3], [1, 4, 3], [0, 4, 3]], atol=1e-12)
    np.testing.assert_allclose(rot.to_matrix(wrot[2]), rot.to_matrix(rot.from_axis_angle(Z, np.pi)), atol=1e-12)


def test_chain_known_answer_3d():
    # root 90 deg about x (y -> z), elbow 90 deg about z in the rotated frame
    offsets = np.array([[0.0, 0, 0], [0.0, 1.0, 0], [1.0, 0, 0]])
    r = np.stack([rot.from_axis_angle(X, np.pi / 2), rot.from_axis_angle(Z, -np.pi / 2), rot.identity()])
    pos, _ = forward_kinematics(PARENTS, offsets, r)
    # joint 1 at R_x(90) (0,1,0) = (0,0,1); joint 2 at that + R_x(90) R_z(-90) (1,0,0) = (0,0,1) + R_x(90)(0,-1,0)
    np.testing.assert_allclose(pos, [[0, 0, 0], [0, 0, 1], [0, 0, 0]], atol=1e-12)


def test_branching_tree_matches_matrix_reference():
    rng = np.random.default_rng(0)
    parents = (-1, 0, 1, 1, 0, 4, 2)
    t = rng.normal(size=(7, 3))
    r = random_quats(rng, (7,))
    pos, wrot = forward_kinematics(parents, t, r)
    # reference with 4x4 homogeneous matrices
    world = []
    for j, p in enumerate(parents):
        local = np.eye(4)
        local[:3, :3] = rot.to_matrix(r[j])
        local[:3, 3] = t[j]
        world.append(local if p < 0 else world[p] @ local)
    world = np.array(world)
    np.testing.assert_allclose(pos, world[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(rot.to_matrix(wrot), world[:, :3, :3], atol=1e-12)


def test_quaternion_sign_does_not_change_positions():
    r = random_quats(np.random.default_rng(9), (4, 3))
    signs = np.array([1.0, -1.0, -1.0])[:, None]
    pos, wrot = forward_kinematics(PARENTS, OFFSETS, r)
    pos2, wrot2 = forward_kinematics(PARENTS, OFFSETS, r * signs)
    np.testing.assert_allclose(pos, pos2, atol=1e-12)
    np.testing.assert_allclose(rot.to_matrix(wrot), rot.to_matrix(wrot2), atol=1e-12)


@pytest.mark.parametrize("lead", [(), (1,), (5,), (2, 3), (4, 1, 2)])
def test_batched_shapes(lead):
    rng = np.random.default_rng(1)
    r = random_quats(rng, lead + (3,))
    t = rng.normal(size=lead + (3, 3))
    pos, wrot = forward_kinematics(PARENTS, t, r)
    assert pos.shape == lead + (3, 3)
    assert wrot.shape == lead + (3, 4)
    # every batch element equals the unbatched answer
    flat_r, flat_t = r.reshape(-1, 3, 4), t.reshape(-1, 3, 3)
    for k in range(flat_r.shape[0]):
        p_k, w_k = forward_kinematics(PARENTS, flat_t[k], flat_r[k])
        np.testing.assert_allclose(pos.reshape(-1, 3, 3)[k], p_k, atol=1e-14)
        np.testing.assert_allclose(wrot.reshape(-1, 3, 4)[k], w_k, atol=1e-14)


def test_broadcast_rest_offsets_over_frames():
    r = random_quats(np.random.default_rng(2), (10, 3))
    pos, _ = forward_kinematics(PARENTS, OFFSETS, r)  # (J, 3) with (T, J, 4)
    pos2, _ = forward_kinematics(PARENTS, np.broadcast_to(OFFSETS, (10, 3, 3)), r)
    assert pos.shape == (10, 3, 3)
    np.testing.assert_array_equal(pos, pos2)
    np.testing.assert_allclose(pos[:, 0], np.broadcast_to(OFFSETS[0], (10, 3)))
    # and one pose over many translation sets
    pos3, _ = forward_kinematics(PARENTS, np.broadcast_to(OFFSETS, (4, 3, 3)), r[0])
    assert pos3.shape == (4, 3, 3)


def test_empty_batch():
    pos, wrot = forward_kinematics(PARENTS, np.zeros((0, 3, 3)), np.zeros((0, 3, 4)))
    assert pos.shape == (0, 3, 3) and wrot.shape == (0, 3, 4)


def test_bad_parents_rejected():
    with pytest.raises(ValueError):
        forward_kinematics((-1, 2, 0), OFFSETS, rot.identity((3,)))  # parent after child
    with pytest.raises(ValueError):
        forward_kinematics((-1, 0), OFFSETS, rot.identity((3,)))  # wrong count
    with pytest.raises(ValueError):
        forward_kinematics_torch((-1, 2, 0), torch.zeros(3, 3), torch.zeros(3, 4))


def test_multiple_roots():
    parents = (-1, 0, -1, 2)
    t = np.array([[0.0, 0, 0], [1.0, 0, 0], [5.0, 0, 0], [0.0, 1.0, 0]])
    r = np.stack([rot.from_axis_angle(Z, np.pi / 2)] * 4)
    pos, _ = forward_kinematics(parents, t, r)
    np.testing.assert_allclose(pos, [[0, 0, 0], [0, 1, 0], [5, 0, 0], [4, 0, 0]], atol=1e-12)


# -- torch ---------------------------------------------------------------------
def _random_case(seed: int, lead=(6,), parents=(-1, 0, 1, 1, 0, 4, 5, 2)):
    rng = np.random.default_rng(seed)
    J = len(parents)
    return parents, rng.normal(size=lead + (J, 3)), random_quats(rng, lead + (J,))


@pytest.mark.parametrize("lead", [(), (6,), (2, 3)])
def test_torch_equals_numpy(lead):
    parents, t, r = _random_case(3, lead)
    pos, wrot = forward_kinematics(parents, t, r)
    pos_t, wrot_t = forward_kinematics_torch(parents, torch.from_numpy(t), torch.from_numpy(r))
    assert tuple(pos_t.shape) == pos.shape and tuple(wrot_t.shape) == wrot.shape
    np.testing.assert_allclose(pos_t.numpy(), pos, atol=1e-12)
    np.testing.assert_allclose(wrot_t.numpy(), wrot, atol=1e-12)


def test_torch_normalises_raw_rotations():
    parents, t, r = _random_case(4)
    scale = np.random.default_rng(5).uniform(0.2, 5.0, size=r.shape[:-1] + (1,))
    pos, _ = forward_kinematics(parents, t, r)
    pos_t, _ = forward_kinematics_torch(parents, torch.from_numpy(t), torch.from_numpy(r * scale))
    np.testing.assert_allclose(pos_t.numpy(), pos, atol=1e-12)


def test_torch_float32_and_broadcast_offsets():
    parents, t, r = _random_case(6)
    offsets = t[0]
    pos, _ = forward_kinematics(parents, offsets, r)
    pos_t, _ = forward_kinematics_torch(parents, torch.tensor(offsets, dtype=torch.float32),
                                        torch.tensor(r, dtype=torch.float32))
    assert pos_t.dtype == torch.float32
    np.testing.assert_allclose(pos_t.numpy(), pos, atol=1e-5)


def test_torch_gradcheck_rotations_and_offsets():
    parents, t, r = _random_case(7, lead=(2,), parents=(-1, 0, 1, 0, 3))
    t_in = torch.tensor(t, dtype=torch.float64, requires_grad=True)
    r_in = torch.tensor(r, dtype=torch.float64, requires_grad=True)

    def f(translations, rotations):
        pos, wrot = forward_kinematics_torch(parents, translations, rotations)
        return pos, wrot

    assert torch.autograd.gradcheck(f, (t_in, r_in), eps=1e-6, atol=1e-6)


def test_torch_gradcheck_unnormalised_and_broadcast():
    parents, t, r = _random_case(8, lead=(3,), parents=(-1, 0, 1))
    offsets = torch.tensor(t[0], dtype=torch.float64, requires_grad=True)  # (J, 3) shared by frames
    raw = torch.tensor(r * 1.7, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(
        lambda o, q: forward_kinematics_torch(parents, o, q)[0], (offsets, raw), eps=1e-6, atol=1e-6
    )
    assert torch.autograd.gradcheck(
        lambda o, q: forward_kinematics_torch(parents, o, q, normalize=False)[0], (offsets, raw), eps=1e-6, atol=1e-6
    )
