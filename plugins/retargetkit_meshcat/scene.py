"""The compare scene: the human and one robot per retargeter side by side, animated in sync.

Scene tree (under meshcat's root ``/meshcat``)::

    /retargetkit/floor                   the robot world's planes, once, under every figure
    /retargetkit/human                   the source skeleton (bones, joints, label, traces)
    /retargetkit/robot_<retargeter>      one robot per retargeter: bodies/<body>/<geom>, label,
                                         targets (the scaled human's end-effector targets), traces

Figures stand in a row along the robot's y axis (human first, on the
viewer's left when looking from the front). Every moving node is a track
of ONE meshcat Animation, so play, pause and the time scrubber of meshcat's
control panel move all figures together.

A floating-base robot (``RobotBundle.floating_base``, a trajectory with ``root_pos`` /
``root_quat``) walks: its bodies are posed by MuJoCo FK with the free joint at the root pose of
each frame, so the whole robot travels along its root path. Every figure keeps its slot, a
lateral offset across the direction of travel (the root target's main direction over the clip;
+x when it hardly travels), and the human walks alongside at the robot's scale (the whole-body
targets' leg scale, its ground on the floor, placed as the root target is). The floor and its
0.5 m grid at z = 0 cover the paths; the camera takes in the whole walk. A fixed-base robot's
scene is as before.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import meshcat.geometry as mg
import numpy as np
from meshcat.animation import Animation

from retargetkit.kinematics.motion import Motion
from retargetkit.robots.bundle import RobotBundle
from retargetkit.retargeting.targets import TargetBuilder, Targets
from retargetkit.trajectory import JointTrajectory

from . import geometry as geo

#: the human skeleton's colour (the MuJoCo sink draws the human in the same cyan)
HUMAN_RGBA = (0.1, 0.75, 1.0, 1.0)
TARGET_COLOR = 0xFF8C00
ROLE_COLORS = {"head": 0xC9A800, "left_hand": 0xB0207A, "right_hand": 0x1F5FD0}
EE_ROLES = ("head", "left_hand", "right_hand")
LABEL_SIZE = 0.8  # m, the side of a label's square sprite
ROOT = "retargetkit"


@dataclass
class CompareData:
    """What the scene shows: one source motion, its targets, and each retargeter's trajectory."""

    robot: RobotBundle
    human: Motion
    targets: Targets
    trajectories: dict[str, JointTrajectory]
    human_world: np.ndarray | None = None  # (T, J, 3) robot axes, pelvis-relative (TargetBuilder.human_world)
    info: dict = field(default_factory=dict)
    #: each retargeter's own targets where it has them (a floating base: world targets whose
    #: ``whole_body`` holds the root target); the others are shown against ``targets``
    robot_targets: dict[str, Targets] = field(default_factory=dict)

    def targets_of(self, name: str) -> Targets:
        return self.robot_targets.get(name, self.targets)

    @property
    def whole_body(self):
        """The whole-body targets (root, scale, ground) of a floating base's run, else None."""
        return getattr(self.targets, "whole_body", None)


def robot_order(robot: RobotBundle, traj: JointTrajectory) -> np.ndarray:
    """``(T, n)`` joint values in the bundle's order (see :meth:`RobotBundle.trajectory_q`)."""
    return robot.trajectory_q(traj)


def _node_name(name: str) -> str:
    """A body or geom name as one meshcat path element ('/' separates scene-tree levels)."""
    return name.replace("/", ".") or "_"


def _translation(p) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = p
    return m


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / max(float(np.linalg.norm(v)), 1e-12)


def travel_direction(xy: np.ndarray, min_spread: float = 0.25) -> np.ndarray:
    """Unit horizontal ``(3,)`` main direction of a path ``(T, 2+)``: its principal axis, pointing
    from its start to its end; +x for a path that hardly travels (standard deviation along the
    axis under ``min_spread`` m)."""
    p = np.asarray(xy, dtype=float)[:, :2]
    if len(p) < 2:
        return np.array([1.0, 0.0, 0.0])
    c = p - p.mean(axis=0)
    w, v = np.linalg.eigh(c.T @ c / len(p))
    if np.sqrt(max(float(w[-1]), 0.0)) < min_spread:
        return np.array([1.0, 0.0, 0.0])
    d = v[:, -1]
    along = float((p[-1] - p[0]) @ d)
    if along < 0 or (abs(along) < 1e-9 and d[0] < 0):
        d = -d
    return np.array([d[0], d[1], 0.0])


