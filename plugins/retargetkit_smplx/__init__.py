"""The ``smplx`` source: AMASS clips (SMPL-H and SMPL-X parameters) through the user's own body model
(the smplx package; ``pip install 'retargetkit[smplx]'``), and the ``smplh`` / ``smplx`` human profiles.
See docs/smplx-source.md."""

from __future__ import annotations

from retargetkit.hookspecs import hookimpl
from retargetkit.humans.layouts import SMPLH_52, SMPLX_55


@hookimpl
def retargetkit_register_sources(register):
    from .source import SMPLXSourceConfig, build_smplx_source

    register("smplx", build_smplx_source, config=SMPLXSourceConfig, extra=("smplx", ("smplx",)),
             description="AMASS .npz (SMPL-H / SMPL-X poses, trans, betas) through your own body model")


@hookimpl
def retargetkit_register_human_profiles(register):
    for layout in (SMPLH_52, SMPLX_55):
        register(layout.name, layout.profile(), description=layout.description)
