"""A deprecated alias of :mod:`retargetkit.evaluation.report`'s names (and of ``cmd_report`` and
``add_parser``, the ``retargetkit report`` command's, from :mod:`retargetkit.cli.report`).

Importing it warns with a ``DeprecationWarning``; new code imports those modules.
"""

import warnings

from retargetkit.cli.report import add_parser, cmd_report  # noqa: F401
from retargetkit.evaluation.report import *  # noqa: F401,F403
from retargetkit.evaluation.report import __all__ as _report_all

__all__ = [*_report_all, "add_parser", "cmd_report"]

warnings.warn("retargetkit_meshcat.report moved to retargetkit.evaluation.report", DeprecationWarning, stacklevel=2)
