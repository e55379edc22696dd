"""MuJoCo sink: offscreen video and contact sheet of each result, physics tracking metrics, live simulation.

Pipeline use::

    sinks:
      - type: mujoco
        render: out/render.mp4      # -> out/<retargeter>/render.mp4 (+ contact_sheet.png)
        mode: both                  # kinematic video + physics tracking metrics
        command_rate: 25            # Hz, commands held between samples

Rendering is headless (``MUJOCO_GL=egl`` unless set; OSMesa is tried when
EGL fails). The mujoco module is imported only when the sink is built.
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
    register("mujoco", build_mujoco_sink,
             description="MuJoCo: offscreen MP4 + contact sheet, physics tracking metrics, live simulation")


__all__ = ["build_mujoco_sink", "parse_config", "MujocoSinkConfig"]
