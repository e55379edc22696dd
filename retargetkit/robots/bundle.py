"""Robot bundles: a robot model plus the paper's intermediate BVH skeleton.

A bundle is a folder with a ``robot.yaml`` (the file's format: :mod:`retargetkit.robots.schema`)
next to its MJCF model.

The bundle's parts, one job each: the types (:mod:`retargetkit.robots.types`), the ``robot.yaml``
schema (:mod:`retargetkit.robots.schema`), loading it against the model
(:mod:`retargetkit.robots.loader`) and finding a bundle by name or path
(:mod:`retargetkit.robots.discovery`); this module is their one import path.
"""

from retargetkit.robots.discovery import find_bundle_yaml, get_robot, is_bundle_path
from retargetkit.robots.loader import load_robot_bundle
from retargetkit.robots.schema import FRAME_NAMES, RobotYaml
from retargetkit.robots.types import IntermediateSkeleton, RobotBundle, RobotFrame

__all__ = ["FRAME_NAMES", "IntermediateSkeleton", "RobotBundle", "RobotFrame", "RobotYaml", "find_bundle_yaml",
           "get_robot", "is_bundle_path", "load_robot_bundle"]
