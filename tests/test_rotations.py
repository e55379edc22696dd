"""Quaternion / Euler utilities: round trips for all BVH orders, gimbal lock, swing-twist."""

from __future__ import annotations

import numpy as np
import pytest

from retargetkit.kinematics import rotations as rot

from conftest import random_quats

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
TOL = 1e-12


def axis_matrix(axis: str, deg: np.ndarray) -> np.ndarray:
    """Rotation matrix about a coordinate axis, written out by hand (independent of the module)."""
    a = np.deg2rad(np.asarray(deg, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    rows = {
        "X": [[o, z, z], [z, c, -s], [z, s, c]],
        "Y": [[c, z, s], [z, o, z], [-s, z, c]],
        "Z": [[c, -s, z], [s, c, z], [z, z, o]],
    }[axis]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def euler_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """R = R_a0 @ R_a1 @ R_a2 (intrinsic, BVH channel order)."""
    angles = np.asarray(angles, dtype=np.float64)
    return axis_matrix(order[0], angles[..., 0]) @ axis_matrix(order[1], angles[..., 1]) @ axis_matrix(order[2], angles[..., 2])


def rotation_error(qa: np.ndarray, qb: np.ndarray) -> float:
    """Largest matrix difference: compares rotations, so q and -q are equal."""
    return float(np.abs(rot.to_matrix(qa) - rot.to_matrix(qb)).max())


def test_axis_matrix_is_right_handed():
    # R_Z(90) takes x to y, R_X(90) takes y to z, R_Y(90) takes z to x
    np.testing.assert_allclose(axis_matrix("Z", 90) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(axis_matrix("X", 90) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(axis_matrix("Y", 90) @ [0, 0, 1], [1, 0, 0], atol=1e-15)


# -- from_euler against an independent matrix product --------------------------------
@pytest.mark.parametrize("order", ORDERS)
def test_from_euler_matches_matrix_product(order):
    rng = np.random.default_rng(0)
    angles = rng.uniform(-180, 180, size=(200, 3))
    q = rot.from_euler(angles, order)
    np.testing.assert_allclose(rot.to_matrix(q), euler_matrix(angles, order), atol=TOL)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=TOL)


@pytest.mark.parametrize("order", ORDERS)
def test_from_euler_radians(order):
    angles = np.array([[10.0, -20.0, 30.0]])
    np.testing.assert_allclose(
        rot.from_euler(np.deg2rad(angles), order, degrees=False), rot.from_euler(angles, order), atol=TOL
    )


def test_from_euler_single_axis_known_quaternion():
    q = rot.from_euler([90.0, 0.0, 0.0], "ZXY")
    np.testing.assert_allclose(q, [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], atol=TOL)
    np.testing.assert_allclose(rot.rotate(q, [1.0, 0, 0]), [0, 1, 0], atol=TOL)


def test_bad_order_rejected():
    with pytest.raises(ValueError):
        rot.from_euler([0, 0, 0], "XY")
    with pytest.raises(ValueError):
        rot.from_euler([0, 0, 0], "XYW")
    with pytest.raises(ValueError):
        rot.to_euler(rot.identity(), "XYX")


# -- Euler <-> quaternion round trips -------------------------------------------------
@pytest.mark.parametrize("order", ORDERS)
def test_euler_round_trip_random(order):
    rng = np.random.default_rng(1)
    angles = rng.uniform(-180, 180, size=(500, 3))
    q = rot.from_euler(angles, order)
    back = rot.to_euler(q, order)
    assert back.shape == angles.shape
    assert rotation_error(rot.from_euler(back, order), q) < TOL


@pytest.mark.parametrize("order", ORDERS)
def test_euler_round_trip_recovers_angles_in_principal_range(order):
    rng = np.random.default_rng(2)
    angles = np.stack(
        [rng.uniform(-179, 179, 300), rng.uniform(-89, 89, 300), rng.uniform(-179, 179, 300)], axis=-1
    )
    np.testing.assert_allclose(rot.to_euler(rot.from_euler(angles, order), order), angles, atol=1e-9)


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("middle", [90.0, -90.0, 90.0 - 1e-7, -90.0 + 1e-7, 89.999, -89.999,
                                    90.0 - 1e-10, 90.0 - 1e-12])
def test_euler_round_trip_gimbal_lock(order, middle):
    rng = np.random.default_rng(3)
    n = 200
    angles = np.stack([rng.uniform(-180, 180, n), np.full(n, middle), rng.uniform(-180, 180, n)], axis=-1)
    q = rot.from_euler(angles, order)
    back = rot.to_euler(q, order)
    assert np.all(np.isfinite(back))
    # the rotation (not the angles, which are not unique here) is reproduced
    assert rotation_error(rot.from_euler(back, order), q) < 1e-12
    np.testing.assert_allclose(euler_matrix(back, order), rot.to_matrix(q), atol=1e-12)
    np.testing.assert_allclose(np.abs(back[:, 1]), abs(middle), atol=1e-6)


@pytest.mark.parametrize("order", ORDERS)
def test_gimbal_lock_puts_rotation_in_first_angle(order):
    angles = np.array([[30.0, 90.0, 20.0], [30.0, -90.0, 20.0]])
    back = rot.to_euler(rot.from_euler(angles, order), order)
    np.testing.assert_allclose(back[:, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(back[:, 1]), 90.0, atol=1e-9)


@pytest.mark.parametrize("order", ORDERS)
def test_to_euler_of_identity_and_batched_shape(order):
    np.testing.assert_allclose(rot.to_euler(rot.identity(), order), [0, 0, 0], atol=TOL)
    q = random_quats(np.random.default_rng(4), (2, 3, 5))
    back = rot.to_euler(q, order)
    assert back.shape == (2, 3, 5, 3)
    assert rotation_error(rot.from_euler(back, order), q) < TOL


# -- matrices -----------------------------------------------------------------------
def test_matrix_round_trip():
    q = random_quats(np.random.default_rng(5), (50, 7))
    m = rot.to_matrix(q)
    assert m.shape == (50, 7, 3, 3)
    np.testing.assert_allclose(m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape), atol=TOL)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=TOL)
    back = rot.from_matrix(m)
    assert back.shape == q.shape
    assert np.all(back[..., 0] >= 0)
    np.testing.assert_allclose(back, q * np.sign(q[..., :1]), atol=1e-12)
    np.testing.assert_allclose(rot.to_matrix(back), m, atol=TOL)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_from_matrix_half_turns_and_identity(axis):
    # trace -1: the branches that do not divide by w
    m = -np.eye(3)
    m[axis, axis] = 1.0
    q = rot.from_matrix(m)
    expected = np.zeros(4)
    expected[1 + axis] = 1.0
    np.testing.assert_allclose(q, expected, atol=TOL)
    np.testing.assert_allclose(rot.from_matrix(np.eye(3)), [1, 0, 0, 0], atol=TOL)


def test_matrix_rotates_like_quaternion():
    rng = np.random.default_rng(6)
    q = random_quats(rng, (100,))
    v = rng.normal(size=(100, 3))
    np.testing.assert_allclose(rot.rotate(q, v), np.einsum("nij,nj->ni", rot.to_matrix(q), v), atol=TOL)


def test_multiply_composes_and_conjugate_inverts():
    rng = np.random.default_rng(7)
    a, b = random_quats(rng, (20,)), random_quats(rng, (20,))
    np.testing.assert_allclose(rot.to_matrix(rot.multiply(a, b)), rot.to_matrix(a) @ rot.to_matrix(b), atol=TOL)
    np.testing.assert_allclose(rot.multiply(a, rot.conjugate(a)), rot.identity((20,)), atol=TOL)


def test_normalize_zero_is_identity():
    q = rot.normalize(np.array([[0.0, 0, 0, 0], [2.0, 0, 0, 0], [0, 0, 3.0, 4.0]]))
    np.testing.assert_allclose(q, [[1, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0.6, 0.8]])


def test_from_axis_angle_broadcasts_axes():
    axes = np.eye(3)
    q = rot.from_axis_angle(axes, np.pi / 2)  # three axes, one angle
    assert q.shape == (3, 4)
    np.testing.assert_allclose(q[:, 0], np.cos(np.pi / 4))
    q = rot.from_axis_angle([0, 0, 1.0], np.array([0.0, np.pi]))
    np.testing.assert_allclose(q, [[1, 0, 0, 0], [0, 0, 0, 1]], atol=TOL)


# -- continuity -----------------------------------------------------------------------
def test_make_continuous_removes_sign_flips():
    rng = np.random.default_rng(8)
    t = np.linspace(0, 2 * np.pi, 200)
    q = rot.from_axis_angle(np.array([0.0, 0.6, 0.8]), t * 1.9)[:, None, :].repeat(3, axis=1)  # (T, 3, 4)
    flips = rng.random((200, 3)) < 0.3
    flipped = np.where(flips[..., None], -q, q)
    out = rot.make_continuous(flipped)
    assert np.all(np.sum(out[1:] * out[:-1], axis=-1) >= 0)
    assert rotation_error(out, q) < TOL  # same rotations
    # the first frame keeps its sign; every other is +-input
    np.testing.assert_array_equal(out[0], flipped[0])
    assert np.all(np.isclose(np.abs(np.sum(out * flipped, -1)), 1.0))
    assert np.sum(flipped[1:] * flipped[:-1], axis=-1).min() < 0  # the input really had flips


def test_make_continuous_other_axis():
    q = np.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0], [1.0, 0, 0, 0]])[None]  # time on axis 1
    np.testing.assert_array_equal(rot.make_continuous(q, axis=1)[0, :, 0], [1, 1, 1])


