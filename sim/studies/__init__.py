"""The studies: the paper's figures 7-9 (camera and robot repeatability, calibration error), the camera comparison and the error budget."""
