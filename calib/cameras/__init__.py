"""The cameras' datasheets: what each states about its point noise and per-capture errors (``CAMERA_MODELS``).

One table, so that the calibrator's presets (``--camera-model``) and the twin's sensor models can read the same facts.
:class:`CapturePrior` is what a datasheet says about a capture's own errors.
"""

from ._prior import CapturePrior
from ._datasheets import CameraModel, CAMERA_MODELS, NoiseCheck, camera_model, camera_model_doubt, cloud_noise_check

__all__ = [
    "CapturePrior", "CameraModel", "CAMERA_MODELS", "NoiseCheck", "camera_model", "camera_model_doubt", "cloud_noise_check",
]