# -- swing / twist -----------------------------------------------------------------
@pytest.mark.parametrize("axis", [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1.0, 2.0, -0.5]])
def test_swing_twist_decomposition(axis):
    q = random_quats(np.random.default_rng(9), (300,))
    swing, twist = rot.swing_twist(q, np.array(axis))
    u = np.asarray(axis) / np.linalg.norm(axis)
    # q == swing * twist (as quaternions, not only as rotations)
    np.testing.assert_allclose(rot.multiply(swing, twist), q, atol=TOL)
    np.testing.assert_allclose(np.linalg.norm(swing, axis=-1), 1.0, atol=TOL)
    np.testing.assert_allclose(np.linalg.norm(twist, axis=-1), 1.0, atol=TOL)
    # twist is a rotation about the axis: its vector part is parallel to it
    np.testing.assert_allclose(np.cross(twist[:, 1:], u), 0.0, atol=TOL)
    # swing has no component about the axis
    np.testing.assert_allclose(swing[:, 1:] @ u, 0.0, atol=TOL)
    # the twist leaves the axis fixed
    np.testing.assert_allclose(rot.rotate(twist, np.broadcast_to(u, (300, 3))), np.broadcast_to(u, (300, 3)), atol=TOL)


def test_swing_twist_pure_cases():
    z = np.array([0.0, 0, 1])
    pure_twist = rot.from_axis_angle(z, 0.7)
    swing, twist = rot.swing_twist(pure_twist, z)
    np.testing.assert_allclose(swing, rot.identity(), atol=TOL)
    np.testing.assert_allclose(twist, pure_twist, atol=TOL)
    pure_swing = rot.from_axis_angle(np.array([1.0, 0, 0]), 0.4)
    swing, twist = rot.swing_twist(pure_swing, z)
    np.testing.assert_allclose(swing, pure_swing, atol=TOL)
    np.testing.assert_allclose(twist, rot.identity(), atol=TOL)
    # undefined twist (half turn about a perpendicular axis): identity twist
    half = rot.from_axis_angle(np.array([1.0, 0, 0]), np.pi)
    swing, twist = rot.swing_twist(half, z)
    np.testing.assert_allclose(twist, rot.identity(), atol=TOL)
    np.testing.assert_allclose(rot.multiply(swing, twist), half, atol=TOL)


