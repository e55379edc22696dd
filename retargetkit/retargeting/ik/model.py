"""The bundle's MJCF model, in memory, with a site at every named robot frame.

The bundle file is not touched: the model is loaded with ``mujoco.MjSpec``,
one site per bundle frame is added (``rk_<frame>``, at the frame's body
offset) and the copy is compiled. Every bundle joint is made limited with
the bundle's range, so that mink's ConfigurationLimit enforces exactly
the ranges the bundle promises.
"""

from __future__ import annotations

import mujoco
import numpy as np

from retargetkit.robots.bundle import RobotBundle

SITE_PREFIX = "rk_"


def site_name(frame: str) -> str:
    return SITE_PREFIX + frame


def model_with_frame_sites(bundle: RobotBundle) -> mujoco.MjModel:
    """Compiled copy of ``bundle.model_path`` with a site per bundle frame."""
    spec = mujoco.MjSpec.from_file(str(bundle.model_path))
    existing = {s.name for s in spec.sites}
    for name, frame in bundle.frames.items():
        body = spec.body(frame.body)
        if body is None:
            raise ValueError(f"robot {bundle.name!r}: frame {name!r} names unknown body {frame.body!r}")
        sname = site_name(name)
        if sname in existing:
            raise ValueError(f"robot {bundle.name!r}: the model already has a site {sname!r}")
        body.add_site(name=sname, pos=list(frame.pos), size=[0.01, 0.01, 0.01])
    model = spec.compile()
    for i, jname in enumerate(bundle.joint_names):
        j = model.joint(jname).id
        model.jnt_limited[j] = 1
        model.jnt_range[j] = bundle.joint_ranges[i]
    return model


def joint_addresses(model: mujoco.MjModel, bundle: RobotBundle) -> tuple[np.ndarray, np.ndarray]:
    """qpos and dof addresses of the bundle's joints, in bundle order."""
    ids = [model.joint(n).id for n in bundle.joint_names]
    return np.array([model.jnt_qposadr[j] for j in ids], dtype=int), np.array([model.jnt_dofadr[j] for j in ids], dtype=int)


def shoulder_base_body(model: mujoco.MjModel, bundle: RobotBundle, shoulder_frame: str) -> str:
    """The body whose axes an arm's relative targets are taken in: the parent of the shoulder
    frame's body (the chest for a shoulder frame on the first arm link)."""
    body = model.body(bundle.frames[shoulder_frame].body)
    return model.body(int(body.parentid[0])).name

