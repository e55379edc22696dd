"""VMC protocol (Virtual Motion Capture, OSC over UDP): a live motion source and a BVH replay sender.

Registers the source ``vmc`` (``{type: vmc, bind: 127.0.0.1, port: 39539, allow: [127.0.0.1],
timeout: 5}``), the human profile ``vmc`` (the Unity humanoid bones, right-handed) and the
command ``retargetkit vmc-replay``. python-osc (the ``vmc`` extra) is imported only when a
source or the sender is built.

The VMC stream is unauthenticated and unencrypted: the source listens on loopback by default
and accepts only allow-listed sender addresses; the sender sends only to the address given.
"""

from __future__ import annotations

from pathlib import Path

from retargetkit.hookspecs import hookimpl

PROFILE_DIR = Path(__file__).parent / "profiles"


@hookimpl
def retargetkit_register_sources(register):
    from .source import VMCSourceConfig, build_vmc_source

    register("vmc", build_vmc_source, config=VMCSourceConfig,
             description="VMC protocol (OSC over UDP, Unity humanoid bones; allow-listed senders)",
             extra=("vmc", ("pythonosc",)))


@hookimpl
def retargetkit_register_human_profiles(register):
    register("vmc", PROFILE_DIR / "vmc.yaml", description="VMC protocol: Unity humanoid bones, 22 joints")


@hookimpl
def retargetkit_register_commands(subparsers):
    from .sender import add_commands

    add_commands(subparsers)
