"""The twin's error metrics: how far a calibration's ``base_from_camera`` is from the truth.

Computed here only, for one run (``sim.twin.run``) and for the error budget (``sim.studies.budget``).
Inputs in metres; the metrics are reported in mm and degrees, as their names say.
"""

from __future__ import annotations

import numpy as np

from calib import apply_transform, invert_transform, rotation_angle_rad

__all__ = ["WORK_VOLUME_HALF_XY_M", "WORK_VOLUME_HEIGHT_M", "work_volume_base", "mapping_errors", "pose_errors", "calibration_errors", "unseen_pose_errors"]

#: The work volume over which mapping errors are reported: a box centred on the target in x and y,
#: from the table up, where the robot would work on what the camera sees (metres).
WORK_VOLUME_HALF_XY_M = 0.2
WORK_VOLUME_HEIGHT_M = 0.3


def work_volume_base(scene, *, n_xy: int = 5, n_z: int = 4) -> np.ndarray:
    """(n_xy*n_xy*n_z, 3) grid points of the work volume in ``base``, metres.

    A box centred on the target in x and y (+-WORK_VOLUME_HALF_XY_M), from the
    table top up by WORK_VOLUME_HEIGHT_M: where parts the camera sees would lie.
    ``scene`` is a ``sim.cell.scene.Scene``.

    Parameters
    ----------
    scene : sim.cell.scene.Scene
        Gives the robot's ``base`` in the world, the target's position and the table's height.
    n_xy : int
        Grid points along x and along y.
    n_z : int
        Grid points along z.

    Returns
    -------
    (n_xy * n_xy * n_z, 3) float array, metres, robot ``base`` frame
        The grid, x varying slowest and z fastest, along the ``base`` axes: centred in x and y on the target
        frame's origin (``scene.world_from_target``'s translation), from the table top up by ``WORK_VOLUME_HEIGHT_M``.
    """
    base_from_world = invert_transform(scene.world_from_base)
    centre = apply_transform(base_from_world, scene.world_from_target[:3, 3][None])[0]
    table_z = apply_transform(base_from_world, np.array([[0.0, 0.0, scene.table_top_z_m]]))[0, 2]
    xs = centre[0] + np.linspace(-WORK_VOLUME_HALF_XY_M, WORK_VOLUME_HALF_XY_M, n_xy)
    ys = centre[1] + np.linspace(-WORK_VOLUME_HALF_XY_M, WORK_VOLUME_HALF_XY_M, n_xy)
    zs = table_z + np.linspace(0.0, WORK_VOLUME_HEIGHT_M, n_z)
    return np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)


def mapping_errors(base_from_camera_estimate: np.ndarray, base_from_camera_true: np.ndarray, points_base: np.ndarray) -> dict:
    """How far the estimate maps points that the true transform maps to ``points_base``.

    Parameters
    ----------
    base_from_camera_estimate, base_from_camera_true : (4, 4) float arrays, metres (camera optical frame to ``base``)
    points_base : (N, 3) float array, metres, ``base`` frame

    Returns
    -------
    dict
        ``rms_mm`` and ``max_mm`` of the N distances, millimetres.
    """
    camera_from_base_true = invert_transform(base_from_camera_true)
    mapped = apply_transform(base_from_camera_estimate, apply_transform(camera_from_base_true, points_base))
    d = np.linalg.norm(mapped - points_base, axis=1) * 1e3
    return {"rms_mm": float(np.sqrt(np.mean(d**2))), "max_mm": float(d.max())}


def pose_errors(base_from_camera_estimate: np.ndarray, base_from_camera_true: np.ndarray) -> dict:
    """The estimate's rotation error (``rotation_deg``, degrees) and camera origin error (``translation_mm``, mm).

    Parameters
    ----------
    base_from_camera_estimate, base_from_camera_true : (4, 4) float arrays, metres (camera optical frame to ``base``)
    """
    error = invert_transform(base_from_camera_true) @ base_from_camera_estimate
    return {
        "rotation_deg": float(np.degrees(rotation_angle_rad(error[:3, :3]))),
        "translation_mm": float(np.linalg.norm(base_from_camera_estimate[:3, 3] - base_from_camera_true[:3, 3]) * 1e3),
    }


