"""Domain exceptions of the calibrator. The CLI maps each to exit code 2 and one line."""

from __future__ import annotations

__all__ = ["CalibrationError", "InputError", "DegenerateGeometryError", "PlaneDetectionError"]


class CalibrationError(Exception):
    """The data cannot support a calibration; nothing is written."""


class InputError(CalibrationError, ValueError):
    """A file or argument is not what was expected (names the file and what was expected)."""


class DegenerateGeometryError(CalibrationError, ValueError):
    """A geometric problem is ill-posed: collinear points, near-parallel planes."""


class PlaneDetectionError(CalibrationError):
    """Too few target faces were found in the cloud.

    ``cause`` is the message's first line, ``hint`` (possibly empty) what may help when that cause is the
    whole story; a caller that knows a likelier cause (a unit or depth scale in doubt) replaces the hint.
    """

    def __init__(self, message: str, *, found: int, needed: int, hint: str = ""):
        super().__init__(f"{message} (found {found} faces, needed {needed})" + (f"\n{hint}" if hint else ""))
        self.cause = message
        self.hint = hint
        self.found = found
        self.needed = needed
