"""``udp`` sink: joint commands for a real robot controller, as JSON datagrams.

Each command is one datagram::

    {"seq": 812, "t": 32.48, "stamp": 1765620000.123, "retargeter": "gan",
     "joints": {"torso/joint_1": 0.012, ...}}

``seq`` counts commands, ``t`` is seconds since the run started (monotonic),
``stamp`` is wall-clock Unix time. Only one retargeter drives the robot (the
``retargeter`` key, default the first in the pipeline). Commands reach this
sink only after the safety filter. See docs/teleoperation.md for a ROS 2
bridge that subscribes to it.
"""

from __future__ import annotations

import json
import socket
import time
from dataclasses import dataclass

from retargetkit.config import PluginConfig
from retargetkit.context import BuildContext
from retargetkit.errors import ConfigError
from retargetkit.hookspecs import hookimpl
from retargetkit.robots.bundle import RobotBundle
from retargetkit.sink import RobotSink
from retargetkit.trajectory import JointCommand


def parse_address(text: str, path: str | None, key: str) -> tuple[str, int]:
    host, sep, port = str(text).rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"expected HOST:PORT, got {text!r}", path, key)
    return host, int(port)


class UDPCommandSink(RobotSink):
    """Sends safe joint commands of one retargeter to ``host:port`` over UDP."""

    def __init__(self, host: str, port: int, retargeter: str | None = None):
        self.address = (host, port)
        self.retargeter = retargeter
        self.sent = 0
        self._sock: socket.socket | None = None

    def open(self, robot: RobotBundle, retargeters: list[str]) -> None:
        if self.retargeter is None:
            self.retargeter = retargeters[0] if retargeters else None
        elif self.retargeter not in retargeters:
            raise ConfigError(f"udp sink: retargeter {self.retargeter!r} is not in the pipeline ({', '.join(retargeters)})")
        family = socket.AF_INET6 if ":" in self.address[0] else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)

    def send(self, name: str, command: JointCommand) -> None:
        if name != self.retargeter or self._sock is None:
            return
        msg = {"seq": command.seq, "t": round(command.time, 6), "stamp": time.time(), "retargeter": name,
               "joints": {n: round(float(v), 6) for n, v in zip(command.joint_names, command.q)}}
        self._sock.sendto(json.dumps(msg, separators=(",", ":")).encode(), self.address)
        self.sent += 1

    def close(self, error: BaseException | None = None) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def outputs(self) -> list[str]:
        return [f"udp://{self.address[0]}:{self.address[1]} ({self.sent} commands)"] if self.sent else []


@dataclass
class UDPSinkConfig(PluginConfig):
    """``sinks: [{type: udp, to: 127.0.0.1:9870, retargeter: null}]``."""

    to: str                        # HOST:PORT of the robot controller
    retargeter: str | None = None  # send only this retargeter's commands (default: all)


def build_udp_sink(cfg: UDPSinkConfig, context: BuildContext) -> UDPCommandSink:
    path = str(context.config_path) if context.config_path else None
    host, port = parse_address(cfg.to, path, f"{context.key}.to")
    return UDPCommandSink(host, port, cfg.retargeter)


@hookimpl
def retargetkit_register_sinks(register):
    register("udp", build_udp_sink, description="JSON joint commands over UDP for a robot controller",
             config=UDPSinkConfig)
