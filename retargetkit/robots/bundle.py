"""Robot bundles: a robot model plus the paper's intermediate BVH skeleton.

A bundle is a folder with a ``robot.yaml``::

    name: torobo
    model: torobo.xml                 # MJCF, relative to robot.yaml
    height: 1.32                      # m, base to the top of the head
    base_body: base_link
    velocity_limits: {default: 3.0, torso/joint_1: 1.5}   # rad/s
    home: {left_arm/joint_2: -0.2}    # rad, joints not named are 0
    frames:                           # named robot frames: body + offset (m)
      head: {body: head/link_3, pos: [0.1, 0, 0]}
    end_effectors: {head: head, left_hand: left_hand, right_hand: right_hand}
    intermediate_skeleton:
      units: cm
      axes_from_robot: [[0, 1, 0], [0, 0, 1], [1, 0, 0]]  # BVH = M @ robot
      tpose: {left_arm/joint_2: -1.5708}                  # q at the T-pose
      joints:
        - {name: Root, offset: [0, 0, 0]}
        - {name: WaistYaw, parent: Root, offset: [0, 42.5, 0],
           robot_joint: torso/joint_1, axis: [0, 1, 0], sign: 1}
        - {name: HeadEnd, parent: HeadPitch, offset: [0, 0, 10], end_effector: head}
      roles: {pelvis: Root, chest: Chest}

Each actuated skeleton joint drives one robot joint:
``q = tpose[robot_joint] + sign * theta`` where ``theta`` is the joint's
rotation about ``axis`` (in the skeleton's rest frame). Joints without a
``robot_joint`` are fixed.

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
