"""Profiles for rigs nobody wrote one for: roles from joint names and the tree, units and axes from the pose.

Each job has its module; this one is their one import path:

- :mod:`retargetkit.humans.rig_roles`: :func:`match_rig`, roles from the joint names and the tree;
- :mod:`retargetkit.humans.rig_pose`: :func:`detect_axes_and_units`, up, forward and units from the pose;
- :mod:`retargetkit.humans.profile_draft`: :func:`draft_profile_yaml`, the YAML of ``profile init``.
"""

from __future__ import annotations

from retargetkit.humans.profile_draft import draft_profile_yaml
from retargetkit.humans.rig_pose import (
    TYPICAL_HEIGHT_M, UNIT_CANDIDATES, AxesAndUnits, detect_axes_and_units, rest_positions, sample_positions,
    units_for_height,
)
from retargetkit.humans.rig_roles import ARM, LEG, REQUIRED, RigMatch, match_rig, split_name


__all__ = ["ARM", "LEG", "REQUIRED", "TYPICAL_HEIGHT_M", "UNIT_CANDIDATES", "AxesAndUnits", "RigMatch",
           "detect_axes_and_units", "draft_profile_yaml", "match_rig", "rest_positions", "sample_positions", "split_name",
           "units_for_height"]
