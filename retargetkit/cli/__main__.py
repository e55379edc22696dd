"""``python -m retargetkit.cli``."""

import sys

from retargetkit.cli.main import main

sys.exit(main())
