"""retargetkit: human motion capture to humanoid-robot motion, offline and live."""

from .errors import BVHError, ConfigError, RetargetkitError
from .motion import Motion
from .skeleton import Skeleton

__version__ = "0.1.0"
__all__ = ["BVHError", "ConfigError", "Motion", "RetargetkitError", "Skeleton", "__version__"]
