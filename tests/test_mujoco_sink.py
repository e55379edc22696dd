"""The ``mujoco`` sink on the Torobo bundle: real MuJoCo, offscreen (EGL) rendering, physics."""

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
