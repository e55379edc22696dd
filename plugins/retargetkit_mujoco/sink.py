"""The ``mujoco`` sink: kinematic playback video, contact sheet, physics tracking, live simulation."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from retargetkit.errors import RetargetkitError
from retargetkit.robots.bundle import RobotBundle
from retargetkit.sink import RetargetResult, RobotSink
from retargetkit.trajectory import JointCommand, JointTrajectory

from . import render as rd
from .camera import Follow, ViewCamera, free_camera
from .config import MujocoSinkConfig
from .physics import LiveSim, track
from .scene import GroundTrack, RobotModel, build_overlay, interpolate, root_poses, self_collisions


def _note(message: str) -> None:
    print(f"mujoco sink: {message}", file=sys.stderr)


def display_available() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform in ("darwin", "win32")


class MujocoSink(RobotSink):
    """Renders each result, measures physics tracking, and simulates live commands.

    Files go to ``<dir>/<retargeter>/<name>`` for a configured ``<dir>/<name>``;
    each is written under a temporary name and renamed when complete.

    A floating base's root pose is applied per frame; the camera follows it (:mod:`.camera`), the
    human walks beside it (:func:`.scene.build_overlay`) and its path is drawn on the floor.
    """

    def __init__(self, config: MujocoSinkConfig, robot: RobotBundle | None = None):
        self.config = config
        self.robot = robot
        self.rm: RobotModel | None = None
        self._renderer = None
        self.backend: str | None = None
        self._written: list[Path] = []
        self._pending: list[Path] = []  # temporary files being written
        self._live: dict[str, LiveSim] = {}
        self._viewers: dict[str, object] = {}
        self._viewer_noted = False
        self.timings: dict[str, float] = {}
        self._shown: dict[str, tuple[JointTrajectory, np.ndarray]] = {}  # per result, from metrics() to write_result()

    # -- lifecycle ------------------------------------------------------------------------------
    def open(self, robot: RobotBundle, retargeters: list[str]) -> None:
        self.robot = robot
        self.rm = RobotModel.for_robot(robot)

    def _model(self, robot: RobotBundle | None = None) -> RobotModel:
        if self.rm is None:
            robot = robot or self.robot
            if robot is None:
                raise RetargetkitError("mujoco sink used before open() and without a robot")
            self.open(robot, [])
        return self.rm

    def close(self, error: BaseException | None = None) -> None:
        for p in self._pending:
            p.unlink(missing_ok=True)
        self._pending.clear()
        for v in self._viewers.values():
            try:
                v.close()
            except Exception:
                pass
        self._viewers.clear()
        self._live.clear()
        self._shown.clear()
        if self._renderer is not None:
            try:
                self._renderer.close()
            except Exception:
                pass
            self._renderer = None

    def outputs(self) -> list[str]:
        return [str(p) for p in self._written]

    # -- offline --------------------------------------------------------------------------------
    def metrics(self, result: RetargetResult) -> dict:
        """``{"mujoco": ...}``: self-collisions, physics tracking and the render (its frame count and timing).

        The video and contact sheet are made here, since their figures are part of what the sink reports;
        :meth:`write_result` plays the result in the viewer.
        """
        cfg = self.config
        rm = self._model(result.robot)
        traj = result.trajectory
        qpos_adr = rm.addresses(traj.joint_names)
        if traj.has_root and not rm.floating:
            raise RetargetkitError(f"{result.name}: the trajectory has a root pose but the robot's base is fixed")
        metrics: dict = {"mode": cfg.mode}
        data = mujoco.MjData(rm.model)

        t = time.perf_counter()
        coll = self_collisions(rm, data, qpos_adr, traj.q, root_poses(traj, traj.times))
        metrics["self_collision_frames"] = coll.frames
        metrics["self_collision_pairs"] = dict(sorted(coll.pairs.items(), key=lambda kv: -kv[1]))
        metrics["trajectory_frames"] = coll.total_frames
        self.timings["collisions_s"] = time.perf_counter() - t

        shown = traj
        if cfg.physics:
            try:
                phys, cmd_times, actual, roots = track(rm, traj, cfg.command_rate)
            except RetargetkitError as e:
                if cfg.mode == "physics":
                    raise
                # the default mode: a model without position servos still gets its video
                metrics["physics_skipped"] = str(e)
                _note(f"{result.name}: physics skipped: {e}")
            else:
                metrics.update(phys)
                if cfg.mode == "physics":  # the video shows what the simulated robot did
                    root = {} if roots is None or not traj.has_root else {"root_pos": roots[:, :3],
                                                                          "root_quat": roots[:, 3:]}
                    shown = JointTrajectory(traj.joint_names, cmd_times, actual, **root)
        video, sheet = cfg.video_path(result.name), cfg.sheet_path(result.name)
        if video is not None or sheet is not None:
            self._render(result, shown, qpos_adr, data, video, sheet, metrics)
        self._shown[result.name] = (shown, qpos_adr)
        return {"mujoco": metrics}

    def write_result(self, result: RetargetResult) -> None:
        shown = self._shown.pop(result.name, None)
        if shown is None:  # called without metrics() (not by the runner): the outputs are made all the same
            self.metrics(result)
            shown = self._shown.pop(result.name)
        if self.config.viewer:
            self._play_in_viewer(result.name, *shown)

    def _get_renderer(self, extra_geoms: int):
        if self._renderer is None:
            cfg = self.config
            self._renderer, self.backend = rd.make_renderer(self.rm.model, cfg.width, cfg.height,
                                                            max_geom=10000 + extra_geoms)
        return self._renderer

    def _camera(self, data, traj: JointTrajectory, extra_points: np.ndarray | None = None) -> ViewCamera:
        """The model's ``front`` camera, else a free one framing the robot (and ``extra_points``) at the
        first frame (``data``), facing the robot; for a floating base it follows the root."""
        rm = self.rm
        m = rm.model
        follow = Follow(traj.times, traj.root_pos) if traj.has_root else None
        if rm.front_camera is not None:
            return ViewCamera(m, rm.front_camera, follow)
        bodies = np.flatnonzero(rm.robot_body)
        pts = data.xpos[bodies] if len(bodies) else np.zeros((1, 3))
        if extra_points is not None and len(extra_points):
            pts = np.concatenate([pts, extra_points])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        heading = rm.heading(data.qpos[rm.root_qpos:rm.root_qpos + 7]) if rm.floating else 0.0
        cam = free_camera(m, 0.5 * (lo + hi), float(max(np.max(hi - lo), 0.5)), heading)
        return ViewCamera(m, cam, follow)

    def _render(self, result: RetargetResult, traj: JointTrajectory, qpos_adr, data, video: Path | None,
                sheet: Path | None, metrics: dict) -> None:
        cfg = self.config
        rm = self.rm
        m = rm.model
        roots0 = root_poses(traj, traj.times[:1])
        heading = rm.heading(roots0[0]) if roots0 is not None else 0.0
        overlay = build_overlay(result, heading=heading) if cfg.show_human else None
        ground = GroundTrack(traj.times, traj.root_pos) if traj.has_root else None
        if traj.has_root:  # a finite floor reaches past the root's path
            rm.cover_floor(traj.root_pos[:, :2])
        renderer = self._get_renderer((overlay.n_geoms if overlay else 0) + (ground.n_geoms if ground else 0))
        t0, t1 = float(traj.times[0]), float(traj.times[-1])

        def frame(t: float, q: np.ndarray, root: np.ndarray | None, camera: ViewCamera) -> np.ndarray:
            rm.pose(data, qpos_adr, q, root)
            cam = camera.at(t)
            mujoco.mj_kinematics(m, data)
            mujoco.mj_comPos(m, data)
            mujoco.mj_camlight(m, data)
            renderer.update_scene(data, camera=cam)
            if ground is not None:
                ground.add_to(renderer.scene, t)
            if overlay is not None:
                overlay.add_to(renderer.scene, t)
            return renderer.render()

        # the camera from the first pose (placed once, so the video does not shake; it follows a floating base)
        rm.pose(data, qpos_adr, traj.q[0], None if roots0 is None else roots0[0])
        mujoco.mj_kinematics(m, data)
        camera = self._camera(data, traj, overlay.skeleton[0] if overlay is not None and overlay.skeleton is not None
                              else None)
        kind = "physics" if cfg.mode == "physics" else "kinematic"
        writer = None
        done: list[Path] = []  # this result's finished files, removed again if a later one fails
        try:
            if video is not None:
                fps = cfg.video_fps(result.trajectory.fps)
                times = rd.sample_times(t0, t1, fps)
                qs = interpolate(traj, times)
                roots = root_poses(traj, times)
                writer = rd.VideoWriter(video, fps)
                self._pending.append(writer.tmp)
                start = time.perf_counter()
                for i, (t, q) in enumerate(zip(times, qs)):
                    img = frame(t, q, None if roots is None else roots[i], camera)
                    writer.append(rd.label(img, [f"{result.name}  t = {t - t0:5.2f} s", kind]))
                elapsed = time.perf_counter() - start
                writer.finish()
                self._pending.remove(writer.tmp)
                done.append(video)
                writer = None
                metrics["video_frames"] = len(times)
                metrics["video_fps"] = fps
                metrics["render_s_per_frame"] = elapsed / max(1, len(times))
                self.timings["render_s_per_frame"] = metrics["render_s_per_frame"]
            if sheet is not None:
                times = rd.evenly_spaced(t0, t1, cfg.frames)
                qs = interpolate(traj, times)
                roots = root_poses(traj, times)
                frames = [frame(t, q, None if roots is None else roots[i], camera)
                          for i, (t, q) in enumerate(zip(times, qs))]
                img = rd.contact_sheet(frames, [f"t = {t - t0:.2f} s" for t in times], title=f"{result.name} ({kind})")
                rd.write_png(sheet, img)
                done.append(sheet)
        except BaseException:
            # a result is written whole or not at all
            if writer is not None:
                writer.abort()
                if writer.tmp in self._pending:
                    self._pending.remove(writer.tmp)
            for p in done:
                p.unlink(missing_ok=True)
            raise
        finally:
            camera.restore()
        self._written.extend(done)

    def _viewer_ok(self) -> bool:
        if display_available():
            return True
        if not self._viewer_noted:
            _note("viewer: true but no display (DISPLAY is not set); carrying on without the viewer")
            self._viewer_noted = True
        return False

    def _open_viewer(self, name: str, data, model=None):
        if name in self._viewers:
            return self._viewers[name]
        if not self._viewer_ok():
            return None
        try:
            import mujoco.viewer

            v = mujoco.viewer.launch_passive(self.rm.model if model is None else model, data)
        except Exception as e:
            _note(f"cannot open the viewer ({rd._first_line(e)}); carrying on without it")
            self._viewer_noted = True
            self.config = type(self.config)(**{**self.config.__dict__, "viewer": False})
            return None
        self._viewers[name] = v
        return v

    def _play_in_viewer(self, name: str, traj: JointTrajectory, qpos_adr) -> None:
        """Play the trajectory once, in real time, in the passive viewer."""
        m = self.rm.model
        data = mujoco.MjData(m)
        v = self._open_viewer(f"offline:{name}", data)
        if v is None:
            return
        start = time.perf_counter()
        t0 = float(traj.times[0])
        roots = root_poses(traj, traj.times)
        for i, (t, q) in enumerate(zip(traj.times, traj.q)):
            if not v.is_running():
                break
            delay = (t - t0) - (time.perf_counter() - start)
            if delay > 0:
                time.sleep(delay)
            with v.lock():
                self.rm.pose(data, qpos_adr, q, None if roots is None else roots[i])
                mujoco.mj_forward(m, data)
            v.sync()

    # -- live -----------------------------------------------------------------------------------
    def send(self, name: str, command: JointCommand) -> None:
        rm = self._model()
        sim = self._live.get(name)
        if sim is None:
            sim = self._live[name] = LiveSim(rm)
        viewer = self._open_viewer(name, sim.data, sim.model) if self.config.viewer else None
        args = (command.time, command.joint_names, command.q, command.root_pos, command.root_quat)
        if viewer is not None:
            with viewer.lock():
                sim.command(*args)
            viewer.sync()
        else:
            sim.command(*args)

    def live_state(self, name: str) -> np.ndarray:
        """Current simulated joint positions of retargeter ``name`` (trajectory order of its commands)."""
        return self._live[name].joint_positions()