ANGLES = [0.0, 1e-9, -1e-9, 0.3, -0.3, 1.0, -2.5, np.pi / 2, -np.pi / 2, 3.0, -3.0,
          np.pi - 1e-6, -np.pi + 1e-6, np.pi - 1e-12, -np.pi + 1e-12, np.pi]


@pytest.mark.parametrize("axis", [[0, 0, 1.0], [0, 1.0, 0], [1.0, -1.0, 2.0]])
def test_twist_angle_known_angles(axis):
    u = np.asarray(axis) / np.linalg.norm(axis)
    angles = np.array(ANGLES)
    q = rot.from_axis_angle(u, angles)
    np.testing.assert_allclose(rot.twist_angle(q, np.array(axis)), angles, rtol=0, atol=1e-12)
    # the sign of the quaternion does not matter
    np.testing.assert_allclose(rot.twist_angle(-q, np.array(axis)), angles, rtol=0, atol=1e-12)
    # nor does a swing applied after the twist
    swing = rot.from_axis_angle(np.cross(u, [0.3, 0.4, 0.5]) / np.linalg.norm(np.cross(u, [0.3, 0.4, 0.5])), 0.8)
    np.testing.assert_allclose(rot.twist_angle(rot.multiply(swing, q), np.array(axis)), angles, rtol=0, atol=1e-12)


