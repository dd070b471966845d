"""``python -m sim.cli``: the ``cubecal`` command."""

import sys

from .commands import main

sys.exit(main())
