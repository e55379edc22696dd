"""The velocity-feasible joint trajectory nearest to a given one (offline, zero-phase).

A per-frame tracker under velocity limits lags behind a motion faster than the
robot: it arrives late and overshoots on the way back, about a quarter period
behind. Offline, with the whole clip known, the better answer is the
trajectory that stays within the limits and is nearest to the unlimited one::

    min_q  sum_t |q_t - y_t|^2   subject to  |q_{t+1} - q_t| <= step   (per joint)

It cuts a too-fast motion's amplitude symmetrically instead of delaying it.
With a metric per frame (``metric``: ``(T, n, n)``, e.g. ``J^T W J`` of the
retargeter's tasks plus a multiple of the identity) the distance is measured
where it matters, ``sum_t (q_t - y_t)^T M_t (q_t - y_t)``: the joints that move
the hands least give way first. Solved by ADMM on the differences ``w = D q``
(the q-update is one block-tridiagonal sparse solve, factorised once), then made exactly
feasible by one forward pass that clamps each step into the box. (In plain
joint space, without a metric, the GAN's cheaper zero-phase limiter
``retargetkit_gan.angles.limit_velocity``, the mean of a forward and a backward
rate-limited pass, is close to it.)

Guarantees (tested, fuzzed): the result satisfies ``|q_{t+1} - q_t| <= step``
for every joint and frame; a trajectory that already does is returned
unchanged; the result stays within each joint's range over ``y`` (so within
any box ``y`` is in, e.g. the joint ranges).
"""

from __future__ import annotations

import numpy as np


def nearest_velocity_feasible(y: np.ndarray, step: np.ndarray | float, iterations: int = 300,
                              metric: np.ndarray | None = None) -> np.ndarray:
    """``(T, n)`` trajectory nearest to ``y`` (least squares, or in ``metric``: ``(T, n, n)``
    symmetric positive definite) whose per-frame steps stay within ``step`` (``(n,)`` or a
    scalar, > 0): see the module docstring."""
    y = np.asarray(y, dtype=np.float64)
    if y.ndim != 2:
        raise ValueError(f"expected a (T, n) trajectory, got shape {y.shape}")
    T, n = y.shape
    c = np.broadcast_to(np.asarray(step, dtype=np.float64), (n,))
    if np.any(~(c > 0)):
        raise ValueError("step must be positive")
    if T < 2 or np.all(np.abs(np.diff(y, axis=0)) <= c):
        return y.copy()
    M = np.broadcast_to(np.eye(n), (T, n, n)) if metric is None else np.asarray(metric, dtype=np.float64)
    return _clamp_forward(_admm(y, c, M, iterations), c, (y.min(axis=0), y.max(axis=0)))


def _clamp_forward(q: np.ndarray, c: np.ndarray, box: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Exact feasibility (ADMM is only near it): within ``y``'s per-joint range (a 1-Lipschitz
    clip, so no step grows), then each step clamped into the velocity box."""
    out = np.clip(q, *box)
    for t in range(1, len(out)):
        out[t] = np.clip(out[t], out[t - 1] - c, out[t - 1] + c)
    return out


def _admm(y: np.ndarray, c: np.ndarray, metric: np.ndarray, iterations: int) -> np.ndarray:
    """ADMM for ``min sum (q-y)^T M_t (q-y)`` s.t. ``|D q| <= c``: (M + rho D^T D) factorised once."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    T, n = y.shape
    if metric.shape != (T, n, n):
        raise ValueError(f"metric must be ({T}, {n}, {n}), got {metric.shape}")
    rho = float(np.median(np.trace(metric, axis1=1, axis2=2))) / n  # the metric's scale
    M = sp.block_diag(list(metric), format="csc")
    D = sp.kron(sp.diags([-np.ones(T - 1), np.ones(T - 1)], [0, 1], shape=(T - 1, T)), sp.identity(n), format="csr")
    lu = splu((M + rho * (D.T @ D)).tocsc())
    My = M @ y.reshape(-1)
    w = np.clip(np.diff(y, axis=0), -c, c)
    u = np.zeros_like(w)
    q = y
    for _ in range(iterations):
        q = lu.solve(My + rho * (D.T @ (w - u).reshape(-1))).reshape(T, n)
        dq = np.diff(q, axis=0)
        w = np.clip(dq + u, -c, c)
        u += dq - w
    return q


__all__ = ["nearest_velocity_feasible"]