def test_twist_angle_range_is_half_open():
    z = np.array([0.0, 0, 1])
    # -pi and pi are the same rotation: the result is in (-pi, pi]
    assert rot.twist_angle(rot.from_axis_angle(z, -np.pi), z) == pytest.approx(np.pi, abs=1e-12)
    assert rot.twist_angle(rot.from_axis_angle(z, np.pi), z) == pytest.approx(np.pi, abs=1e-12)
    # beyond pi wraps
    assert rot.twist_angle(rot.from_axis_angle(z, np.pi + 0.5), z) == pytest.approx(-np.pi + 0.5, abs=1e-12)
    assert rot.twist_angle(rot.from_axis_angle(-z, 0.5), z) == pytest.approx(-0.5, abs=1e-12)


# -- slerp ------------------------------------------------------------------------
def test_slerp_endpoints_and_midpoint():
    rng = np.random.default_rng(10)
    a, b = random_quats(rng, (50,)), random_quats(rng, (50,))
    assert rotation_error(rot.slerp(a, b, np.zeros(50)), a) < TOL
    assert rotation_error(rot.slerp(a, b, np.ones(50)), b) < TOL
    mid = rot.slerp(a, b, np.full(50, 0.5))
    np.testing.assert_allclose(rot.angle_between(a, mid), rot.angle_between(mid, b), atol=1e-10)
    np.testing.assert_allclose(rot.angle_between(a, mid) * 2, rot.angle_between(a, b), atol=1e-10)


def test_slerp_constant_speed_and_close_inputs():
    z = np.array([0.0, 0, 1])
    a, b = rot.from_axis_angle(z, 0.2), rot.from_axis_angle(z, 1.4)
    t = np.linspace(0, 1, 7)
    out = rot.slerp(a, b, t)
    np.testing.assert_allclose(rot.twist_angle(out, z), 0.2 + 1.2 * t, atol=1e-12)
    # nearly equal inputs (the linear branch) and the shortest path through -b
    c = rot.from_axis_angle(z, 0.2 + 1e-6)
    assert rotation_error(rot.slerp(a, c, 1.0), c) < TOL
    assert rotation_error(rot.slerp(a, -b, 1.0), b) < TOL
    np.testing.assert_allclose(rot.twist_angle(rot.slerp(a, -b, 0.5), z), 0.8, atol=1e-12)


def test_angle_between_is_accurate_for_small_angles():
    z = np.array([0.0, 0, 1])
    for angle in (1e-10, 1e-7, 0.5, 3.0):
        a = rot.from_axis_angle(z, 0.3)
        b = rot.from_axis_angle(z, 0.3 + angle)
        assert rot.angle_between(a, b) == pytest.approx(angle, rel=1e-6, abs=1e-15)
        assert rot.angle_between(a, -b) == pytest.approx(angle, rel=1e-6, abs=1e-15)
