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

    def poses(self, q: np.ndarray) -> np.ndarray:
        """``(T, B, 4, 4)`` world poses of :attr:`bodies` over joint vectors ``q`` ``(T, n)``."""
        kin = self.robot.kinematics
        out = np.empty((len(q), len(self.bodies), 4, 4))
        for t, row in enumerate(q):
            kin.set_q(row)
            for k, b in enumerate(self.bodies):
                out[t, k] = self._body_pose(kin.data, b)
        return out

    def frame_paths(self, q: np.ndarray, frames: list[str]) -> np.ndarray:
        return self.robot.kinematics.trajectory(q, frames)


class CompareScene:
    """Builds the scene into any :class:`meshcat.Visualizer` (a live server or the static recorder).

    Args:
        data: the motion, targets and trajectories.
        traces: draw the head and hand paths (robots, their targets and the human).
        max_fps: animation keyframe rate cap (the clip is resampled; default 30).
        spacing: distance between figures in metres (default: the robot's height).
    """

    def __init__(self, data: CompareData, traces: bool = False, max_fps: float = 30.0,
                 spacing: float | None = None, show_targets: bool = True):
        self.data = data
        self.traces = traces
        self.show_targets = show_targets
        robot = data.robot
        self.geometry = RobotGeometry(robot)
        src_fps = float(data.human.fps) if data.human.fps > 0 else 30.0
        self.stride = max(1, int(np.ceil(src_fps / max_fps - 1e-9)))
        self.fps = src_fps / self.stride
        n = data.human.n_frames
        self.frames = np.arange(0, n, self.stride)
        self.times = data.human.times[self.frames] if len(data.human.times) == n else self.frames / src_fps
        self.names = list(data.trajectories)
        self._q = {name: self._robot_q(name) for name in self.names}
        self._poses = {name: self.geometry.poses(q) for name, q in self._q.items()}
        self._human = self._human_points()
        if spacing is None:  # wide enough that outstretched arms of neighbours never meet
            half = [float(np.abs(self._human[..., 1]).max()) + 0.05]
            half += [float(np.abs(p[:, :, 1, 3]).max()) + 0.15 for p in self._poses.values()]
            spacing = max(1.0, 2 * max(half) + 0.2)
        self.spacing = float(spacing)
        count = len(self.names) + 1
        self.slots = {"human": np.array([0.0, (0 - (count - 1) / 2) * self.spacing, 0.0])}
        for i, name in enumerate(self.names, start=1):
            self.slots[name] = np.array([0.0, (i - (count - 1) / 2) * self.spacing, 0.0])
        # relative to the Visualizer's root (/meshcat): the scene tree shows /meshcat/retargetkit/...
        self.paths: dict[str, str] = {"human": f"{ROOT}/human"}
        self.paths.update({name: f"{ROOT}/robot_{_node_name(name)}" for name in self.names})

    def _robot_q(self, name: str) -> np.ndarray:
        """Joint vectors of retargeter ``name`` at the scene's frames, in the bundle's order."""
        d = self.data
        traj = d.trajectories[name]
        q = robot_order(d.robot, traj)
        if traj.n_frames != d.human.n_frames:  # resample onto the motion's clock
            q = _interp_frames(q, traj.times, np.asarray(d.human.times))
        return q[self.frames]

    # -- human --------------------------------------------------------------------------------
    def _human_points(self) -> np.ndarray:
        """``(F, J, 3)`` the human skeleton at the robot's size, feet (or pelvis) placed, in its slot."""
        d = self.data
        world = d.human_world
        if world is None:
            world = TargetBuilder(d.robot, d.human.skeleton).human_world(d.human)
        world = np.asarray(world)[self.frames]
        sk = d.human.skeleton
        legs = any(sk.has_role(r) for r in ("left_foot", "left_lower_leg", "right_foot", "right_lower_leg"))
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
        return pts

    # -- building -------------------------------------------------------------------------------
    def draw(self, vis, play: bool = True, repetitions: int = 1) -> None:
        """Send every object, the camera and the one synchronized animation to ``vis``."""
        root = vis[ROOT]
        root.delete()
        # meshcat's orbit controls always look at the world origin: lower the scene so that the
        # origin is the middle of the figures, and draw our own floor instead of meshcat's grid at z = 0
        root.set_transform(_translation([0.0, 0.0, -self.centre_z]))
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        anim = Animation(default_framerate=self.fps)
        self._draw_floor(vis)
        self._draw_human(vis, anim)
        for name in self.names:
            self._draw_robot(vis, anim, name)
        self._camera(vis)
        vis.set_animation(anim, play=play, repetitions=repetitions)

    def _draw_floor(self, vis) -> None:
        g = self.geometry
        width = self.spacing * (len(self.names) + 2)
        for k, shape in enumerate(g.world_geoms):
            obj = shape.obj
            if shape.kind == "plane":  # one floor under the whole row, a hair below meshcat's grid
                obj = mg.Mesh(geo.PlaneGeometry(max(3.0, self.spacing * 2.5), width), obj.material)
                t = shape.transform.copy()
                t[2, 3] -= 0.002
            else:
                t = shape.transform
            node = vis[f"{ROOT}/floor/{_node_name(shape.name)}_{k}"]
            node.set_object(obj)
            node.set_transform(t)
        # a 0.5 m grid on the floor, for scale
        hx, hy = max(1.5, self.spacing * 1.25), width / 2
        segs = []
        for x in np.arange(-np.floor(hx / 0.5) * 0.5, hx + 1e-9, 0.5):
            segs += [[x, -hy, 0.0], [x, hy, 0.0]]
        for y in np.arange(-np.floor(hy / 0.5) * 0.5, hy + 1e-9, 0.5):
            segs += [[-hx, y, 0.0], [hx, y, 0.0]]
        grid = mg.LineSegments(mg.PointsGeometry(np.array(segs, dtype=np.float32).T),
                               mg.LineBasicMaterial(color=0x9A9A9A))
        vis[f"{ROOT}/floor/grid"].set_object(grid)

    def _draw_human(self, vis, anim: Animation) -> None:
        sk = self.data.human.skeleton
        pts = self._human
        path = self.paths["human"]
        vis[path].set_transform(_translation(self.slots["human"]))
        mat = geo.material(HUMAN_RGBA)
        radius = 0.022
        # one animated node per bone (a cylinder, and a sphere at its child joint); the root joint alone
        bones = [(p, j) for j, p in enumerate(sk.parents) if p >= 0
                 and np.median(np.linalg.norm(pts[:, j] - pts[:, p], axis=-1)) > 1e-4]
        tracks: dict[str, np.ndarray] = {}
        root_joints = [j for j, p in enumerate(sk.parents) if p < 0]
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
        self._animate(vis, anim, tracks)
        top = float(pts[:, :, 2].max())
        vis[f"{path}/label"].set_object(geo.label("human", LABEL_SIZE))
        vis[f"{path}/label"].set_transform(_translation([0.0, 0.0, self.height + 0.15]))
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
        vis[f"{path}/label"].set_object(geo.label(name, LABEL_SIZE))
        vis[f"{path}/label"].set_transform(_translation([0.0, 0.0, self.height + 0.15]))
        ee = {role: f for role, f in d.robot.end_effectors.items() if role in EE_ROLES}
        tpos = np.asarray(d.targets.positions)[self.frames]
        if self.show_targets:
            tm = mg.MeshBasicMaterial(color=TARGET_COLOR)
            for role, frame_name in ee.items():
                if frame_name not in d.targets.frames:
                    continue
                k = d.targets.frames.index(frame_name)
                tp = f"{path}/targets/{role}"
                vis[tp].set_object(mg.Sphere(0.025), tm)
                m = np.tile(np.eye(4), (len(tpos), 1, 1))
                m[:, :3, 3] = tpos[:, k]
                tracks[tp] = m
        self._animate(vis, anim, tracks)
        if self.traces and ee:
            roles = list(ee)
            paths = g.frame_paths(q, [ee[r] for r in roles])
            for k, role in enumerate(roles):
                vis[f"{path}/traces/{role}"].set_object(geo.line_segments(paths[:, k], ROLE_COLORS.get(role, 0x333333)))
                if ee[role] in d.targets.frames:
                    vis[f"{path}/traces/target_{role}"].set_object(
                        geo.line_segments(tpos[:, d.targets.frames.index(ee[role])], TARGET_COLOR, 1.0))

    @property
    def height(self) -> float:
        return max(self.data.robot.height, float(self._human[..., 2].max()))

    @property
    def centre_z(self) -> float:
        return self.height / 2 + 0.1

    def _camera(self, vis) -> None:
        """Look at the row from the front (+x), slightly from above, every figure in view."""
        count = len(self.names) + 1
        width = self.spacing * count
        height = self.height + 0.8
        # vertical fov 75 deg (meshcat's camera); assume a landscape 16:10 window
        half_h = np.tan(np.radians(75 / 2))
        # a little farther than just fitting the row: less perspective distortion at the ends
        dist = max(width / 2 / (half_h * 1.6), height / 2 / half_h) * 1.2
        rel = np.array([dist, 0.0, 0.2 * dist])  # from the origin = the middle of the figures
        vis["/Cameras/default"].set_transform(np.eye(4))
        # the camera sits in meshcat's y-up "rotated" frame: world (x, y, z) is (x, z, -y) there
        vis["/Cameras/default/rotated/<object>"].set_property("position", [float(rel[0]), float(rel[2]), float(-rel[1])])

    def summary(self) -> dict:
        return {"figures": ["human"] + self.names, "paths": dict(self.paths), "fps": self.fps,
                "frames": int(len(self.frames)), "duration_s": float(self.times[-1] - self.times[0]) if len(self.times) else 0.0,
                "skipped_geoms": dict(self.geometry.skipped)}
