"""Sony mocopi: a live UDP motion source and a BVH -> mocopi replay sender.

Registers the source ``mocopi`` (``{type: mocopi, bind: 127.0.0.1, port: 12351,
allow: [127.0.0.1], timeout: 5}``) and the command ``retargetkit mocopi-replay``.

The mocopi UDP stream is unauthenticated and unencrypted: the source listens
on loopback by default and accepts only allow-listed sender addresses; the
sender sends only to the address it is given.
"""

from __future__ import annotations

from retargetkit.hookspecs import hookimpl

from .protocol import ProtocolError


@hookimpl
def retargetkit_register_sources(register):
    from .source import MocopiSourceConfig, build_mocopi_source

    register("mocopi", build_mocopi_source, config=MocopiSourceConfig,
             description="Sony mocopi live UDP stream (allow-listed senders)")


@hookimpl
def retargetkit_register_commands(subparsers):
    from .sender import add_commands

    add_commands(subparsers)


__all__ = ["ProtocolError"]
