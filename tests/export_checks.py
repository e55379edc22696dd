"""Checks of the per-clip exports (retargetkit.formats.exports) that read the files back with numpy
only, as a trainer would: shared by tests/test_runfolder.py and tests/test_batch.py."""

from __future__ import annotations

import numpy as np


def _central(x, dt):
    """Finite differences as the export documents them: central inside, one-sided at the ends."""
    return np.gradient(x, dt, axis=0, edge_order=1)


def _rotvec(q):
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    return q[..., 1:] / np.maximum(s, 1e-12) * 2 * np.arctan2(s, q[..., :1])


def _qmul(a, b):
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def check_beyondmimic_file(path, joints_csv):
    """One BeyondMimic NPZ read back with numpy only: keys, shapes, velocities against finite
    differences of the positions, the root against joints.csv."""
    d = np.load(path)  # no pickles
    assert set(d.files) == {"fps", "joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w",
                            "body_ang_vel_w", "joint_names", "body_names"}
    table = np.loadtxt(joints_csv, delimiter=",", skiprows=1, ndmin=2)
    header = open(joints_csv).readline().strip().split(",")
    T, n, B = len(table), len(d["joint_names"]), len(d["body_names"])
    fps = float(d["fps"])
    assert d["fps"].shape == () and abs(fps - 1.0 / np.median(np.diff(table[:, 0]))) < 1e-3 * fps  # joints.csv's rate
    assert d["joint_pos"].shape == d["joint_vel"].shape == (T, n)
    assert d["body_pos_w"].shape == d["body_lin_vel_w"].shape == d["body_ang_vel_w"].shape == (T, B, 3)
    assert d["body_quat_w"].shape == (T, B, 4)
    assert np.allclose(np.linalg.norm(d["body_quat_w"], axis=-1), 1.0, atol=1e-5)
    cols = {h: i for i, h in enumerate(header)}
    assert np.allclose(d["joint_pos"], table[:, [cols[j] for j in d["joint_names"]]], atol=1e-6)
    dt = 1.0 / fps
    assert np.allclose(d["joint_vel"], _central(d["joint_pos"].astype(float), dt), atol=1e-3)
    assert np.allclose(d["body_lin_vel_w"], _central(d["body_pos_w"].astype(float), dt), atol=1e-3)
    q = d["body_quat_w"].astype(float)
    mid = _rotvec(_qmul(q[2:], q[:-2] * [1, -1, -1, -1])) / (2 * dt)
    assert np.allclose(d["body_ang_vel_w"][1:-1], mid, atol=1e-2)
    assert np.allclose(d["body_ang_vel_w"][0], _rotvec(_qmul(q[1], q[0] * [1, -1, -1, -1])) / dt, atol=1e-2)
    if "root_x" in cols:  # the base body (the pelvis) is the first body and carries the root
        assert str(d["body_names"][0]) == "pelvis"
        assert np.allclose(d["body_pos_w"][:, 0], table[:, 1:4], atol=1e-5)
        same = np.abs(np.sum(d["body_quat_w"][:, 0] * table[:, 4:8], axis=1))
        assert np.allclose(same, 1.0, atol=1e-5)
    return d


def check_csv_file(path, joints_csv, joint_names, reference_root=None):
    """One G1-style CSV read back with numpy only: 7 + n columns, no header, xyzw unit quaternions,
    the root and the joints as in joints.csv (or the constant reference root of a fixed base)."""
    rows = np.loadtxt(path, delimiter=",", ndmin=2)
    table = np.loadtxt(joints_csv, delimiter=",", skiprows=1, ndmin=2)
    header = open(joints_csv).readline().strip().split(",")
    cols = {h: i for i, h in enumerate(header)}
    assert rows.shape == (len(table), 7 + len(joint_names))
    assert np.allclose(np.linalg.norm(rows[:, 3:7], axis=1), 1.0, atol=1e-5)
    if reference_root is None:
        assert np.allclose(rows[:, :3], table[:, 1:4], atol=1e-6)
        # x y z w in the CSV, w x y z in joints.csv
        assert np.allclose(rows[:, 3:7], table[:, [5, 6, 7, 4]] / np.linalg.norm(table[:, 4:8], axis=1)[:, None],
                           atol=2e-6)
    else:
        assert np.allclose(rows[:, :7], reference_root, atol=1e-6)
    assert np.allclose(rows[:, 7:], table[:, [cols[j] for j in joint_names]], atol=1e-6)
    return rows
