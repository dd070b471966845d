"""The default KinectFusion scan's frame counts, in one place that the command-line parsers can read without the twin's heavy imports.

It is the scan the fused camera's datasheet terms are measured for (``calib.CameraModel.fused_frames``: its fused noise
factor and its fused rotation): a scan of another length is allowed (``--frames``), and the datasheet says what it holds for.
"""

from __future__ import annotations

from calib.cameras import camera_model

#: Frames of the twin's default KinectFusion scan (``ScanOptions.frames``, every ``--frames`` default).
SCAN_FRAMES: int = int(camera_model("kinect360").fused_frames)

#: Frames of a default scan whose first frame is noisier than ``ScanOptions.noisy_above`` times the datasheet's noise
#: (``ScanOptions.noisy_frames``, the sweep factor ``noisy_frames``).
NOISY_FRAMES: int = 2 * SCAN_FRAMES
#: The first frame's noise scale (over the datasheet's) beyond which a scan goes on to ``NOISY_FRAMES`` (``ScanOptions.noisy_above``).
NOISY_ABOVE: float = 2.0
