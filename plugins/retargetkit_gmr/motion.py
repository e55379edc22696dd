"""GMR's robot-motion pickle: the dict GMR's dataset scripts write and TWIST's ``MotionLib`` reads.

Keys (T frames, n joints, B bodies; docs/gmr-export.md):

* ``fps``: float, the clip's frame rate;
* ``root_pos``: ``(T, 3)`` the base body's world position (m);
* ``root_rot``: ``(T, 4)`` its world orientation, unit quaternion **x, y, z, w**;
* ``dof_pos``: ``(T, n)`` the joints (rad) in the robot bundle's (its MJCF's) order;
* ``local_body_pos``: ``(T, B, 3)`` each body frame's origin in the root's frame, relative to the
  root: ``R(root_rot)^T (p_world - root_pos)``, which is GMR's forward kinematics with the root at
  the origin and unrotated; so ``p_world = root_pos + R(root_rot) local_body_pos``;
* ``link_body_list``: the B body names (MuJoCo's depth-first order, the root body first).

The arrays are written so that numpy 1.x and 2.x both read them (no ``numpy._core`` reference).
"""

from __future__ import annotations

import io
import os
import pickle
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from retargetkit.formats.exports import body_names, body_states, root_pose
from retargetkit.kinematics import rotations as rot
from retargetkit.trajectory import JointTrajectory

if TYPE_CHECKING:
    from retargetkit.robots.bundle import RobotBundle

SUFFIX = ".pkl"
#: pickle protocol 4: Python 3.4+ reads it (the trainers run on 3.8)
PROTOCOL = 4


def gmr_motion(robot: "RobotBundle", traj: JointTrajectory) -> dict[str, Any]:
    """The GMR motion dict of ``traj`` (joints in ``robot``'s order: :func:`~retargetkit.formats.exports.clip_trajectory`).

    A fixed-base robot's root is its base body at the model's reference pose, the same every frame.
    """
    root_pos, root_quat = root_pose(robot, traj)
    world, _ = body_states(robot, traj)
    inverse = rot.conjugate(root_quat)[:, None, :]
    local = rot.rotate(np.broadcast_to(inverse, world.shape[:2] + (4,)), world - root_pos[:, None, :])
    return {
        "fps": float(traj.fps),  # (T - 1) / duration: exact to ~1e-5 from joints.csv's 6-decimal times
        "root_pos": np.ascontiguousarray(root_pos, dtype=np.float64),
        "root_rot": np.ascontiguousarray(root_quat[:, [1, 2, 3, 0]], dtype=np.float64),
        "dof_pos": np.ascontiguousarray(traj.q, dtype=np.float64),
        "local_body_pos": np.ascontiguousarray(local, dtype=np.float64),
        "link_body_list": [str(n) for n in body_names(robot)],
    }


class _PortablePickler(pickle.Pickler):
    """Pickles numpy arrays as ``numpy.ndarray(shape, dtype, bytearray)``: a writable array on any
    numpy (numpy 2's own pickles name ``numpy._core``, which numpy 1.x cannot import)."""

    def reducer_override(self, obj: Any) -> Any:
        if type(obj) is np.ndarray:
            a = np.ascontiguousarray(obj)
            return np.ndarray, (a.shape, a.dtype.str, bytearray(a.tobytes()))
        return NotImplemented


def motion_bytes(motion: dict[str, Any]) -> bytes:
    """``motion`` pickled (protocol 4, portable arrays)."""
    buf = io.BytesIO()
    _PortablePickler(buf, protocol=PROTOCOL).dump(motion)
    return buf.getvalue()


def write_motion(path: Path, motion: dict[str, Any]) -> Path:
    """``motion`` as a pickle at ``path``, written to ``<name>.part`` first and moved into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    try:
        with open(tmp, "wb") as f:
            f.write(motion_bytes(motion))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
