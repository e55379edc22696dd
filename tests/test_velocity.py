"""retargetkit.retargeting.velocity: the nearest velocity-feasible trajectory. Its guarantees, fuzzed, and its
optimality against an exact QP (quadprog, installed with qpsolvers)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from retargetkit.retargeting.velocity import nearest_velocity_feasible

trajectories = st.integers(2, 40).flatmap(
    lambda T: st.integers(1, 4).flatmap(
        lambda n: st.tuples(arrays(np.float64, (T, n), elements=st.floats(-3, 3)),
                            arrays(np.float64, (n,), elements=st.floats(0.01, 1.0)))))


@settings(max_examples=80, deadline=None)
@given(trajectories, st.booleans())
def test_result_is_feasible_and_keeps_the_box(case, with_metric):
    y, step = case
    T, n = y.shape
    metric = None
    if with_metric:
        a = np.random.default_rng(T * 10 + n).normal(size=(T, n, n))
        metric = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(n)
    q = nearest_velocity_feasible(y, step, metric=metric)
    assert q.shape == y.shape and np.all(np.isfinite(q))
    assert np.all(np.abs(np.diff(q, axis=0)) <= step + 1e-12)
    assert np.all(q.min(axis=0) >= y.min(axis=0)) and np.all(q.max(axis=0) <= y.max(axis=0))  # y's range


@settings(max_examples=40, deadline=None)
@given(trajectories)
def test_a_feasible_trajectory_is_unchanged(case):
    y, step = case
    y = np.cumsum(np.clip(y, -1, 1) * step * 0.99 / 3, axis=0)  # steps within the limit
    np.testing.assert_array_equal(nearest_velocity_feasible(y, step), y)


@pytest.mark.parametrize("with_metric", [False, True])
def test_near_the_exact_qp_optimum(with_metric):
    quadprog = pytest.importorskip("quadprog")
    import scipy.linalg as sl

    rng = np.random.default_rng(1)
    T, n = 40, 3
    y = np.cumsum(rng.normal(0, 0.1, (T, n)), 0) + np.sin(np.linspace(0, 20, T))[:, None]
    c = np.array([0.03, 0.05, 0.2])
    M = np.broadcast_to(np.eye(n), (T, n, n)).copy()
    if with_metric:
        a = rng.normal(size=(T, n, n))
        M = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(n)
    q = nearest_velocity_feasible(y, c, metric=M if with_metric else None)
    G = sl.block_diag(*M)
    D = np.kron(np.diff(np.eye(T), axis=0), np.eye(n))
    cc = np.tile(c, T - 1)
    x = quadprog.solve_qp(G, G @ y.reshape(-1), np.vstack([-D, D]).T, -np.concatenate([cc, cc]))[0]
    cost = lambda z: float((z - y.reshape(-1)) @ G @ (z - y.reshape(-1)))
    assert cost(q.reshape(-1)) <= 1.01 * cost(x)  # within 1 % of the optimum (measured: 0.1 %)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="positive"):
        nearest_velocity_feasible(np.zeros((3, 2)), 0.0)
    with pytest.raises(ValueError, match=r"\(T, n\)"):
        nearest_velocity_feasible(np.zeros(3), 0.1)