def calibration_errors(calibration, base_from_camera_true: np.ndarray, vertices_camera_true: np.ndarray | None, work_base: np.ndarray, *,
                       base_from_camera: np.ndarray | None = None, stacked_residuals_m: np.ndarray | None = None) -> dict:
    """A twin run's errors against the ground truth (the ``errors`` of its report).

    Parameters
    ----------
    calibration : calib.Calibration
        The calibration (with several captures: the reference capture's own, for its located vertices).
    base_from_camera_true : (4, 4) float array, metres
    vertices_camera_true : (15, 3) float array or None, metres, camera optical frame (x right, y down, z forward)
        The target's true vertices, in touch order, in the calibration's capture (None: the located vertices' error
        is not reported).
    work_base : (N, 3) float array, metres, ``base`` frame
        The work volume (:func:`work_volume_base`).
    base_from_camera : (4, 4) float array, optional, metres
        The estimate whose errors are wanted (default: the calibration's own); a several-capture fit's.
    stacked_residuals_m : (P, 3) float array, optional, metres
        Its residuals (default: the calibration's).

    Returns
    -------
    dict
        ``rotation_error_deg``, ``translation_error_mm``, the vertex residuals (``vertex_rms_mm``, ``vertex_max_mm``),
        the located vertices' errors (``vertex_detection_error_rms_mm`` / ``_max_mm``), the largest mapping error at
        the target's vertices (``target_mapping_error_max_mm``) and over the work volume (``work_volume_mapping_error_rms_mm``
        / ``_max_mm``). Millimetres and degrees.
    """
    cal = calibration
    estimate = cal.base_from_camera if base_from_camera is None else np.asarray(base_from_camera, float)
    residuals = cal.residuals_m if stacked_residuals_m is None else np.asarray(stacked_residuals_m, float)
    norms = np.linalg.norm(residuals, axis=1)
    pose = pose_errors(estimate, base_from_camera_true)
    work = mapping_errors(estimate, base_from_camera_true, work_base)
    out = {
        "rotation_error_deg": pose["rotation_deg"],
        "translation_error_mm": pose["translation_mm"],
        "vertex_rms_mm": (cal.rms_m if stacked_residuals_m is None else float(np.sqrt(np.mean(np.sum(residuals**2, axis=1))))) * 1e3,
        "vertex_max_mm": float(norms.max() * 1e3),
    }
    if vertices_camera_true is not None:
        vertex_err = np.linalg.norm(cal.vertices_camera - vertices_camera_true[cal.vertex_ids - 1], axis=1)
        out.update(vertex_detection_error_rms_mm=float(np.sqrt(np.mean(vertex_err**2)) * 1e3), vertex_detection_error_max_mm=float(vertex_err.max() * 1e3))
        target_true = apply_transform(base_from_camera_true, vertices_camera_true)
        out["target_mapping_error_max_mm"] = float(np.max(np.linalg.norm(apply_transform(estimate, vertices_camera_true) - target_true, axis=1)) * 1e3)
    else:
        out.update(vertex_detection_error_rms_mm=float("nan"), vertex_detection_error_max_mm=float("nan"), target_mapping_error_max_mm=float("nan"))
    out.update(work_volume_mapping_error_rms_mm=work["rms_mm"], work_volume_mapping_error_max_mm=work["max_mm"])
    return out


def unseen_pose_errors(arm, mount_from_camera_estimate: np.ndarray, mount_link: str, joints_rad: np.ndarray, base_from_camera_true: np.ndarray,
                       work_base: np.ndarray) -> dict:
    """The mapping error over the work volume seen from poses the calibration never saw.

    At each pose q the calibrator's answer is ``base_from_mount(q) @ mount_from_camera_estimate`` through the arm's
    nominal kinematics (:func:`calib.camera_pose`); the truth is the camera's real pose there (the physical arm's,
    with its absolute-accuracy errors when that source is on).

    Parameters
    ----------
    arm : calib.UrdfArm
        The calibrator's arm (the nominal URDF).
    mount_from_camera_estimate : (4, 4) float array, metres
    mount_link : str
    joints_rad : (M, 6) float array, radians, URDF joint angles
    base_from_camera_true : (M, 4, 4) float array, metres
    work_base : (N, 3) float array, metres, ``base`` frame

    Returns
    -------
    dict
        ``rms_mm`` and ``max_mm`` over every pose and work-volume point (NaN when M = 0), and ``poses``: per pose
        ``joints_deg`` (URDF), ``mapping_error_rms_mm`` and ``mapping_error_max_mm``.
    """
    from calib import camera_pose

    q = np.asarray(joints_rad, float)
    if len(q) == 0:
        return {"rms_mm": float("nan"), "max_mm": float("nan"), "poses": []}
    estimates = camera_pose(arm, mount_from_camera_estimate, q, mount_link=mount_link)
    poses, squares, worst = [], [], 0.0
    for qi, est, true in zip(q, estimates, base_from_camera_true):
        e = mapping_errors(est, true, work_base)
        poses.append({"joints_deg": np.degrees(qi).tolist(), "mapping_error_rms_mm": e["rms_mm"], "mapping_error_max_mm": e["max_mm"]})
        squares.append(e["rms_mm"] ** 2)
        worst = max(worst, e["max_mm"])
    return {"rms_mm": float(np.sqrt(np.mean(squares))), "max_mm": float(worst), "poses": poses}
