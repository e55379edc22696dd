"""The ``positions`` source: world joint positions (``.npy``, ``.npz``, ``.pt``) of a known layout
(SMPL-24, SMPL-H, SMPL-X, holosoma's OMOMO SMPL-H, Human3.6M-17, COCO-17) or of named joints.
See docs/positions-source.md."""

from __future__ import annotations

from retargetkit.hookspecs import hookimpl

from .layouts import LAYOUTS, OWN_PROFILES


@hookimpl
def retargetkit_register_sources(register):
    from .source import PositionsSourceConfig, build_positions_source

    register("positions", build_positions_source, config=PositionsSourceConfig,
             description="world joint positions (.npy/.npz/.pt; layout " + "|".join(LAYOUTS) + " or joints:)")


@hookimpl
def retargetkit_register_human_profiles(register):
    for name in OWN_PROFILES:
        register(name, LAYOUTS[name].profile(), description=LAYOUTS[name].description)
