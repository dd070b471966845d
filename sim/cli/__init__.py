"""The ``cubecal`` command (``sim.cli:main``): the calibrator's commands and the twin's, the studies, the sweep and the bench.

Import-light: the twin's dependencies are imported inside the commands that need them.
"""

from .commands import main

__all__ = ["main"]
