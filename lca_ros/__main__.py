"""``python -m lca_ros`` is ``lca-ros``."""

import sys

from .cli import main

sys.exit(main())
