"""The default KinectFusion scan's frame count, in one place that the command-line parsers can read without the twin's heavy imports.

It is the scan the fused camera's datasheet terms are measured for (``calib.CameraModel.fused_frames``: its fused noise
factor and its fused rotation): a scan of another length is allowed (``--frames``), and the datasheet says what it holds for.
"""

from __future__ import annotations

from calib.cameras import camera_model

#: Frames of the twin's default KinectFusion scan (``ScanOptions.frames``, every ``--frames`` default).
SCAN_FRAMES: int = int(camera_model("kinect360").fused_frames)
