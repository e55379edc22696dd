"""The whole body's hard constraints as linear QP rows ``G dq <= h`` (MuJoCo dof space).

* :class:`PlantedSoles`: a sole in contact is held by its toe edge where it landed, on the
  floor: the toe corners' position error ``e`` must vanish after the step, ``J dq = -e``,
  given as two inequalities with a small tolerance (QP solvers take them as an equality band);
  and it turns (rolls about that edge) by at most ``turn_rate * dt`` per frame, a box on its
  rotation since the frame's start.
* :class:`FloorRows`: no collision geom below the floor: the lowest point of every geom near
  the floor may not go below it, ``z_low + J_z dq >= floor``.
* :class:`SwingCaps`: in the slow phases of a swing, a swinging sole's toe edge moves no faster
  than its human's toe target, and turns no faster than a planted sole.

Both are linearised at the current configuration (``data`` after ``mj_kinematics`` and
``mj_comPos``, as mink's ``Configuration.update`` leaves it); a few IK iterations per frame converge them
(Newton steps on a smooth map). Both back ends use them: mink as a Limit, placo through its
own rows.
"""

from __future__ import annotations

import mujoco
import numpy as np


_SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX = (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE),
                                                  int(mujoco.mjtGeom.mjGEOM_ELLIPSOID),
                                                  int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_BOX))
FLOOR_GEOM_TYPES = (_SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX)
_MESH = int(mujoco.mjtGeom.mjGEOM_MESH)
#: least-motion steps after a frame's iterations that put planted soles and the floor back (both back ends)
SETTLE_STEPS = 4
#: the share of the way to a joint limit one QP step may cover (both back ends' joint-limit rows)
LIMIT_GAIN = 0.95


def turn_since(data: mujoco.MjData, site: int, start: np.ndarray) -> np.ndarray:
    """``(3,)`` world rotation vector of ``site`` since its rotation was ``start`` (3x3)."""
    quat, vel = np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(quat, (data.site_xmat[site].reshape(3, 3) @ start.T).reshape(-1))
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


