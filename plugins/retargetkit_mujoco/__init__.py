"""MuJoCo sink: offscreen video and contact sheet of each result, physics tracking metrics, live simulation.

Pipeline use::

    sinks:
      - type: mujoco
        render: out/render.mp4      # -> out/<retargeter>/render.mp4 (+ contact_sheet.png)
        mode: both                  # kinematic video + physics tracking metrics
        command_rate: 25            # Hz, commands held between samples

Per result it declares ``metrics()["mujoco"]`` (merged by the runner into
``result.metrics`` and so into ``metrics.json``): ``self_collision_frames``
(frames of the trajectory where two robot bodies touch; floor and world
excluded) and ``self_collision_pairs``; with physics (``mode: physics`` or
``both``) ``tracking_rms_rad``, ``tracking_max_rad``, ``per_joint_rms_rad``
(actual joint positions at each command time minus that command; the
servos follow commands held at ``command_rate``), ``tracking_lag_s`` and
``tracking_rms_at_lag_rad`` (the best-fit servo delay and the error left at
it), ``command_rate_hz``, ``sim_timestep``, ``realtime_factor`` and ``base``
(``fixed``, or for a floating base ``driven``: its free joint is carried along
the trajectory's root, so that the figures are the joint servos', see
``physics``); with a video ``render_s_per_frame``.

A floating base's root pose is applied per frame; the floor is drawn, the
camera follows the root and the human walks its own path beside the robot
(docs/mujoco-sink.md says what is drawn where).

Rendering is headless (``MUJOCO_GL=egl`` unless set; OSMesa when only its
library is installed). The mujoco module is imported only when the sink is
built. ``send()`` keeps one live simulation per retargeter.
"""

from __future__ import annotations

import os

from .glselect import default_backend

# mujoco chooses its GL backend when first imported (and PyOpenGL binds one platform per
# process): headless EGL unless the user chose one, OSMesa when only its library is installed.
os.environ.setdefault("MUJOCO_GL", default_backend())

from retargetkit.hookspecs import hookimpl  # noqa: E402

from .config import MujocoSinkConfig, build_mujoco_sink, parse_config  # noqa: E402


@hookimpl
def retargetkit_register_sinks(register):
    register("mujoco", build_mujoco_sink, config=MujocoSinkConfig,
             description="MuJoCo: offscreen MP4 + contact sheet, physics tracking metrics, live simulation")


__all__ = ["build_mujoco_sink", "parse_config", "MujocoSinkConfig"]
