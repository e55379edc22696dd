"""BVH: the reader (any channel layout, one-line errors naming file and line) and the writer."""

from retargetkit.formats.bvh.channels import (DEFAULT_JOINT_CHANNELS, DEFAULT_ROOT_CHANNELS, POSITION_CHANNELS,
                                              ROTATION_CHANNELS)
from retargetkit.formats.bvh.reader import parse_bvh, read_bvh
from retargetkit.formats.bvh.writer import format_bvh, write_bvh

__all__ = ["DEFAULT_JOINT_CHANNELS", "DEFAULT_ROOT_CHANNELS", "POSITION_CHANNELS", "ROTATION_CHANNELS", "format_bvh",
           "parse_bvh", "read_bvh", "write_bvh"]
