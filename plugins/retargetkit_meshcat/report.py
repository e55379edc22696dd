"""Moved to the core: :mod:`retargetkit.evaluation.report` (``retargetkit report`` is a core command).

This module is kept so that code written against ``retargetkit_meshcat.report`` keeps working; it
is the core's package under its old name and warns with a ``DeprecationWarning``.
"""

import warnings

from retargetkit.evaluation.report import *  # noqa: F401,F403
from retargetkit.evaluation.report import __all__  # noqa: F401

warnings.warn("retargetkit_meshcat.report moved to retargetkit.evaluation.report", DeprecationWarning, stacklevel=2)