def turn_box(model: mujoco.MjModel, data: mujoco.MjData, site: int, start: np.ndarray, turn: float,
             jacr: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Rows ``G dq <= h`` keeping ``site``'s rotation since ``start`` within ``turn`` rad about the world
    x and y axes (4 rows; ``jacr``: a ``(3, nv)`` buffer). A turn already past the allowance (a
    linearisation residual) may not grow, only shrink."""
    mujoco.mj_jacSite(model, data, None, jacr, site)
    w = turn_since(data, site, start)[:2]
    return [jacr[:2].copy(), -jacr[:2]], [np.maximum(turn - w, 0.0), np.maximum(turn + w, 0.0)]


class PlantedSoles:
    """Rows holding planted soles by their toe edge: the two front corners of each sole stay where
    they were planted (world x, y, z).

    Holding the toe edge, not the whole sole, leaves the foot free to roll about it: the heel
    may rise (the floor rows keep it from going below the floor), as a human's does before the
    toes leave the ground, so a long stride stays reachable while the toes neither slide nor
    sink. A sole is planted at its horizontal place on the landing frame, so its horizontal
    error is zero from the start and stays so; its height may still be above the floor at
    landing, and that part of the error is corrected by at most ``max_drop`` metres per step,
    so a late landing settles over a few steps instead of asking for an infeasible jump.

    A planted sole also turns slowly: by at most ``turn_rate`` rad/s (each world axis of its
    rotation since :meth:`start_frame`). A foot rolling about its toe edge moves every point
    above that edge (the ankle, a toe marker above the sole) horizontally; unlimited, a heel
    that has to rise or drop far in one frame (a long stride, a late landing) swings those
    points by centimetres while the human's foot stands still.
    """

    def __init__(self, model: mujoco.MjModel, sites: dict[str, str], toes: dict[str, np.ndarray],
                 tolerance: float = 1e-5, max_drop: float = 0.01, turn_rate: float | None = None):
        """``sites``: side -> the sole's site; ``toes``: side -> ``(2, 3)`` toe corners in the site's axes;
        ``turn_rate``: rad/s (None or 0: no limit)."""
        self.model = model
        self.max_drop, self.tolerance = max_drop, tolerance
        self.turn_rate = turn_rate or None
        self._turn: float | None = None              # this frame's rotation allowance (rad)
        self._start: dict[str, np.ndarray] = {}      # side -> the sole's rotation at the frame's start
        self._jacr = np.zeros((3, model.nv))
        self.site_ids = {side: model.site(name).id for side, name in sites.items()}
        self.bodies = {side: int(model.site_bodyid[i]) for side, i in self.site_ids.items()}
        self.toes = {side: np.asarray(t, dtype=np.float64) for side, t in toes.items()}
        #: side -> ``(2, 3)`` held world positions of the toe corners; absent: the sole is free
        self.held: dict[str, np.ndarray] = {}
        self._jacp = np.zeros((3, model.nv))

    def points(self, data: mujoco.MjData, side: str) -> np.ndarray:
        """``(2, 3)`` world positions of a sole's toe corners."""
        sid = self.site_ids[side]
        return data.site_xpos[sid] + self.toes[side] @ data.site_xmat[sid].reshape(3, 3).T

    def hold_here(self, side: str, data: mujoco.MjData, floor: float = 0.0) -> None:
        """Plant a sole where its toe edge is now, on the floor."""
        p = self.points(data, side).copy()
        p[:, 2] = floor
        self.held[side] = p

    def hold_as_is(self, data: mujoco.MjData) -> None:
        """Hold every planted sole exactly where its toe edge is now (a frame that cannot also
        bring it to the floor keeps it still)."""
        for side in self.held:
            self.held[side] = self.points(data, side).copy()

    def release(self, side: str) -> None:
        self.held.pop(side, None)

    def toe_target(self, side: str, position: np.ndarray, yaw: float) -> np.ndarray:
        """The world toe-edge midpoint of a sole whose frame is at ``position`` with ``yaw`` (flat)."""
        toe = self.toes[side].mean(axis=0)
        c, s = np.cos(yaw), np.sin(yaw)
        return np.asarray(position, dtype=np.float64) + np.array([c * toe[0] - s * toe[1], s * toe[0] + c * toe[1],
                                                                 toe[2]])

    def start_frame(self, data: mujoco.MjData, dt: float | None) -> None:
        """A new frame of period ``dt`` starts at ``data``: the held soles may turn by at most
        ``turn_rate * dt`` from their rotations now (no limit when ``dt`` is None: a first frame)."""
        self._turn = None if dt is None or self.turn_rate is None else self.turn_rate * float(dt)
        self._start = {s: data.site_xmat[self.site_ids[s]].reshape(3, 3).copy() for s in self.held}

    def held_bodies(self) -> frozenset[int]:
        """The bodies of the planted soles."""
        return frozenset(self.bodies[s] for s in self.held)

    def _directions(self, side: str) -> np.ndarray:
        """``(1, 3)``: the held toe edge's horizontal normal."""
        d = self.held[side][1] - self.held[side][0]
        n = np.array([-d[1], d[0], 0.0])
        return (n / max(float(np.linalg.norm(n)), 1e-9))[None]

    def error(self, data: mujoco.MjData, side: str) -> np.ndarray:
        """``(4,)`` error of a held sole: the toe edge's midpoint (x, y, z), then its yaw as the
        edge's offset along the held edge's horizontal normal. The edge's length is fixed by the
        body (holding both corners would over-determine it, and linearisation errors would make
        the band infeasible), and its roll is left to the floor rows (a foot that lands rolled
        past the ankle's range may not be able to put both corners down)."""
        pts = self.points(data, side)
        held = self.held[side]
        mid = 0.5 * (pts[0] + pts[1]) - 0.5 * (held[0] + held[1])
        return np.concatenate([mid, self._directions(side) @ ((pts[1] - pts[0]) - (held[1] - held[0]))])

    def band(self, data: mujoco.MjData) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The held soles as equalities ``A dq = b`` (4 rows each: :meth:`error` after the step is
        zero; its height part moves by at most ``max_drop``); None, None when none is held."""
        if not self.held:
            return None, None
        A, b = [], []
        for side in self.held:
            body = self.bodies[side]
            pts = self.points(data, side)
            J = []
            for k in range(2):
                mujoco.mj_jac(self.model, data, self._jacp, None, pts[k], body)
                J.append(self._jacp.copy())
            A.append(np.vstack([0.5 * (J[0] + J[1]), self._directions(side) @ (J[1] - J[0])]))
            e = self.error(data, side)
            e[2] = np.clip(e[2], -self.max_drop, self.max_drop)
            b.append(-e)
        return np.vstack(A), np.concatenate(b)

    def turn_rows(self, data: mujoco.MjData) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The held soles' turn allowance as inequalities ``G dq <= h`` (4 rows each: the rotation
        since :meth:`start_frame` about the world x and y axes, within ``turn_rate * dt``; the band
        holds the yaw). A turn already past the allowance (a linearisation residual) may only shrink."""
        sides = [s for s in self.held if s in self._start] if self._turn is not None else []
        if not sides:
            return None, None
        G, h = [], []
        for side in sides:
            Gt, ht = turn_box(self.model, data, self.site_ids[side], self._start[side], self._turn, self._jacr)
            G += Gt
            h += ht
        return np.vstack(G), np.concatenate(h)

    def rows(self, data: mujoco.MjData) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The band (within ``tolerance``, as two inequalities per row) and the turn rows, ``G dq <= h``."""
        A, b = self.band(data)
        if A is None:
            return None, None
        G, h = [A, -A], [b + self.tolerance, -b + self.tolerance]
        Gt, ht = self.turn_rows(data)
        if Gt is not None:
            G.append(Gt)
            h.append(ht)
        return np.vstack(G), np.concatenate(h)


#: the unit directions of the octagon bounding a horizontal displacement (a box would let a diagonal reach 1.41x)
_OCTAGON = np.array([[np.cos(a), np.sin(a), 0.0] for a in np.arange(8) * np.pi / 4])


class SwingCaps:
    """Rows that keep a swinging sole from racing its human's foot in the slow phases of a swing.

    While the human foot's toe moves slower than ``slow_speed`` (the approach to a landing, a
    foot hovering), the front of the robot's foot moves horizontally by at most ``share`` (0.9) of
    the human's toe target's step in that frame (the rows are first order: the margin keeps the
    residual of a long step under the human's): the toe edge's midpoint and the point above it at the
    height of the foot's body origin (the ankle), so a foot that pitches does not swing its toes
    either (octagon rows on their displacements since the frame's start); and the sole turns by
    at most ``turn_rate`` about the horizontal axes. Otherwise a sole that lags its target
    (velocity limits, a fast first step) catches up just when the human foot slows down to land,
    and skates in the frames before it touches down. A sole more than ``near`` (8 cm) from its
    target is not capped: it lags too far to land where the human does unless it catches up.
    """

    def __init__(self, planted: PlantedSoles, slow_speed: float, turn_rate: float | None, near: float = 0.08,
                 share: float = 0.9):
        self.planted, self.slow_speed, self.turn_rate = planted, float(slow_speed), turn_rate or None
        self.near, self.share = float(near), float(share)
        m = planted.model
        #: side -> the sole frame's height below its body's origin (the raised point's height)
        self.lift = {s: max(-float(m.site_pos[i][2]), 0.0) for s, i in planted.site_ids.items()}
        self._jacp = np.zeros((3, planted.model.nv))
        self._jacr = np.zeros((3, planted.model.nv))
        self.reset()

    def reset(self) -> None:
        self._prev: dict[str, np.ndarray] = {}        # side -> last frame's toe-edge target (world xy)
        self._cap: dict[str, float] = {}              # side -> this frame's allowance (m)
        self._start: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # side -> (toe edge, rotation) at the start

    def plan(self, side: str, toe_target: np.ndarray, swinging: bool, dt: float | None) -> None:
        """This frame's target toe edge of ``side``: capped when it swings and its target moved
        slower than ``slow_speed`` since the last frame (not on a first frame, ``dt`` None)."""
        prev = self._prev.get(side)
        self._prev[side] = np.asarray(toe_target, dtype=np.float64)[:2].copy()
        self._cap.pop(side, None)
        if swinging and dt is not None and prev is not None:
            moved = float(np.linalg.norm(self._prev[side] - prev))
            if moved < self.slow_speed * dt:
                self._cap[side] = self.share * moved
        self._dt = dt

    def _fronts(self, data: mujoco.MjData, side: str) -> np.ndarray:
        """``(2, 3)`` world points of a sole's front: its toe edge's midpoint, and that point raised
        along the sole's normal to the height of the foot's body origin."""
        p = self.planted
        mid = p.points(data, side).mean(axis=0)
        up = data.site_xmat[p.site_ids[side]].reshape(3, 3)[:, 2]
        return np.stack([mid, mid + self.lift[side] * up])

    def start_frame(self, data: mujoco.MjData) -> None:
        """The capped soles' fronts and rotations now, at the start of a frame's steps. A sole
        farther than ``near`` from its target is not capped: it has to catch up."""
        p = self.planted
        self._start = {}
        for s in self._cap:
            fronts = self._fronts(data, s)
            if s not in p.held and float(np.linalg.norm(fronts[0, :2] - self._prev[s])) < self.near:
                self._start[s] = (fronts, data.site_xmat[p.site_ids[s]].reshape(3, 3).copy())

    @property
    def active(self) -> bool:
        """Whether a sole is capped in this frame's steps."""
        return bool(self._start)

    def release(self) -> None:
        """No caps for the rest of this frame (a frame they make infeasible; the settling steps)."""
        self._start = {}

    def rows(self, data: mujoco.MjData) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``G dq <= h``: the capped soles' toe-edge displacement and turn."""
        if not self._start:
            return None, None
        p = self.planted
        G, h = [], []
        for side, (start, R0) in self._start.items():
            if side in p.held:
                continue
            # a step that overshot (the rows are first order) is pulled back on the next iteration
            for k, point in enumerate(self._fronts(data, side)):
                mujoco.mj_jac(p.model, data, self._jacp, None, point, p.bodies[side])
                G.append(_OCTAGON @ self._jacp)
                h.append(self._cap[side] - _OCTAGON @ (point - start[k]))
            if self.turn_rate is not None and self._dt is not None:
                Gt, ht = turn_box(p.model, data, p.site_ids[side], R0, self.turn_rate * self._dt, self._jacr)
                G += Gt
                h += ht
        if not G:
            return None, None
        return np.vstack(G), np.concatenate(h)


def mesh_hull(model: mujoco.MjModel, mesh: int) -> np.ndarray:
    """``(V, 3)`` the vertices of a mesh's convex hull, in its geom's frame (MuJoCo stores mesh
    vertices in the frame the geom's pose refers to)."""
    verts = np.asarray(model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]],
                       dtype=np.float64)
    if len(verts) <= 4:
        return verts
    from scipy.spatial import ConvexHull, QhullError

    try:
        return verts[ConvexHull(verts).vertices]
    except QhullError:  # a flat mesh: every vertex
        return verts


