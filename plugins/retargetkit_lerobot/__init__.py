"""LeRobot v3 datasets (lerobot >= 0.4): the batch export ``lerobot`` and the sink ``lerobot``.

``retargetkit batch ... --export lerobot`` writes ``OUT/export/lerobot/<retargeter>/``, one
episode per ok clip; ``sinks: [{type: lerobot, dir: out/lerobot}]`` writes a one-episode
dataset per retargeter of a ``retargetkit run``. ``observation.state`` is the root pose of a
floating base and the joints, ``action`` the next frame's joints (docs/lerobot-export.md).
The files are written with pyarrow (the ``lerobot`` extra), imported only when one is written;
lerobot itself is not needed to write them.
"""

from __future__ import annotations

from retargetkit.hookspecs import hookimpl

EXTRA = ("lerobot", ("pyarrow",))


@hookimpl
def retargetkit_register_exports(register):
    from .export import export_lerobot

    register("lerobot", export_lerobot, description="LeRobot v3 dataset per retargeter (one episode per clip)",
             extra=EXTRA)


@hookimpl
def retargetkit_register_sinks(register):
    from .sink import LeRobotSinkConfig, build_lerobot_sink

    register("lerobot", build_lerobot_sink, description="one-episode LeRobot v3 dataset per retargeter",
             config=LeRobotSinkConfig, extra=EXTRA)
