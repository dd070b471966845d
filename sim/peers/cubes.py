"""The three-cube method without touching: the piece's pose in each capture, fed to the hand-eye solvers.

cubecal's own method touches the piece's vertices with the arm (``base`` frame) and finds them in one cloud
(``camera`` frame). This variant touches nothing: at each of N arm poses the calibrator's model fit
(``calib.locate_vertices(..., estimator="model")``, every measured face fitted jointly to the piece's geometry)
gives ``camera_from_target``, the piece's pose in the camera. The piece stands still, so the loop
``base_from_mount[i] @ mount_from_camera @ camera_from_target[i] = base_from_target`` is the board's loop of the
standard method (``sim.peers.handeye``) with the piece as the board, and the same AX=XB and AX=ZB solvers give
``mount_from_camera``. What the operator does: N captures from N poses, no touch, no board.
"""

from __future__ import annotations

import numpy as np

import calib

__all__ = ["TargetPoses", "target_poses"]


class TargetPoses:
    """The piece's pose in each capture that located it, and why the others did not.

    Attributes
    ----------
    camera_from_target : (M, 4, 4) float array, metres
        Target frame to camera optical frame (x right, y down, z forward), one per capture that located the piece.
    used : (M,) int array
        The index, among the clouds given, of each row of ``camera_from_target``.
    refused : list of (int, str)
        The clouds the calibrator refused: index and its reason (first line).
    """

    def __init__(self, camera_from_target: np.ndarray, used: np.ndarray, refused: list[tuple[int, str]]):
        self.camera_from_target = camera_from_target
        self.used = used
        self.refused = refused


def target_poses(clouds, target: calib.Target, *, seed: int, detection: calib.PlaneDetectionOptions | None = None) -> TargetPoses:
    """``camera_from_target`` in each cloud, from the calibrator's model fit.

    Parameters
    ----------
    clouds : sequence of (N_k, 3) float arrays, metres, camera optical frame
        One capture per arm pose.
    target : calib.Target
        The piece's geometry (target frame, metres).
    seed : int
        Each cloud's plane detection draws from ``default_rng(seed)``, as ``cubecal calibrate --seed`` does.
    detection : calib.PlaneDetectionOptions, optional
        The plane detector's settings (default: ``calib.PlaneDetectionOptions()``).

    Returns
    -------
    TargetPoses
        A cloud in which the calibrator cannot locate the piece (``calib.CalibrationError``) is listed in ``refused``
        with its reason; any other error propagates.
    """
    poses, used, refused = [], [], []
    for k, cloud in enumerate(clouds):
        try:
            located = calib.locate_vertices(cloud, target=target, rng=np.random.default_rng(seed),
                                            detection=detection or calib.PlaneDetectionOptions(), estimator="model")
        except calib.CalibrationError as exc:
            refused.append((k, str(exc).splitlines()[0] if str(exc) else type(exc).__name__))
            continue
        poses.append(located.camera_from_target)
        used.append(k)
    return TargetPoses(np.array(poses, float).reshape(-1, 4, 4), np.array(used, int), refused)
