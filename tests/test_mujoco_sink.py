"""The ``mujoco`` sink: real MuJoCo, offscreen (EGL) rendering, physics. A fixed base on the Torobo bundle; a
floating base on the small floater of tests/floating_robot.py (the render follows the root, physics drives it) and on
the whole G1 with a shared Bandai walk."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from retargetkit import registry  # noqa: E402
from retargetkit.context import BuildContext  # noqa: E402
from retargetkit.errors import ConfigError, RetargetkitError  # noqa: E402
from retargetkit.sink import RetargetResult, sink_metrics  # noqa: E402
from retargetkit.trajectory import JointCommand, JointTrajectory  # noqa: E402

W, H = 320, 240
FPS = 30.0
DURATION = 3.0
DEMO = Path(__file__).resolve().parents[1] / "retargetkit" / "data" / "demo.bvh"


@pytest.fixture(scope="module")
def gl(robot):
    """Skip (with the reason) only when no offscreen GL backend works at all."""
    import mujoco

    from retargetkit_mujoco.render import make_renderer

    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
    try:
        renderer, backend = make_renderer(model, 64, 64)
    except RetargetkitError as e:
        pytest.skip(f"offscreen OpenGL unavailable: {e}")
    renderer.close()
    return backend


def smooth_trajectory(robot, duration=DURATION, fps=FPS, amplitude=0.15, freq=0.25) -> JointTrajectory:
    """Sinusoids about the home pose, kept inside every joint's range."""
    t = np.arange(int(round(duration * fps)) + 1) / fps
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    centre = np.clip(robot.home, lo + amplitude + 0.05, hi - amplitude - 0.05)
    phase = np.arange(robot.n_joints) * 0.7
    q = centre + amplitude * np.sin(2 * np.pi * freq * t[:, None] + phase)
    assert np.all(q >= lo) and np.all(q <= hi)
    return JointTrajectory(robot.joint_names, t, q)


def build(config, key="sinks[1]"):
    from retargetkit.robots.bundle import get_robot

    return registry.build("sink", "mujoco", config, BuildContext(robot=get_robot("torobo"), key=key))


def hand_over(sink, result: RetargetResult) -> None:
    """What the offline runner does with a result: the sinks' declared metrics merged in, then write_result."""
    result.metrics.update(sink_metrics([sink], result))
    sink.write_result(result)


def human_and_targets(robot, duration=DURATION):
    """The demo clip's first seconds at 30 fps and their targets, or (None, None) without the clip."""
    if not DEMO.is_file():
        return None, None
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import with_profile
    from retargetkit.retargeting.targets import TargetBuilder

    motion = read_bvh(DEMO)
    motion = motion.with_skeleton(with_profile(motion.skeleton, None)).resample(FPS)
    motion = motion.slice(0, int(round(duration * FPS)) + 1)
    return motion, TargetBuilder(robot, motion.skeleton).build(motion)


@pytest.fixture(scope="module")
def rendered(robot, gl, tmp_path_factory):
    """One full run: video + contact sheet + physics for retargeter ``smooth``."""
    out = tmp_path_factory.mktemp("mujoco")
    sink = build({"render": str(out / "render.mp4"), "width": W, "height": H})
    sink.open(robot, ["smooth"])
    human, targets = human_and_targets(robot)
    result = RetargetResult("smooth", smooth_trajectory(robot), human, robot, {}, targets)
    hand_over(sink, result)
    sink.close()
    return out, sink, result


