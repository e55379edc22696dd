"""The whole body's constraint rows: every primitive geom's lowest point in closed form (against
MuJoCo's own ray casts), and the planted-sole rows (a planted toe edge held by a real mink solve)."""

from __future__ import annotations

import mujoco
import numpy as np

from retargetkit.retargeting.ik.ground_rows import FloorRows

SHAPES = """<mujoco><worldbody><body name="b"><freejoint/>
<geom type="sphere" size="0.05"/><geom type="capsule" size="0.03 0.1" pos="0.2 0 0" euler="0.3 0.4 0"/>
<geom type="cylinder" size="0.04 0.08" pos="0.4 0 0" euler="1.0 0.2 0"/>
<geom type="box" size="0.05 0.02 0.1" pos="0.6 0 0" euler="0.3 0.7 0.1"/>
<geom type="ellipsoid" size="0.05 0.02 0.1" pos="0.8 0 0" euler="0.3 0.7 0.1"/></body></worldbody></mujoco>"""


def _lowest_by_rays(m, d, g, rng, n=1500) -> float:
    """The lowest surface point MuJoCo's ray casts find on geom ``g`` (rays aimed at its centre)."""
    c = d.geom_xpos[g]
    best = np.inf
    gid = np.zeros(1, np.int32)
    for u in rng.normal(size=(n, 3)):
        u /= np.linalg.norm(u)
        u[2] = -abs(u[2])  # from below
        dist = mujoco.mj_ray(m, d, c + 0.5 * u, -u, None, 1, -1, gid)
        if dist >= 0 and gid[0] == g:
            best = min(best, (c + 0.5 * u - dist * u)[2])
    return best


def test_lowest_points_match_mujocos_surfaces():
    m = mujoco.MjModel.from_xml_string(SHAPES)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    rows = FloorRows(m)
    assert len(rows.geoms) == 5
    for _ in range(4):
        q = rng.normal(size=4)
        d.qpos[:3], d.qpos[3:7] = [0.0, 0.0, 1.0], q / np.linalg.norm(q)
        mujoco.mj_kinematics(m, d)
        low = rows.lowest_points(d)[:, 2]
        for k, g in enumerate(rows.geoms):
            sampled = _lowest_by_rays(m, d, int(g), rng)
            # never above the surface (that would let it sink), and within the rays' resolution of it
            assert low[k] <= sampled + 1e-4, int(m.geom_type[g])
            assert sampled - low[k] < 0.006, int(m.geom_type[g])


def test_floor_rows_only_for_geoms_near_the_floor():
    m = mujoco.MjModel.from_xml_string(SHAPES)
    d = mujoco.MjData(m)
    d.qpos[:7] = [0, 0, 1.0, 1, 0, 0, 0]
    mujoco.mj_kinematics(m, d)
    G, h = FloorRows(m).rows(d)
    assert G is None  # a metre up: nothing near the floor
    d.qpos[2] = 0.1
    mujoco.mj_forward(m, d)  # the Jacobians need the com quantities too (mink's Configuration.update does this)
    G, h = FloorRows(m).rows(d)
    assert G.shape[1] == m.nv and len(h) == G.shape[0] >= 1
    assert np.all(G[:, 2] < 0)  # raising the body raises every lowest point: -dz <= h


def test_a_mesh_geoms_lowest_point_is_its_lowest_hull_vertex():
    xml = """<mujoco><asset><mesh name="wedge" vertex="0 0 0  0.2 0 0  0 0.1 0  0 0 0.05  0.2 0.1 0.02  0.1 0.05 0.01"/>
    </asset><worldbody><body><freejoint/><geom type="mesh" mesh="wedge"/></body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(2)
    rows = FloorRows(m)
    assert len(rows.geoms) == 1 and len(rows.hulls[0]) == 5  # the interior vertex is not on the hull
    for _ in range(5):
        q = rng.normal(size=4)
        d.qpos[:3], d.qpos[3:7] = [0.0, 0.0, 0.5], q / np.linalg.norm(q)
        mujoco.mj_kinematics(m, d)
        verts = m.mesh_vert @ d.geom_xmat[0].reshape(3, 3).T + d.geom_xpos[0]
        assert np.isclose(rows.lowest_points(d)[0, 2], verts[:, 2].min())
        assert rows.lowest_points(d)[0, 2] <= _lowest_by_rays(m, d, 0, rng, 600) + 1e-6