class FloorRows:
    """Rows keeping every collision geom's lowest point at or above the floor (z = ``floor``).

    Only geoms whose lowest point is within ``distance`` of the floor get a row. Primitives have a
    closed form; a mesh's lowest point is the lowest of its convex hull's vertices.
    """

    def __init__(self, model: mujoco.MjModel, floor: float = 0.0, distance: float = 0.25, tolerance: float = 1e-3):
        self.model = model
        self.floor, self.distance, self.tolerance = float(floor), float(distance), float(tolerance)
        self.geoms = np.array([g for g in range(model.ngeom) if int(model.geom_type[g]) in FLOOR_GEOM_TYPES + (_MESH,)
                               and model.geom_bodyid[g] != 0
                               and (model.geom_contype[g] or model.geom_conaffinity[g])], dtype=int)
        self.types = model.geom_type[self.geoms].astype(int)
        #: geom index -> its mesh's hull vertices in the geom frame
        self.hulls = {k: mesh_hull(model, int(model.geom_dataid[g])) for k, g in enumerate(self.geoms)
                      if self.types[k] == _MESH}
        self._jacp = np.zeros((3, model.nv))

    def lowest_points(self, data: mujoco.MjData, which: np.ndarray | None = None) -> np.ndarray:
        """``(G, 3)`` world lowest point of each geom (or of the geoms ``which`` indexes), closed forms
        per geom type, vectorised."""
        which = np.arange(len(self.geoms)) if which is None else which
        g = self.geoms[which]
        c = data.geom_xpos[g]
        R = data.geom_xmat[g].reshape(-1, 3, 3)
        size = self.model.geom_size[g]
        t = self.types[which]
        down = np.zeros_like(c)
        axis = R[:, :, 2]                                               # the geom's z axis (capsule, cylinder)
        end = axis * (size[:, 1] * -np.sign(np.where(R[:, 2, 2] == 0, 1.0, R[:, 2, 2])))[:, None]
        sphere, capsule, cylinder, box, ellipsoid = (t == _SPHERE, t == _CAPSULE, t == _CYLINDER, t == _BOX,
                                                     t == _ELLIPSOID)
        down[sphere | capsule, 2] = -size[sphere | capsule, 0]
        down[capsule] += end[capsule]
        if cylinder.any():
            radial = np.array([0.0, 0.0, -1.0]) + R[cylinder, 2, 2][:, None] * axis[cylinder]  # -z off the axis
            n = np.linalg.norm(radial, axis=1, keepdims=True)
            down[cylinder] = end[cylinder] + np.where(n > 1e-9, size[cylinder, :1] * radial / np.maximum(n, 1e-9), 0.0)
        if box.any():
            down[box] = np.einsum("gij,gj->gi", R[box], -np.sign(R[box, 2, :]) * size[box])
        if ellipsoid.any():
            w = -R[ellipsoid, 2, :] * size[ellipsoid]                   # R^T (0, 0, -1), scaled by the semi-axes
            v = size[ellipsoid] * w / np.maximum(np.linalg.norm(w, axis=1, keepdims=True), 1e-12)
            down[ellipsoid] = np.einsum("gij,gj->gi", R[ellipsoid], v)
        for r in np.flatnonzero(t == _MESH):
            v = self.hulls[int(which[r])] @ R[r].T                     # hull vertices, world axes
            down[r] = v[int(np.argmin(v[:, 2]))]
        return c + down

    def _near(self, data: mujoco.MjData) -> np.ndarray:
        """Indexes of the geoms whose bounding sphere comes within ``distance`` of the floor."""
        g = self.geoms
        return np.flatnonzero(data.geom_xpos[g, 2] - self.model.geom_rbound[g] < self.floor + self.distance)

    def rows(self, data: mujoco.MjData) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The rows of the geoms whose lowest point is within ``distance`` of the floor."""
        which = self._near(data)
        low = self.lowest_points(data, which)
        keep = low[:, 2] < self.floor + self.distance
        which, low = which[keep], low[keep]
        if len(which) == 0:
            return None, None
        G = np.empty((len(which), self.model.nv))
        for r, k in enumerate(which):
            mujoco.mj_jac(self.model, data, self._jacp, None, low[r], int(self.model.geom_bodyid[self.geoms[k]]))
            G[r] = -self._jacp[2]
        return G, low[:, 2] - self.floor + self.tolerance

    def min_height(self, data: mujoco.MjData) -> float:
        """The lowest geom point's height above the floor (m); at least ``distance`` when no geom
        comes that near."""
        which = self._near(data)
        if len(which) == 0:
            return self.distance if len(self.geoms) else float("inf")
        return float(self.lowest_points(data, which)[:, 2].min() - self.floor)


class GroundRows:
    """The planted soles and the floor as one row set ``G dq <= h``, and the test that both hold:
    what each back end adds to its QP and what its settling steps run until."""

    def __init__(self, planted: PlantedSoles, floor: FloorRows | None, tolerance: float = 2e-4,
                 swing: SwingCaps | None = None):
        self.planted, self.floor, self.tolerance, self.swing = planted, floor, tolerance, swing

    def rows(self, data: mujoco.MjData, band: bool = True) -> tuple[np.ndarray | None, np.ndarray | None]:
        """All rows as inequalities ``G dq <= h``; ``band=False`` leaves the planted soles' band out
        (a back end that takes it as equalities, :meth:`PlantedSoles.band`)."""
        planted = self.planted.rows(data) if band else self.planted.turn_rows(data)
        rows = [planted] + ([self.floor.rows(data)] if self.floor is not None else [])
        if self.swing is not None:
            rows.append(self.swing.rows(data))
        rows = [(G, h) for G, h in rows if G is not None]
        if not rows:
            return None, None
        return np.vstack([G for G, _ in rows]), np.concatenate([h for _, h in rows])

    def start_frame(self, data: mujoco.MjData, dt: float | None, feet: dict, plant: bool, first: bool,
                    lagging: float = 0.35) -> None:
        """A frame's steps start at ``data`` (after its landing soles were planted): the planted soles'
        turn allowance, and each swinging sole's cap from its target (``feet``: side -> the
        frame's ``(position, yaw, in contact)``; ``plant``: contact soles are planted).

        While a swinging sole's toe edge is more than ``lagging`` m from its target (a clip that
        starts mid-stride, a step faster than the legs), the planted soles may turn freely: the
        body has to move over them for that foot to catch up, and the robot's ankles may need the
        heel to rise where the human's did not."""
        swinging = {s: not first and not (contact and plant) for s, (_, _, contact) in feet.items()}
        toe = {s: self.planted.toe_target(s, p, yaw) for s, (p, yaw, _) in feet.items()}
        lag = max((float(np.linalg.norm(self.planted.points(data, s).mean(axis=0)[:2] - toe[s][:2]))
                   for s in feet if swinging[s] and s not in self.planted.held), default=0.0)
        self.planted.start_frame(data, dt if lag <= lagging else None)
        if self.swing is None:
            return
        for side in feet:
            self.swing.plan(side, toe[side], swinging[side], dt)
        self.swing.start_frame(data)

    def settled(self, data: mujoco.MjData) -> bool:
        """Every planted sole within ``tolerance`` of where it is held, and no geom below the floor
        by more than the floor's tolerance."""
        held = self.planted.held
        if held and max(float(np.abs(self.planted.error(data, s)).max()) for s in held) >= self.tolerance:
            return False
        return self.floor is None or self.floor.min_height(data) > -self.floor.tolerance
