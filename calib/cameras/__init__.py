"""The cameras' datasheets: intrinsics, range, point noise and per-capture errors of each camera (``CAMERA_MODELS``).

One table, so that the calibrator's presets (``--camera-model``) and the twin's cameras and sensor models read the same
facts. :class:`CapturePrior` is what a datasheet says about a capture's own errors.
"""

from ._prior import CapturePrior
from ._intrinsics import CameraIntrinsics
from ._datasheets import CameraModel, CAMERA_MODELS, NoiseCheck, QUIETER_THAN_DATASHEET, camera_entry, camera_model, camera_model_doubt, cloud_noise_check

__all__ = [
    "CapturePrior", "CameraIntrinsics", "CameraModel", "CAMERA_MODELS", "NoiseCheck", "camera_entry", "camera_model", "camera_model_doubt",
    "cloud_noise_check", "QUIETER_THAN_DATASHEET",
]
