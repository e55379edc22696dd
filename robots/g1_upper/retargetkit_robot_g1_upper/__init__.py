"""g1_upper robot bundle for retargetkit (drafted by ``retargetkit robot init`` from g1_mocap_29dof.xml)."""

from __future__ import annotations

from pathlib import Path

from retargetkit.hookspecs import hookimpl

BUNDLE_DIR = Path(__file__).parent


@hookimpl
def retargetkit_register_robots(register):
    register("g1_upper", BUNDLE_DIR / "robot.yaml", description='g1_upper')
