"""The ROS 2 messages of the bag: their definitions as rosbag2 stores them, and the messages as mappings.

A rosbag2 MCAP file keeps each topic's type as a ``ros2msg`` schema: the type's ``.msg`` text, then
each type it uses, once, after a line of 80 ``=`` and ``MSG: <package>/<Type>`` (the ROS 2 names
``std_msgs/Header``, ``builtin_interfaces/Time``). The texts below are written from the ROS 2
interface definitions (comments left out); ``mcap_ros2`` encodes the mappings to CDR with them.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

JOINT_STATE = "sensor_msgs/msg/JointState"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"

_SEPARATOR = "=" * 80

_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_VECTOR3 = "float64 x\nfloat64 y\nfloat64 z\n"
_QUATERNION = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
_TRANSFORM = "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"
_TRANSFORM_STAMPED = "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"


def _msgdef(main: str, *dependencies: tuple[str, str]) -> str:
    """A ``ros2msg`` schema: the main type's text, then each dependency as ``MSG: name``."""
    parts = [main]
    for name, text in dependencies:
        parts.append(f"{_SEPARATOR}\nMSG: {name}\n{text}")
    return "".join(parts)


#: type name -> its schema text
MSGDEFS: dict[str, str] = {
    JOINT_STATE: _msgdef(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
        ("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME)),
    TF_MESSAGE: _msgdef(
        "geometry_msgs/TransformStamped[] transforms\n",
        ("geometry_msgs/TransformStamped", _TRANSFORM_STAMPED), ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME), ("geometry_msgs/Transform", _TRANSFORM),
        ("geometry_msgs/Vector3", _VECTOR3), ("geometry_msgs/Quaternion", _QUATERNION)),
}


def stamp_ns(seconds: float) -> int:
    """A time in seconds as integer nanoseconds (rounded to the nearest)."""
    return int(round(float(seconds) * 1e9))


def header(ns: int, frame_id: str = "") -> dict[str, Any]:
    """A ``std_msgs/Header`` at ``ns`` nanoseconds."""
    sec, nanosec = divmod(ns, 1_000_000_000)
    return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame_id}


def joint_state(ns: int, names: Sequence[str], positions: np.ndarray,
                velocities: np.ndarray | None = None) -> dict[str, Any]:
    """A ``sensor_msgs/JointState``: names, positions (rad, m), velocities if given, no efforts."""
    return {"header": header(ns), "name": list(names), "position": [float(v) for v in positions],
            "velocity": [] if velocities is None else [float(v) for v in velocities], "effort": []}


def tf_message(ns: int, parent: str, child: str, position: np.ndarray, quat_wxyz: np.ndarray) -> dict[str, Any]:
    """A ``tf2_msgs/TFMessage`` with one transform ``parent -> child``: ``position`` (m) and the
    rotation given w-first (retargetkit's order), written x, y, z, w as ROS has it."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    px, py, pz = (float(v) for v in position)
    return {"transforms": [{"header": header(ns, parent), "child_frame_id": child,
                            "transform": {"translation": {"x": px, "y": py, "z": pz},
                                          "rotation": {"x": x, "y": y, "z": z, "w": w}}}]}
