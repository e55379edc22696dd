"""retargetkit: human motion capture to humanoid-robot motion, offline and live.

The top-level modules are the API a plugin is written against (``errors``, ``hookspecs``, ``config``,
``context``, ``source``, ``retargeter``, ``sink``, ``trajectory``, ``registry``, ``plugins``,
``testing``); each folder is one concern of the core (docs/architecture.md).
"""

from retargetkit import _moved
from retargetkit.errors import BVHError, ConfigError, RetargetkitError
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import Skeleton

_moved.install()

__version__ = "0.1.0"
__all__ = ["BVHError", "ConfigError", "Motion", "RetargetkitError", "Skeleton", "__version__"]
