"""Contract checks for robot bundles and plugins, for third parties under pytest.

Each ``check_*`` runs the contract on the shipped demo clip (:func:`demo_motion`) and
returns a :class:`ContractReport`; with ``strict=True`` (the default) it raises
:class:`ContractError`, an ``AssertionError`` listing every failed check, so a test is::

    from retargetkit.testing import check_robot_bundle, check_retargeter

    def test_my_robot():
        check_robot_bundle("path/to/my_bundle")          # or an installed name

    def test_my_retargeter():
        check_retargeter("mine", "torobo")

``retargetkit robot check`` runs :func:`check_robot_bundle` and prints the report.
The checks read axes and positions from the bundle's own model, never assume a robot.
"""

from retargetkit.testing.bundle import check_robot_bundle, ik_retargeters
from retargetkit.testing.live import check_live_source
from retargetkit.testing.contract import (AXIS_TOLERANCE, DEMO_CLIP, FK_TOLERANCE_M, Check, ContractError, ContractReport,
                                        demo_motion)
from retargetkit.testing.retargeter import check_retargeter
from retargetkit.testing.sink import check_sink

__all__ = ["AXIS_TOLERANCE", "DEMO_CLIP", "FK_TOLERANCE_M", "Check", "ContractError", "ContractReport",
           "check_live_source", "check_retargeter", "check_robot_bundle", "check_sink", "demo_motion",
           "ik_retargeters"]