def test_video_is_readable_with_every_frame(rendered):
    import imageio.v2 as imageio

    out, sink, result = rendered
    video = out / "smooth" / "render.mp4"
    assert video.is_file()
    assert str(video) in sink.outputs()
    reader = imageio.get_reader(str(video), format="FFMPEG")
    frames = [f for f in reader]
    reader.close()
    assert len(frames) == int(DURATION * FPS) + 1 == result.metrics["mujoco"]["video_frames"]
    assert frames[0].shape == (H, W, 3)
    for f in (frames[0], frames[len(frames) // 2], frames[-1]):
        assert f.astype(float).std() > 20, "blank frame"
    moved = np.abs(frames[0].astype(float) - frames[len(frames) // 2].astype(float)).mean()
    assert moved > 1.0, "the robot does not move in the video"
    # no temporary files left behind
    assert sorted(p.name for p in (out / "smooth").iterdir()) == ["contact_sheet.png", "render.mp4"]


def test_contact_sheet_grid(rendered):
    import imageio.v2 as imageio

    from retargetkit_mujoco.render import sheet_grid

    out, sink, _ = rendered
    sheet = imageio.imread(out / "smooth" / "contact_sheet.png")
    rows, cols = sheet_grid(8)
    assert (rows, cols) == (2, 4)
    assert sheet.shape[:2] == (rows * (H // 2), cols * (W // 2))
    assert sheet.std() > 20
    tiles = [sheet[r * (H // 2):(r + 1) * (H // 2), c * (W // 2):(c + 1) * (W // 2)] for r in range(rows) for c in range(cols)]
    assert np.abs(tiles[0].astype(float) - tiles[-1].astype(float)).mean() > 1.0


def test_human_overlay_is_drawn(rendered):
    import imageio.v2 as imageio

    from retargetkit_mujoco.scene import HUMAN_RGBA

    out, _, result = rendered
    if result.human is None:
        pytest.skip(f"demo clip {DEMO} missing")
    frame = imageio.imread(out / "smooth" / "contact_sheet.png").astype(int)
    target = (np.asarray(HUMAN_RGBA[:3]) * 255).astype(int)
    near = np.abs(frame - target).max(axis=-1) < 60
    assert near.sum() > 200, "no human skeleton pixels in the contact sheet"


def test_physics_tracking_metrics(rendered):
    _, _, result = rendered
    m = result.metrics["mujoco"]
    for key in ("tracking_rms_rad", "tracking_max_rad", "per_joint_rms_rad", "command_rate_hz", "sim_timestep",
                "realtime_factor", "self_collision_frames", "tracking_lag_s", "tracking_rms_at_lag_rad"):
        assert key in m, key
    assert m["command_rate_hz"] == 25.0
    assert m["sim_timestep"] == pytest.approx(0.002)
    assert set(m["per_joint_rms_rad"]) == set(result.robot.joint_names)
    assert 0.0 < m["tracking_rms_rad"] < 0.05
    assert m["tracking_max_rad"] >= m["tracking_rms_rad"]
    assert m["realtime_factor"] > 1.0
    assert m["self_collision_frames"] == 0
    # the servos (kv / kp = 0.1 s) lag: the motion is followed closely once the lag is allowed for
    assert 0.05 <= m["tracking_lag_s"] <= 0.25
    assert m["tracking_rms_at_lag_rad"] < 0.5 * m["tracking_rms_rad"]


def test_physics_is_fast_for_a_long_clip(robot):
    """A 10 s clip (500 Hz, 25 Hz commands) must simulate in well under a few seconds."""
    sink = build({"mode": "physics"})
    sink.open(robot, ["long"])
    traj = smooth_trajectory(robot, duration=10.0)
    result = RetargetResult("long", traj, None, robot)
    declared = sink.metrics(result)
    assert set(declared) == {"mujoco"} and result.metrics == {}  # declared, not written into the result
    result.metrics.update(declared)
    sink.write_result(result)
    sink.close()
    m = result.metrics["mujoco"]
    assert m["sim_time_s"] == pytest.approx(10.0)
    assert m["realtime_factor"] > 5.0
    assert m["tracking_rms_rad"] < 0.05
    assert sink.outputs() == []


def _colliding_pose(robot):
    """A seeded random pose in which two robot bodies touch."""
    import mujoco

    from retargetkit_mujoco.scene import RobotModel, self_collisions

    rm = RobotModel(robot.model_path)
    rm.set_base_body(robot.base_body)
    data = mujoco.MjData(rm.model)
    adr = rm.addresses(robot.joint_names)
    rng = np.random.default_rng(0)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    assert self_collisions(rm, data, adr, robot.home[None]).frames == 0
    for _ in range(2000):
        q = rng.uniform(lo, hi)
        if self_collisions(rm, data, adr, q[None]).frames:
            return q
    pytest.fail("no self-colliding pose found")


def test_self_collision_frames_are_counted(robot):
    q_hit = _colliding_pose(robot)
    q = np.array([robot.home] * 6 + [q_hit] * 4 + [robot.home] * 2)
    traj = JointTrajectory(robot.joint_names, np.arange(len(q)) / 30.0, q)
    sink = build({"mode": "kinematic"})
    sink.open(robot, ["hit"])
    result = RetargetResult("hit", traj, None, robot)
    hand_over(sink, result)
    sink.close()
    m = result.metrics["mujoco"]
    assert m["self_collision_frames"] == 4
    assert m["self_collision_pairs"] and all(v == 4 for v in m["self_collision_pairs"].values())
    assert "tracking_rms_rad" not in m  # kinematic mode runs no physics


class Boom(Exception):
    pass


def test_failed_render_leaves_no_partial_files(robot, gl, tmp_path, monkeypatch):
    from retargetkit_mujoco import render

    calls = {"n": 0}
    real_label = render.label

    def failing_label(image, lines, size=None):
        calls["n"] += 1
        if calls["n"] > 5:
            raise Boom("interrupted mid-video")
        return real_label(image, lines, size)

    sink = build({"render": str(tmp_path / "render.mp4"), "width": W, "height": H, "mode": "kinematic"})
    sink.open(robot, ["broken"])
    monkeypatch.setattr(render, "label", failing_label)
    result = RetargetResult("broken", smooth_trajectory(robot, duration=1.0), None, robot)
    with pytest.raises(Boom) as info:
        hand_over(sink, result)
    sink.close(info.value)
    folder = tmp_path / "broken"
    assert not folder.exists() or list(folder.iterdir()) == []
    assert sink.outputs() == []


def test_close_with_error_removes_pending_files(robot, tmp_path):
    sink = build({"render": str(tmp_path / "render.mp4")})
    sink.open(robot, ["x"])
    partial = tmp_path / "x" / ".render.partial-1.mp4"
    partial.parent.mkdir()
    partial.write_bytes(b"half a video")
    sink._pending.append(partial)  # as left by an interrupted writer
    sink.close(RuntimeError("run failed"))
    assert not partial.exists()


@pytest.mark.parametrize("config, key, words", [
    ({"colour": "red"}, "sinks[1].colour", "unknown key"),
    ({"render": "out/video.avi"}, "sinks[1].render", ".mp4"),
    ({"mode": "dynamic"}, "sinks[1].mode", "kinematic"),
    ({"width": 321}, "sinks[1].width", "even"),
    ({"frames": 0}, "sinks[1].frames", "integer"),
    ({"command_rate": "fast"}, "sinks[1].command_rate", "number"),
    ({"show_human": "yes"}, "sinks[1].show_human", "bool"),
])
def test_bad_config_is_a_config_error_with_key(robot, config, key, words):
    with pytest.raises(ConfigError) as info:
        build(config)
    assert info.value.key == key
    assert words in str(info.value)


def test_paths_per_retargeter():
    from retargetkit_mujoco.config import parse_config

    ctx = BuildContext()
    c = parse_config({"render": "out/render.mp4"}, ctx)
    assert c.video_path("mink") == Path("out/mink/render.mp4")
    assert c.sheet_path("mink") == Path("out/mink/contact_sheet.png")
    c = parse_config({"render": "out/render.mp4", "contact_sheet": False}, ctx)
    assert c.sheet_path("mink") is None
    c = parse_config({"contact_sheet": "sheets/s.png"}, ctx)
    assert c.video_path("mink") is None and c.sheet_path("mink") == Path("sheets/mink/s.png")
    c = parse_config({}, ctx)
    assert c.video is None and c.sheet is None and c.mode == "both" and c.command_rate == 25.0
    assert c.video_fps(50.0) == 30.0 and c.video_fps(24.0) == 24.0


def test_live_send_tracks_commands(robot, capfd, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    sink = build({"viewer": True})
    sink.open(robot, ["live"])
    traj = smooth_trajectory(robot, duration=2.0, fps=25.0)
    for i, (t, q) in enumerate(zip(traj.times, traj.q)):
        sink.send("live", JointCommand(i, float(t), traj.joint_names, q))
    sim = sink._live["live"]
    assert sim.data.time == pytest.approx(2.0, abs=0.003)
    assert np.abs(sink.live_state("live") - traj.q[-1]).max() < 0.1
    sink.close()
    err = capfd.readouterr().err
    assert err.count("no display") == 1


def test_physics_mode_sheet_shows_the_simulated_robot(robot, gl, tmp_path):
    sink = build({"contact_sheet": str(tmp_path / "sheet.png"), "mode": "physics", "frames": 4,
                  "width": 160, "height": 120})
    sink.open(robot, ["sim"])
    result = RetargetResult("sim", smooth_trajectory(robot, duration=1.0), None, robot)
    hand_over(sink, result)
    sink.close()
    assert sink.outputs() == [str(tmp_path / "sim" / "sheet.png")]
    assert result.metrics["mujoco"]["mode"] == "physics"
    assert result.metrics["mujoco"]["tracking_rms_rad"] < 0.05


def test_write_result_alone_still_makes_the_outputs(robot, gl, tmp_path):
    """A caller that does not ask for metrics() first (code written before it) still gets the files."""
    sink = build({"contact_sheet": str(tmp_path / "sheet.png"), "mode": "kinematic", "frames": 2,
                  "width": 160, "height": 120})
    sink.open(robot, ["alone"])
    result = RetargetResult("alone", smooth_trajectory(robot, duration=0.5), None, robot)
    sink.write_result(result)
    sink.close()
    assert sink.outputs() == [str(tmp_path / "alone" / "sheet.png")]
    assert result.metrics == {}


# -- a floating base: the render follows the root, physics drives it ------------------------------

TRAVEL_M = 2.0


def _servo_model(xml: str, kp: float = 50.0, kv: float = 5.0) -> str:
    """The floater's MJCF with a position servo on every hinge."""
    import re

    joints = re.findall(r'<joint name="([^"]+)"', xml)
    servos = "".join(f'<position joint="{j}" kp="{kp}" kv="{kv}"/>' for j in joints)
    return xml.replace("</mujoco>", f"<actuator>{servos}</actuator></mujoco>")


@pytest.fixture(scope="module")
def floater(tmp_path_factory):
    """The small floating-base bundle of tests/floating_robot.py, with position servos (for physics)."""
    from floating_robot import write_floating_bundle

    from retargetkit.robots.bundle import get_robot

    path = write_floating_bundle(tmp_path_factory.mktemp("bundle") / "floater")
    model = path.parent / "floater.xml"
    model.write_text(_servo_model(model.read_text()))
    return get_robot(str(path))


def walking_trajectory(robot, duration=3.0, fps=30.0, travel=TRAVEL_M, joints=True) -> JointTrajectory:
    """The root walks ``travel`` metres along +x (swaying 5 cm sideways, bobbing 2 cm) at the floater's
    standing height and heading; the joints swing about the T-pose (or stay there)."""
    from floating_robot import PELVIS_QUAT, PELVIS_Z

    t = np.arange(int(round(duration * fps)) + 1) / fps
    root_pos = np.column_stack([travel * t / t[-1], 0.05 * np.sin(2 * np.pi * t), PELVIS_Z + 0.02 * np.sin(4 * np.pi * t)])
    root_quat = np.tile(PELVIS_QUAT, (len(t), 1))
    q = np.zeros((len(t), robot.n_joints))
    if joints:
        lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
        q = np.clip(0.3 * np.sin(2 * np.pi * 0.5 * t[:, None] + np.arange(robot.n_joints)), lo + 0.05, hi - 0.05)
    return JointTrajectory(robot.joint_names, t, q, root_pos=root_pos, root_quat=root_quat)


def build_for(robot, config, key="sinks[1]"):
    return registry.build("sink", "mujoco", config, BuildContext(robot=robot, key=key))


@pytest.fixture
def seen(monkeypatch):
    """What each rendered frame showed: the sink's MjData (qpos, body and camera positions) and a free camera's
    lookat."""
    import mujoco

    frames: list[dict] = []
    real = mujoco.Renderer.update_scene

    def update_scene(self, data, camera=-1, *args, **kwargs):
        frames.append({"qpos": np.array(data.qpos), "xpos": np.array(data.xpos), "cam_xpos": np.array(data.cam_xpos),
                       "light_xpos": np.array(data.light_xpos),
                       "lookat": None if isinstance(camera, (int, str)) else np.array(camera.lookat)})
        return real(self, data, camera, *args, **kwargs)

    monkeypatch.setattr(mujoco.Renderer, "update_scene", update_scene)
    return frames


def test_floating_base_render_follows_the_root(floater, gl, tmp_path, seen):
    from retargetkit_mujoco.render import evenly_spaced, sample_times
    from retargetkit_mujoco.scene import root_poses, world_planes

    traj = walking_trajectory(floater)
    sink = build_for(floater, {"render": str(tmp_path / "render.mp4"), "mode": "kinematic", "frames": 8,
                               "width": 160, "height": 120})
    sink.open(floater, ["walk"])
    rm = sink.rm
    assert rm.floating and rm.floor_added  # the floater's model has no floor: the sink adds a checker plane
    floor = world_planes(rm.model)
    assert len(floor) == 1 and rm.model.geom_pos[floor[0], 2] == 0.0
    result = RetargetResult("walk", traj, None, floater)
    hand_over(sink, result)
    sink.close()
    assert sorted(p.name for p in (tmp_path / "walk").iterdir()) == ["contact_sheet.png", "render.mp4"]
    times = np.concatenate([sample_times(0.0, traj.times[-1], 30.0), evenly_spaced(0.0, traj.times[-1], 8)])
    assert len(seen) == len(times)
    want = root_poses(traj, times)
    root = np.array([f["xpos"][rm.root_body] for f in seen])
    # the rendered robot's root is the trajectory's, frame by frame, and walks the 2 m
    np.testing.assert_allclose(root, want[:, :3], atol=1e-9)
    np.testing.assert_allclose(np.array([f["qpos"][rm.root_qpos + 3:rm.root_qpos + 7] for f in seen]), want[:, 3:],
                               atol=1e-9)
    assert root[len(times) - 9, 0] - root[0, 0] == pytest.approx(TRAVEL_M)
    # the camera's lookat follows the root's horizontal path (smoothly: the sway is not followed), not its height
    lookat = np.array([f["lookat"] for f in seen])
    assert lookat[-1, 0] - lookat[0, 0] == pytest.approx(TRAVEL_M, abs=0.05)
    offset = lookat[:, :2] - root[:, :2]
    assert np.abs(offset - offset[0]).max() < 0.1  # within the 5 cm sway
    assert np.ptp(lookat[:, 1]) < 0.25 * np.ptp(root[:, 1])
    assert np.ptp(lookat[:, 2]) == 0.0
    # the sheet's first and last tiles differ (the robot's pose and the floor under it), none is blank
    import imageio.v2 as imageio

    sheet = imageio.imread(tmp_path / "walk" / "contact_sheet.png").astype(float)
    th, tw = 60, 80
    tiles = [sheet[r * th:(r + 1) * th, c * tw:(c + 1) * tw] for r in range(2) for c in range(4)]
    assert all(t.std() > 10 for t in tiles)
    assert np.abs(tiles[0] - tiles[-1]).mean() > 1.0


def test_a_fixed_world_camera_is_carried_along(floater, gl, tmp_path, seen):
    """A model's ``front`` camera fixed in the world follows the root too, as do the world's lights; both are put
    back after."""
    import shutil

    from retargetkit.robots.bundle import get_robot

    folder = tmp_path / "floater_cam"
    shutil.copytree(Path(floater.model_path).parent, folder)
    xml = folder / "floater.xml"
    xml.write_text(xml.read_text().replace(
        "<worldbody>", '<worldbody><camera name="front" pos="3 -1 1.2" xyaxes="0.3 0.95 0 -0.2 0.1 1"/>'))
    robot = get_robot(str(folder / "robot.yaml"))
    sink = build_for(robot, {"contact_sheet": str(tmp_path / "s.png"), "mode": "kinematic", "frames": 3,
                             "width": 64, "height": 48})
    sink.open(robot, ["cam"])
    cam = sink.rm.front_camera
    before = sink.rm.model.cam_pos[cam].copy()
    assert sink.rm.model.nlight == 1  # the light the sink adds with the floor
    light = sink.rm.model.light_pos[0].copy()
    traj = walking_trajectory(robot)
    hand_over(sink, RetargetResult("cam", traj, None, robot))
    assert all(f["lookat"] is None for f in seen)  # the model's camera, not a free one
    for key in ("cam_xpos", "light_xpos"):
        moved = np.array([f[key][0] for f in seen])
        assert moved[-1, 0] - moved[0, 0] == pytest.approx(TRAVEL_M, abs=0.05), key
        assert np.ptp(moved[:, 2]) == 0.0
    np.testing.assert_array_equal(sink.rm.model.cam_pos[cam], before)
    np.testing.assert_array_equal(sink.rm.model.light_pos[0], light)
    sink.close()


def test_smooth_path_is_exact_for_a_steady_walk_and_drops_the_sway():
    from retargetkit_mujoco.camera import smooth_path

    t = np.arange(301) / 30.0
    line = np.column_stack([1.2 * t, 0.3 - 0.4 * t])
    np.testing.assert_allclose(smooth_path(t, line, t), line, atol=1e-9)  # ends included
    sway = line + np.column_stack([np.zeros_like(t), 0.05 * np.sin(2 * np.pi * 1.0 * t)])
    inner = (t > 1.5) & (t < t[-1] - 1.5)
    assert np.abs(smooth_path(t, sway, t) - line)[inner].max() < 0.002


def test_floating_base_under_physics_is_driven_and_its_joints_carry_their_weight(floater, tmp_path):
    """Physics on a floating base: the free joint follows the trajectory's root (the robot neither falls
    nor drifts), and the joints' tracking is that of the same robot on a fixed base: held arms sag
    under gravity alike (a free-falling base would feel no gravity at all)."""
    from retargetkit_mujoco.physics import track
    from retargetkit_mujoco.scene import RobotModel, root_poses

    rm = RobotModel.for_robot(floater)
    still = walking_trajectory(floater, joints=False)
    m, cmd_times, actual, roots = track(rm, still, 25.0)
    assert m["base"] == "driven" and not m.get("unstable")
    np.testing.assert_allclose(roots, root_poses(still, cmd_times), atol=1e-9)
    fixed_xml = Path(floater.model_path).read_text().replace('<freejoint name="floating_base"/>', "")
    fixed_path = tmp_path / "fixed.xml"
    fixed_path.write_text(fixed_xml)
    fixed = RobotModel(fixed_path)
    fixed.set_base_body("pelvis")
    held = JointTrajectory(still.joint_names, still.times, still.q)
    mf, *_ = track(fixed, held, 25.0)
    assert mf["base"] == "fixed"
    assert mf["tracking_rms_rad"] > 0.02  # the arms sag under their weight
    # the root's walk (2 m, sway and bob) adds a little; a falling base would give ~0
    assert m["tracking_rms_rad"] == pytest.approx(mf["tracking_rms_rad"], rel=0.15)
    # no root in the trajectory: the base is held at its reference pose, as the fixed one
    mh, *_, roots_h = track(rm, held, 25.0)
    assert mh["base"] == "held"
    np.testing.assert_allclose(roots_h, np.tile(rm.reference_root, (len(roots_h), 1)), atol=1e-9)
    assert mh["tracking_rms_rad"] == pytest.approx(mf["tracking_rms_rad"], rel=0.02)


def test_floating_base_physics_through_the_sink(floater, gl, tmp_path, seen):
    """mode: physics on a floating base: the metrics say the base was driven, the sheet shows the
    simulated joints on the trajectory's root."""
    traj = walking_trajectory(floater)
    sink = build_for(floater, {"contact_sheet": str(tmp_path / "s.png"), "mode": "physics", "frames": 4,
                               "width": 160, "height": 120})
    sink.open(floater, ["sim"])
    result = RetargetResult("sim", traj, None, floater)
    hand_over(sink, result)
    sink.close()
    m = result.metrics["mujoco"]
    assert m["base"] == "driven" and m["mode"] == "physics"
    assert 0.0 < m["tracking_rms_rad"] < 0.3 and m["tracking_rms_at_lag_rad"] < m["tracking_rms_rad"]
    assert sink.outputs() == [str(tmp_path / "sim" / "s.png")]
    root = np.array([f["xpos"][sink.rm.root_body] for f in seen])
    assert root[-1, 0] - root[0, 0] == pytest.approx(TRAVEL_M, abs=0.01)
    assert np.abs(root[:, 2] - traj.root_pos[0, 2]).max() < 0.03  # standing, not fallen


def test_live_floating_base_follows_the_commands_root(floater):
    """Commands that carry a root pose (a whole-body retargeter live) move the simulated base along
    it: at each command's time the base is at that command's pose."""
    sink = build_for(floater, {})
    sink.open(floater, ["live"])
    traj = walking_trajectory(floater, duration=1.0, fps=25.0)
    sim = None
    for i, t in enumerate(traj.times):
        sink.send("live", JointCommand(i, float(t), traj.joint_names, traj.q[i], traj.root_pos[i], traj.root_quat[i]))
        sim = sink._live["live"]
        rm = sink.rm
        # the steps up to this command's time carried the base from the previous pose to this one
        np.testing.assert_allclose(sim.data.qpos[rm.root_qpos:rm.root_qpos + 3], traj.root_pos[i], atol=0.01)
    assert traj.root_pos[-1, 0] - traj.root_pos[0, 0] > 0.2
    sink.close()


def test_live_floating_base_is_held(floater):
    """Commands without a root pose hold a floating base at its reference pose."""
    sink = build_for(floater, {})
    sink.open(floater, ["live"])
    traj = walking_trajectory(floater, duration=1.0, fps=25.0)
    for i, (t, q) in enumerate(zip(traj.times, traj.q)):
        sink.send("live", JointCommand(i, float(t), traj.joint_names, q))
    sim = sink._live["live"]
    rm = sink.rm
    assert sim.data.time == pytest.approx(1.0, abs=0.003)
    np.testing.assert_allclose(sim.data.qpos[rm.root_qpos:rm.root_qpos + 7], rm.reference_root, atol=1e-6)
    assert np.abs(sink.live_state("live") - traj.q[-1]).max() < 0.3
    sink.close()


def test_the_g1_walk_is_followed_with_the_human_beside(gl, tmp_path, seen):
    """The whole G1 on the first seconds of a shared Bandai walk (mink): the rendered root is the
    trajectory's, the camera follows it, the human walks its own path beside the robot, physics drives
    the base."""
    pytest.importorskip("mink")
    from conftest import load_robot, shared_clip

    from retargetkit import registry as reg
    from retargetkit_mujoco.scene import HUMAN_RGBA, build_overlay

    motion = shared_clip("bandai2/dataset-2_walk_active_001.bvh", 2.5)  # skips when ../shared is absent
    g1 = load_robot("g1")
    rt = reg.build("retargeter", "mink", {}, BuildContext(robot=g1, human=motion.skeleton, fps=motion.fps,
                                                          key="retargeters[0]"))
    traj = rt.retarget(motion)
    targets = rt.targets(motion)
    assert traj.has_root and targets.whole_body is not None
    sink = build_for(g1, {"contact_sheet": str(tmp_path / "sheet.png"), "frames": 4, "width": 320, "height": 240})
    sink.open(g1, ["mink"])
    result = RetargetResult("mink", traj, motion, g1, {}, targets)
    hand_over(sink, result)
    sink.close()
    rm = sink.rm
    assert not rm.floor_added  # g1.xml has its own floor
    from retargetkit_mujoco.render import evenly_spaced
    from retargetkit_mujoco.scene import root_poses

    times = evenly_spaced(0.0, traj.times[-1], 4)
    root = np.array([f["xpos"][rm.root_body] for f in seen])
    np.testing.assert_allclose(root, root_poses(traj, times)[:, :3], atol=1e-9)
    travel = root[-1, :2] - root[0, :2]
    assert np.linalg.norm(travel) > 1.0  # the robot walks off the origin
    lookat = np.array([f["lookat"] for f in seen])
    assert np.linalg.norm(lookat[-1, :2] - lookat[0, :2] - travel) < 0.25
    # the human walks its own path at the robot's scale, 0.8 robot heights to the robot's right
    overlay = build_overlay(result, heading=rm.heading(root_poses(traj, traj.times[:1])[0]))
    pelvis = motion.skeleton.role_index("pelvis")
    assert motion.skeleton.parents[pelvis] not in overlay.skeleton_joints  # the rig's reference root is not drawn
    human_pelvis = overlay.skeleton[:, list(overlay.skeleton_joints).index(pelvis)]
    apart = human_pelvis[:, :2] - traj.root_pos[:, :2]
    assert np.abs(np.linalg.norm(apart, axis=1) - 0.8 * g1.height).max() < 0.25
    assert np.linalg.norm(human_pelvis[-1, :2] - human_pelvis[0, :2] - (traj.root_pos[-1, :2] - traj.root_pos[0, :2])) < 0.25
    import imageio.v2 as imageio

    sheet = imageio.imread(tmp_path / "mink" / "sheet.png").astype(int)
    r, g, b = sheet[..., 0], sheet[..., 1], sheet[..., 2]
    assert HUMAN_RGBA[2] > HUMAN_RGBA[1] > HUMAN_RGBA[0]
    cyan = (b - r > 70) & (g - r > 45)  # the human's light blue, shaded by the G1 scene's lights
    assert cyan.sum() > 200, "no human skeleton pixels in the contact sheet"
    m = result.metrics["mujoco"]
    assert m["base"] == "driven" and m["tracking_rms_rad"] < 0.5
