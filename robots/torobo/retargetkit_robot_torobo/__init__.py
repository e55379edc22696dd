"""Torobo upper-body humanoid bundle for retargetkit."""

from __future__ import annotations

from pathlib import Path

from retargetkit.hookspecs import hookimpl

BUNDLE_DIR = Path(__file__).parent


@hookimpl
def retargetkit_register_robots(register):
    register("torobo", BUNDLE_DIR / "robot.yaml", description="Torobo upper body, 20 joints (Tokyo Robotics)")
