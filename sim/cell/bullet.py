"""pybullet, imported once without the build-time banner it prints from C at import."""

from __future__ import annotations

import os
import sys


def _quiet_import():
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no real stdout/stderr (embedded interpreters)
        import pybullet

        return pybullet
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    try:
        import pybullet

        try:  # flush C's stdio buffers while they still point at /dev/null
            import ctypes

            ctypes.CDLL(None).fflush(None)
        except (OSError, AttributeError):
            pass
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)
    return pybullet


p = _quiet_import()

__all__ = ["p"]
