"""Built-in human skeleton profiles: Sony mocopi and Bandai Namco motion dataset."""

from __future__ import annotations

from pathlib import Path

from retargetkit.hookspecs import hookimpl

PROFILE_DIR = Path(__file__).parent / "profiles"


@hookimpl
def retargetkit_register_human_profiles(register):
    register("mocopi", PROFILE_DIR / "mocopi.yaml", description="Sony mocopi, 27 joints")
    register("bandai", PROFILE_DIR / "bandai.yaml", description="Bandai Namco Research motion dataset, 22 joints")
