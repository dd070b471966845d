"""One twin run: a camera in a cell, the views and default cells, the sets of capture poses, the capture, the calibration and its metrics, the recording and the example set."""
