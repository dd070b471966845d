"""The calibrator on a real cell's files, as ``cubecal calibrate`` runs it: reading, unit checks, the method, the report.

:func:`calibrate_files` for a fixed camera (``base_from_camera``), :func:`calibrate_mounted_files` for a camera on the
arm (``mount_from_camera``, one or several captures at known joints).
"""

from ._files import FileCalibration, calibrate_files, locate_in_cloud
from ._mounted_files import MountedFileCalibration, calibrate_mounted_files

__all__ = [
    "FileCalibration", "calibrate_files", "locate_in_cloud", "MountedFileCalibration", "calibrate_mounted_files",
]