def _interp_frames(values: np.ndarray, times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values`` ``(T, ...)`` sampled at ``times`` onto ``at``."""
    flat = values.reshape(len(values), -1)
    out = np.empty((len(at), flat.shape[1]))
    for k in range(flat.shape[1]):
        out[:, k] = np.interp(at, times, flat[:, k])
    return out.reshape((len(at),) + values.shape[1:])


class RobotGeometry:
    """The bundle's visual geoms grouped by moving body, and per-frame body poses from MuJoCo FK.

    Jointless bodies (fixed fingers, eyes) are merged into their nearest
    moving ancestor so they add no animation track; bodies fixed to the world
    are posed once.
    """

    def __init__(self, robot: RobotBundle, max_group: int = 2):
        import mujoco

        self.robot = robot
        kin = robot.kinematics
        m = kin.model
        self.model = m
        self.names = kin.body_names
        # anchor: the body whose node carries a body's geoms
        anchor = list(range(m.nbody))
        moving = np.zeros(m.nbody, dtype=bool)
        for b in range(1, m.nbody):
            moving[b] = bool(m.body_jntnum[b] > 0) or moving[m.body_parentid[b]]
            if m.body_jntnum[b] == 0 and m.body_parentid[b] != 0:
                anchor[b] = anchor[m.body_parentid[b]]
        self.anchor = anchor
        self.moving = moving
        kin.set_q(robot.home)
        xform = [self._body_pose(kin.data, b) for b in range(m.nbody)]
        self.body_geoms: dict[int, list[geo.GeomShape]] = {}
        self.world_geoms: list[geo.GeomShape] = []
        self.skipped: dict[str, int] = {}
        for g in range(m.ngeom):
            if int(m.geom_group[g]) > max_group:  # MuJoCo shows groups 0-2 by default
                continue
            shape = geo.convert_geom(m, g)
            if shape is None:
                t = mujoco.mjtGeom(int(m.geom_type[g])).name.replace("mjGEOM_", "").lower()
                self.skipped[t] = self.skipped.get(t, 0) + 1
                continue
            b = shape.body
            if b == 0:
                self.world_geoms.append(shape)
                continue
            a = anchor[b]
            if a != b:  # constant pose of the welded body in its anchor
                shape.transform = np.linalg.inv(xform[a]) @ xform[b] @ shape.transform
            self.body_geoms.setdefault(a, []).append(shape)
        self.bodies = sorted(self.body_geoms)

    @staticmethod
    def _body_pose(data, b: int) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3] = data.xmat[b].reshape(3, 3)
        m[:3, 3] = data.xpos[b]
        return m

    def poses(self, q: np.ndarray, root_pos: np.ndarray | None = None,
              root_quat: np.ndarray | None = None) -> np.ndarray:
        """``(T, B, 4, 4)`` world poses of :attr:`bodies` over joint vectors ``q`` ``(T, n)`` (and, for
        a floating base, root poses ``(T, 3)`` / ``(T, 4)`` w x y z; default the model's reference)."""
        kin = self.robot.kinematics
        out = np.empty((len(q), len(self.bodies), 4, 4))
        for t, row in enumerate(q):
            kin.set_q(row, None if root_pos is None else root_pos[t], None if root_quat is None else root_quat[t])
            for k, b in enumerate(self.bodies):
                out[t, k] = self._body_pose(kin.data, b)
        return out

    def frame_paths(self, q: np.ndarray, frames: list[str], root_pos: np.ndarray | None = None,
                    root_quat: np.ndarray | None = None) -> np.ndarray:
        return self.robot.kinematics.trajectory(q, frames, root_pos, root_quat)


class CompareScene:
    """Builds the scene into any :class:`meshcat.Visualizer` (a live server or the static recorder).

    Args:
        data: the motion, targets and trajectories.
        traces: draw the head and hand paths (robots, their targets and the human), and a walking
            robot's root path and its target's on the floor.
        max_fps: animation keyframe rate cap (the clip is resampled; default 30).
        spacing: distance between figures in metres (default: wide enough for the widest figure).
    """

    def __init__(self, data: CompareData, traces: bool = False, max_fps: float = 30.0,
                 spacing: float | None = None, show_targets: bool = True):
        self.data = data
        self.traces = traces
        self.show_targets = show_targets
        robot = data.robot
        self.geometry = RobotGeometry(robot)
        src_fps = float(data.human.fps) if data.human.fps > 0 else 30.0
        # a BVH frame time has few digits (0.0333333 s is 30.00003 fps): no reason to halve the rate
        self.stride = max(1, int(np.ceil(src_fps / max_fps - 1e-3)))
        self.fps = src_fps / self.stride
        n = data.human.n_frames
        self.frames = np.arange(0, n, self.stride)
        self.times = data.human.times[self.frames] if len(data.human.times) == n else self.frames / src_fps
        self.names = list(data.trajectories)
        self._q = {name: self._robot_q(name) for name in self.names}
        #: per retargeter its root pose at the scene's frames (positions, quaternions w x y z), or None
        self._root = {name: self._robot_root(name) for name in self.names}
        #: a floating base's robots travel along their root paths
        self.walking = any(r is not None for r in self._root.values())
        self._poses = {name: self.geometry.poses(q, *(self._root[name] or ())) for name, q in self._q.items()}
        #: each figure's reference path (F, 3): the root (robots), the hips (a walking human), else 0
        self._anchor = {name: (self._root[name][0] if self._root[name] is not None else np.zeros((len(self.frames), 3)))
                        for name in self.names}
        self._human, self._anchor["human"] = self._human_points()
        self._bones = self._human_bones()
        #: the joints drawn (bone ends and root joints): what the figure's width and bounds count
        drawn = sorted({j for b in self._bones[0] for j in b} | set(self._bones[1]))
        self._drawn = np.array(drawn, dtype=int) if drawn else np.arange(self._human.shape[1])
        # the row stands across the direction of travel (fixed base: along y, the robot's left)
        self.forward = self._travel() if self.walking else np.array([1.0, 0.0, 0.0])
        self.lateral = np.array([-self.forward[1], self.forward[0], 0.0])
        if spacing is None:  # wide enough that outstretched arms of neighbours never meet
            half = [self._half_width(self._human[:, self._drawn], "human") + 0.05]
            half += [self._half_width(p[:, :, :3, 3], name) + 0.15 for name, p in self._poses.items()]
            spacing = max(1.0, 2 * max(half) + 0.2)
        self.spacing = float(spacing)
        count = len(self.names) + 1
        self.slots = {"human": (0 - (count - 1) / 2) * self.spacing * self.lateral}
        for i, name in enumerate(self.names, start=1):
            self.slots[name] = (i - (count - 1) / 2) * self.spacing * self.lateral
        # relative to the Visualizer's root (/meshcat): the scene tree shows /meshcat/retargetkit/...
        self.paths: dict[str, str] = {"human": f"{ROOT}/human"}
        self.paths.update({name: f"{ROOT}/robot_{_node_name(name)}" for name in self.names})
        #: the horizontal bounds (x0, x1, y0, y1) of every figure over the clip, in their slots
        self.bounds = self._bounds()

    def _robot_q(self, name: str) -> np.ndarray:
        """Joint vectors of retargeter ``name`` at the scene's frames, in the bundle's order."""
        d = self.data
        traj = d.trajectories[name]
        q = robot_order(d.robot, traj)
        if traj.n_frames != d.human.n_frames:  # resample onto the motion's clock
            q = _interp_frames(q, traj.times, np.asarray(d.human.times))
        return q[self.frames]

    def _robot_root(self, name: str) -> tuple[np.ndarray, np.ndarray] | None:
        """A floating base's root poses of retargeter ``name`` at the scene's frames, or None."""
        d = self.data
        traj = d.trajectories[name]
        if not (d.robot.floating_base and traj.has_root):
            return None
        pos, quat = np.asarray(traj.root_pos, dtype=float), np.asarray(traj.root_quat, dtype=float).copy()
        if traj.n_frames != d.human.n_frames:
            flip = np.concatenate([[False], np.sum(quat[1:] * quat[:-1], axis=1) < 0])  # one hemisphere
            quat = quat * np.where(np.logical_xor.accumulate(flip), -1.0, 1.0)[:, None]
            at = np.asarray(d.human.times)
            pos, quat = _interp_frames(pos, traj.times, at), _interp_frames(quat, traj.times, at)
        quat = quat[self.frames]
        return pos[self.frames], quat / np.maximum(np.linalg.norm(quat, axis=1, keepdims=True), 1e-12)

    def _travel(self) -> np.ndarray:
        """The main horizontal direction of travel: the root target's, else the first walking robot's."""
        wb = self.data.whole_body
        if wb is not None and len(wb.root_position) == self.data.human.n_frames:
            return travel_direction(np.asarray(wb.root_position)[self.frames])
        return travel_direction(next(r[0] for r in self._root.values() if r is not None))

    def _half_width(self, points: np.ndarray, name: str) -> float:
        """How far a figure's points ``(F, K, 3)`` reach across the row from its reference path."""
        rel = points - self._anchor[name][:, None, :]
        return float(np.abs(rel @ self.lateral).max()) if rel.size else 0.0

    def _bounds(self) -> np.ndarray:
        pts = [(self._human[:, self._drawn] + self.slots["human"]).reshape(-1, 3)]
        pts += [(p[:, :, :3, 3] + self.slots[name]).reshape(-1, 3) for name, p in self._poses.items()]
        pts = np.concatenate(pts)
        return np.array([pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max()])

    # -- human --------------------------------------------------------------------------------
    def _human_points(self) -> tuple[np.ndarray, np.ndarray]:
        """``(F, J, 3)`` the human skeleton at the robot's size, feet (or pelvis) placed, before its
        slot; and its reference path ``(F, 3)`` (a walking human's hips, else zeros)."""
        d = self.data
        sk = d.human.skeleton
        legs = any(sk.has_role(r) for r in ("left_foot", "left_lower_leg", "right_foot", "right_lower_leg"))
        hips = all(sk.has_role(f"{s}_upper_leg") for s in ("left", "right"))
        if self.walking and d.whole_body is not None and hips:
            return self._human_walking(d.whole_body)
        world = d.human_world
        if world is None:
            world = TargetBuilder(d.robot, d.human.skeleton).human_world(d.human)
        world = np.asarray(world)[self.frames]
        extent = float(np.ptp(world[0, :, 2])) if len(world) else 0.0
        if legs and extent > 0.3:
            s = d.robot.height / extent  # a whole body: as tall as the robot
        else:  # an upper body: the median limb scale (the spine scale of a long-torso robot would stretch it)
            s = float(np.median(list(d.targets.scales.values()))) if d.targets.scales else 1.0
        pts = world * s
        waist = d.targets.position("waist")[0] if "waist" in d.targets.frames else np.zeros(3)
        pts = pts + np.array([waist[0], 0.0, waist[2]])
        if legs:
            pts[..., 2] -= pts[0, :, 2].min()  # stand on the floor at the first frame
        return pts, np.zeros((len(pts), 3))

    def _human_bones(self) -> tuple[list[tuple[int, int]], list[int]]:
        """The human's drawn bones ``(parent, joint)`` and root joints. A "bone" whose length changes is
        a translation (a rig's root joint left on the floor while the hips walk away): not drawn, nor
        is a root joint left without bones."""
        sk, pts = self.data.human.skeleton, self._human
        lengths = {j: np.linalg.norm(pts[:, j] - pts[:, p], axis=-1) for j, p in enumerate(sk.parents) if p >= 0}
        bones = [(p, j) for j, p in enumerate(sk.parents) if p >= 0 and np.median(lengths[j]) > 1e-4
                 and np.ptp(lengths[j]) <= max(0.02, 0.1 * float(np.median(lengths[j])))]
        parents = {p for p, _ in bones}
        roots = [j for j, p in enumerate(sk.parents) if p < 0 and (j in parents or j not in sk.parents)]
        return bones, roots

    def _human_walking(self, wb) -> tuple[np.ndarray, np.ndarray]:
        """The human as the whole-body targets place it: robot axes, its ground on the floor, scaled by
        the leg scale from its first frame's hips to the robot's hips at home, so that its hips walk
        where the root target goes (:class:`retargetkit.retargeting.whole_body.WholeBodyTargetBuilder`)."""
        d = self.data
        sk = d.human.skeleton
        axes = TargetBuilder(d.robot, sk).axes
        pos = np.asarray(d.human.positions()) @ axes.T * sk.scale_to_m
        hips = 0.5 * (pos[:, sk.role_index("left_upper_leg")] + pos[:, sk.role_index("right_upper_leg")])
        kin = d.robot.kinematics
        kin.set_q(d.robot.home)
        home = 0.5 * (kin.frame_position("left_hip") + kin.frame_position("right_hip")) if {
            "left_hip", "right_hip"} <= set(d.robot.frames) else kin.frame_position("pelvis")
        origin = np.array([hips[0, 0], hips[0, 1], float(wb.contacts.ground)])
        place = lambda p: np.array([home[0], home[1], 0.0]) + float(wb.scale) * (p - origin)
        return place(pos)[self.frames], place(hips)[self.frames]

    # -- building -------------------------------------------------------------------------------
    @property
    def centre(self) -> np.ndarray:
        """The point of the robot world the viewer's orbit controls turn about (they look at the
        origin): the middle of the figures (of their whole paths, when walking)."""
        if not self.walking:
            return np.array([0.0, 0.0, self.centre_z])
        x0, x1, y0, y1 = self.bounds
        return np.array([(x0 + x1) / 2, (y0 + y1) / 2, self.centre_z])

    def draw(self, vis, play: bool = True, repetitions: int = 1) -> None:
        """Send every object, the camera and the one synchronized animation to ``vis``."""
        root = vis[ROOT]
        root.delete()
        # meshcat's orbit controls always look at the world origin: move the scene so that the
        # origin is the middle of the figures, and draw our own floor instead of meshcat's grid at z = 0
        root.set_transform(_translation(-self.centre))
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        anim = Animation(default_framerate=self.fps)
        self._draw_floor(vis)
        self._draw_human(vis, anim)
        for name in self.names:
            self._draw_robot(vis, anim, name)
        self._camera(vis)
        vis.set_animation(anim, play=play, repetitions=repetitions)

    def _floor_extent(self) -> tuple[np.ndarray, np.ndarray]:
        """The floor's (x0, x1) and (y0, y1): around the row (fixed base) or every path (walking)."""
        if not self.walking:
            width = self.spacing * (len(self.names) + 2)
            hx = max(1.5, self.spacing * 1.25)
            return np.array([-hx, hx]), np.array([-width / 2, width / 2])
        x0, x1, y0, y1 = self.bounds
        m = max(1.0, 0.5 * self.spacing)
        snap = lambda a, b: (np.floor((a - m) / 0.5) * 0.5, np.ceil((b + m) / 0.5) * 0.5)
        return np.array(snap(x0, x1)), np.array(snap(y0, y1))

    def _draw_floor(self, vis) -> None:
        g = self.geometry
        (x0, x1), (y0, y1) = self._floor_extent()
        for k, shape in enumerate(g.world_geoms):
            obj = shape.obj
            if shape.kind == "plane":  # one floor under the whole row, a hair below the grid
                if self.walking:
                    obj = mg.Mesh(geo.PlaneGeometry(x1 - x0, y1 - y0), obj.material)
                else:
                    obj = mg.Mesh(geo.PlaneGeometry(max(3.0, self.spacing * 2.5), y1 - y0), obj.material)
                t = shape.transform.copy()
                t[2, 3] -= 0.002
                if self.walking:
                    t[:2, 3] = [(x0 + x1) / 2, (y0 + y1) / 2]
            else:
                t = shape.transform
            node = vis[f"{ROOT}/floor/{_node_name(shape.name)}_{k}"]
            node.set_object(obj)
            node.set_transform(t)
        # a 0.5 m grid on the floor (z = 0), for scale, and to see planted feet stay put
        if self.walking:
            xs, ys = np.arange(x0, x1 + 1e-9, 0.5), np.arange(y0, y1 + 1e-9, 0.5)
        else:
            hx, hy = x1, y1
            xs = np.arange(-np.floor(hx / 0.5) * 0.5, hx + 1e-9, 0.5)
            ys = np.arange(-np.floor(hy / 0.5) * 0.5, hy + 1e-9, 0.5)
            x0, x1, y0, y1 = -hx, hx, -hy, hy
        segs = []
        for x in xs:
            segs += [[x, y0, 0.0], [x, y1, 0.0]]
        for y in ys:
            segs += [[x0, y, 0.0], [x1, y, 0.0]]
        grid = mg.LineSegments(mg.PointsGeometry(np.array(segs, dtype=np.float32).T),
                               mg.LineBasicMaterial(color=0x9A9A9A))
        vis[f"{ROOT}/floor/grid"].set_object(grid)

    def _label(self, vis, tracks: dict, path: str, text: str, name: str) -> None:
        """A name above the figure; a walking figure's label follows its reference path."""
        vis[f"{path}/label"].set_object(geo.label(text, LABEL_SIZE))
        above = np.array([0.0, 0.0, self.height + 0.15])
        if self.walking:
            m = np.tile(np.eye(4), (len(self.frames), 1, 1))
            m[:, :2, 3] = self._anchor[name][:, :2]
            m[:, 2, 3] = above[2]
            tracks[f"{path}/label"] = m
        else:
            vis[f"{path}/label"].set_transform(_translation(above))

    def _draw_human(self, vis, anim: Animation) -> None:
        sk = self.data.human.skeleton
        pts = self._human
        path = self.paths["human"]
        vis[path].set_transform(_translation(self.slots["human"]))
        mat = geo.material(HUMAN_RGBA)
        radius = 0.022
        # one animated node per bone (a cylinder, and a sphere at its child joint); the root joint alone
        bones, root_joints = self._bones
        tracks: dict[str, np.ndarray] = {}
        for j in root_joints:
            jp = f"{path}/joints/{_node_name(sk.names[j])}"
            vis[jp].set_object(mg.Sphere(radius * 1.5), mat)
            m = np.tile(np.eye(4), (len(pts), 1, 1))
            m[:, :3, 3] = pts[:, j]
            tracks[jp] = m
        for p, j in bones:
            bp = f"{path}/bones/{_node_name(sk.names[j])}"
            length = float(np.median(np.linalg.norm(pts[:, j] - pts[:, p], axis=-1)))
            vis[f"{bp}/bone"].set_object(mg.Cylinder(length, radius), mat)
            vis[f"{bp}/joint"].set_object(mg.Sphere(radius * 1.5), mat)
            vis[f"{bp}/joint"].set_transform(_translation([0.0, length / 2, 0.0]))
            m = np.tile(np.eye(4), (len(pts), 1, 1))
            m[:, :3, :3] = geo.rotation_y_to(pts[:, j] - pts[:, p])
            m[:, :3, 3] = (pts[:, j] + pts[:, p]) / 2
            tracks[bp] = m
        self._label(vis, tracks, path, "human", "human")
        self._animate(vis, anim, tracks)
        if self.traces:
            for role in EE_ROLES:
                if sk.has_role(role):
                    vis[f"{path}/traces/{role}"].set_object(
                        geo.line_segments(pts[:, sk.role_index(role)], 0x0B6FA0))

    def _animate(self, vis, anim: Animation, tracks: dict[str, np.ndarray]) -> None:
        """Key every node of ``tracks`` (path -> ``(F, 4, 4)``) at every frame; pose it at frame 0 too.

        meshcat applies an animation only while it plays, so the frame-0
        pose is also set directly: a paused page shows the first frame.
        """
        for p, m in tracks.items():
            vis[p].set_transform(m[0])
        for f in range(len(self.frames)):
            with anim.at_frame(vis, f) as frame:
                for p, m in tracks.items():
                    frame[p].set_transform(m[f])

    def _draw_robot(self, vis, anim: Animation, name: str) -> None:
        d = self.data
        g = self.geometry
        path = self.paths[name]
        vis[path].set_transform(_translation(self.slots[name]))
        q = self._q[name]
        root = self._root[name]
        poses = self._poses[name]
        tracks: dict[str, np.ndarray] = {}
        for k, b in enumerate(g.bodies):
            bpath = f"{path}/bodies/{_node_name(g.names[b])}"
            for i, shape in enumerate(g.body_geoms[b]):
                gn = vis[f"{bpath}/{_node_name(shape.name)}_{i}"]
                gn.set_object(shape.obj)
                gn.set_transform(shape.transform)
            if g.moving[b]:
                tracks[bpath] = poses[:, k]
            else:
                vis[bpath].set_transform(poses[0, k])
        self._label(vis, tracks, path, name, name)
        ee = {role: f for role, f in d.robot.end_effectors.items() if role in EE_ROLES}
        targets = d.targets_of(name)
        tpos = np.asarray(targets.positions)[self.frames]
        if self.show_targets:
            tm = mg.MeshBasicMaterial(color=TARGET_COLOR)
            for role, frame_name in ee.items():
                if frame_name not in targets.frames:
                    continue
                k = targets.frames.index(frame_name)
                tp = f"{path}/targets/{role}"
                vis[tp].set_object(mg.Sphere(0.025), tm)
                m = np.tile(np.eye(4), (len(tpos), 1, 1))
                m[:, :3, 3] = tpos[:, k]
                tracks[tp] = m
        self._animate(vis, anim, tracks)
        if self.traces and ee:
            roles = list(ee)
            paths = g.frame_paths(q, [ee[r] for r in roles], *(root or ()))
            for k, role in enumerate(roles):
                vis[f"{path}/traces/{role}"].set_object(geo.line_segments(paths[:, k], ROLE_COLORS.get(role, 0x333333)))
                if ee[role] in targets.frames:
                    vis[f"{path}/traces/target_{role}"].set_object(
                        geo.line_segments(tpos[:, targets.frames.index(ee[role])], TARGET_COLOR, 1.0))
        if self.traces and root is not None:  # the root path and its target's, on the floor
            lift = np.array([1.0, 1.0, 0.0])
            vis[f"{path}/traces/root"].set_object(geo.line_segments(root[0] * lift + [0, 0, 0.004], 0x444444))
            wb = getattr(targets, "whole_body", None)
            if wb is not None and len(wb.root_position) == d.human.n_frames:
                rt = np.asarray(wb.root_position)[self.frames] * lift + [0, 0, 0.006]
                vis[f"{path}/traces/target_root"].set_object(geo.line_segments(rt, TARGET_COLOR, 1.0))

    @property
    def height(self) -> float:
        return max(self.data.robot.height, float(self._human[:, self._drawn, 2].max()))

    @property
    def centre_z(self) -> float:
        return self.height / 2 + 0.1

    def _camera(self, vis) -> None:
        """Look at the row from the front (+x), slightly from above, every figure in view; a walk from
        its front and side (the row's first figure, the human, nearest), the whole walk in view."""
        height = self.height + 0.8
        # vertical fov 75 deg (meshcat's camera); assume a landscape 16:10 window
        half_h = np.tan(np.radians(75 / 2))
        if self.walking:
            az, el = np.radians(65.0), np.radians(22.0)
            look = np.cos(az) * self.forward - np.sin(az) * self.lateral
            back = np.cos(el) * look + np.array([0.0, 0.0, np.sin(el)])  # from the centre to the camera
            rel = self._fit(back, half_h, half_h * 1.6) * back
        else:
            count = len(self.names) + 1
            width = self.spacing * count
            # a little farther than just fitting the row: less perspective distortion at the ends
            dist = max(width / 2 / (half_h * 1.6), height / 2 / half_h) * 1.2
            rel = np.array([dist, 0.0, 0.2 * dist])  # from the origin = the middle of the figures
        vis["/Cameras/default"].set_transform(np.eye(4))
        # the camera sits in meshcat's y-up "rotated" frame: world (x, y, z) is (x, z, -y) there
        vis["/Cameras/default/rotated/<object>"].set_property("position", [float(rel[0]), float(rel[2]), float(-rel[1])])

    def _fit(self, back: np.ndarray, tan_v: float, tan_h: float) -> float:
        """The camera's distance from the centre along unit ``back`` at which every figure over the
        whole clip (the box of :attr:`bounds`, floor to head) is in view."""
        x0, x1, y0, y1 = self.bounds
        c = self.centre
        corners = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (0.0, self.height + 0.3)]) - c
        f = -back
        right = _unit(np.cross(f, [0.0, 0.0, 1.0]))
        up = np.cross(right, f)
        depth = corners @ f
        need = np.maximum(np.abs(corners @ right) / tan_h, np.abs(corners @ up) / tan_v) - depth
        return float(need.max()) * 1.08 + 0.3

    def summary(self) -> dict:
        out = {"figures": ["human"] + self.names, "paths": dict(self.paths), "fps": self.fps,
               "frames": int(len(self.frames)),
               "duration_s": float(self.times[-1] - self.times[0]) if len(self.times) else 0.0,
               "skipped_geoms": dict(self.geometry.skipped), "walking": bool(self.walking)}
        if self.walking:
            out["slots"] = {k: [float(v) for v in s] for k, s in self.slots.items()}
            out["root_travel_m"] = {n: float(np.linalg.norm(r[0][-1, :2] - r[0][0, :2]))
                                    for n, r in self._root.items() if r is not None}
        return out
