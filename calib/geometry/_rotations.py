"""Rotation conversions: matrix <-> quaternion (xyzw), roll-pitch-yaw, rotation vector.

numpy only. Every angle is in radians. The conventions are those of ROS:

- quaternions are ordered ``[x, y, z, w]`` (``geometry_msgs/Quaternion``, scipy's
  ``as_quat``), unit norm, with the sign chosen so that ``w >= 0``;
- ``rpy = [roll, pitch, yaw]`` is the URDF / ROS fixed-axis convention,
  ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``: roll about the fixed x axis first, then
  pitch about the fixed y axis, then yaw about the fixed z axis (scipy's
  ``as_euler("xyz")``, lowercase = extrinsic);
- a rotation vector is ``axis * angle`` with the angle in ``[0, pi]``.

The ``*_from_matrix`` functions take a proper rotation matrix (orthonormal within
1e-6, determinant +1) and raise ``ValueError`` otherwise.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "quat_xyzw_from_matrix",
    "matrix_from_quat_xyzw",
    "rpy_from_matrix",
    "matrix_from_rpy",
    "rotvec_from_matrix",
    "matrix_from_rotvec",
]

ROTATION_ATOL = 1e-6
"""How far ``R.T @ R`` may be from the identity (max abs entry) and ``det R`` from 1."""

_GIMBAL_COS_PITCH = 1e-15
"""Below this ``cos(pitch)`` (gimbal lock to rounding) roll is set to 0; the error of doing so is ~cos(pitch)."""

_SMALL_ANGLE_RAD = 1e-8
"""Below this, series expansions replace ``sin(x)/x``-type ratios (their error is < 1e-17)."""


def _as_float_array(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a {shape} array of numbers, got {type(value).__name__}") from None
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite numbers, got NaN or infinity in {arr.tolist()}")
    return arr


def _check_rotation(rotation: object) -> np.ndarray:
    r = _as_float_array(rotation, (3, 3), "rotation")
    err = float(np.max(np.abs(r.T @ r - np.eye(3))))
    if err > ROTATION_ATOL:
        raise ValueError(
            f"rotation: expected an orthonormal 3x3 matrix (|R^T R - I| <= {ROTATION_ATOL:g}), "
            f"got |R^T R - I| = {err:.3g}"
        )
    det = float(np.linalg.det(r))
    if abs(det - 1.0) > ROTATION_ATOL:
        raise ValueError(f"rotation: expected a proper rotation (det = +1), got det = {det:.6g} (a reflection?)")
    return r


def quat_xyzw_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation matrix (Shepperd's method).

    Parameters
    ----------
    rotation : (3, 3) float array
        Proper rotation matrix ``target_from_source[:3, :3]``.

    Returns
    -------
    (4,) float array
        ``[x, y, z, w]``, unit norm, ``w >= 0`` (for ``w == 0``, the first non-zero
        of ``x, y, z`` is positive), so that each rotation has one quaternion.

    Raises
    ------
    ValueError
        If ``rotation`` is not a finite proper rotation within 1e-6.

    Notes
    -----
    The branch is chosen by the largest of ``trace, R00, R11, R22``, so the square
    root is always of a number >= 1 and the result is accurate for every angle,
    including 0 and pi.
    """
    r = _check_rotation(rotation)
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    branch = int(np.argmax([trace, r[0, 0], r[1, 1], r[2, 2]]))
    if branch == 0:
        w = 0.5 * np.sqrt(1.0 + trace)
        f = 0.25 / w
        q = np.array([(r[2, 1] - r[1, 2]) * f, (r[0, 2] - r[2, 0]) * f, (r[1, 0] - r[0, 1]) * f, w])
    elif branch == 1:
        x = 0.5 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        f = 0.25 / x
        q = np.array([x, (r[0, 1] + r[1, 0]) * f, (r[0, 2] + r[2, 0]) * f, (r[2, 1] - r[1, 2]) * f])
    elif branch == 2:
        y = 0.5 * np.sqrt(1.0 - r[0, 0] + r[1, 1] - r[2, 2])
        f = 0.25 / y
        q = np.array([(r[0, 1] + r[1, 0]) * f, y, (r[1, 2] + r[2, 1]) * f, (r[0, 2] - r[2, 0]) * f])
    else:
        z = 0.5 * np.sqrt(1.0 - r[0, 0] - r[1, 1] + r[2, 2])
        f = 0.25 / z
        q = np.array([(r[0, 2] + r[2, 0]) * f, (r[1, 2] + r[2, 1]) * f, z, (r[1, 0] - r[0, 1]) * f])
    q /= np.linalg.norm(q)
    if q[3] < 0.0:
        q = -q
    elif q[3] == 0.0:
        nonzero = np.flatnonzero(q[:3])
        if nonzero.size and q[nonzero[0]] < 0.0:
            q = -q
    return q + 0.0  # no negative zeros


def matrix_from_quat_xyzw(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion.

    Parameters
    ----------
    quat_xyzw : (4,) float array
        ``[x, y, z, w]``; normalised here, so any non-zero length is accepted.

    Returns
    -------
    (3, 3) float array
        Proper rotation matrix.

    Raises
    ------
    ValueError
        If the quaternion is not 4 finite numbers or has zero norm.
    """
    q = _as_float_array(quat_xyzw, (4,), "quat_xyzw")
    norm = float(np.linalg.norm(q))
    if norm < 1e-12:
        raise ValueError(f"quat_xyzw: expected a non-zero quaternion [x, y, z, w], got norm {norm:.3g}")
    x, y, z, w = q / norm
    return np.array(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
            [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
            [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
        ]
    )


def _wrap_pi(angle: float) -> float:
    """Angle in (-pi, pi]."""
    wrapped = float(np.arctan2(np.sin(angle), np.cos(angle)))
    return np.pi if wrapped == -np.pi else wrapped


def rpy_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw of a rotation matrix, URDF / ROS convention.

    Parameters
    ----------
    rotation : (3, 3) float array
        Proper rotation matrix ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

    Returns
    -------
    (3,) float array
        ``[roll, pitch, yaw]`` in radians (fixed axes x, y, z): roll and yaw in
        ``(-pi, pi]``, pitch in ``[-pi/2, pi/2]``. At gimbal lock (``|pitch| = pi/2``,
        where only ``yaw - roll`` or ``yaw + roll`` is defined) roll is 0 and the
        whole rotation about z is in yaw.

    Raises
    ------
    ValueError
        If ``rotation`` is not a finite proper rotation within 1e-6.

    Notes
    -----
    Yaw comes from the first column, then roll from ``Rz(yaw).T @ R`` (large
    entries), so the angles reproduce the matrix to rounding error even close to
    gimbal lock, where the small entries alone would not fix roll.
    """
    r = _check_rotation(rotation)
    cos_pitch = float(np.hypot(r[0, 0], r[1, 0]))
    pitch = float(np.arctan2(-r[2, 0], cos_pitch))
    if cos_pitch < _GIMBAL_COS_PITCH:
        # R = Rz(yaw) @ Ry(+-pi/2): column 1 is [-sin(yaw), cos(yaw), 0] whatever the sign of pitch.
        roll = 0.0
        yaw = float(np.arctan2(-r[0, 1], r[1, 1]))
    else:
        yaw = float(np.arctan2(r[1, 0], r[0, 0]))
        cy, sy = np.cos(yaw), np.sin(yaw)
        # Rz(yaw).T @ R = Ry(pitch) @ Rx(roll), whose row 1 is [0, cos(roll), -sin(roll)].
        roll = float(np.arctan2(sy * r[0, 2] - cy * r[1, 2], cy * r[1, 1] - sy * r[0, 1]))
    return np.array([_wrap_pi(roll), pitch, _wrap_pi(yaw)]) + 0.0


def matrix_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrix of roll, pitch, yaw (URDF / ROS convention).

    Parameters
    ----------
    rpy : (3,) float array
        ``[roll, pitch, yaw]`` in radians, fixed axes x, y, z.

    Returns
    -------
    (3, 3) float array
        ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

    Raises
    ------
    ValueError
        If ``rpy`` is not 3 finite numbers.
    """
    roll, pitch, yaw = _as_float_array(rpy, (3,), "rpy")
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rotvec_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle) of a rotation matrix.

    Parameters
    ----------
    rotation : (3, 3) float array
        Proper rotation matrix.

    Returns
    -------
    (3,) float array
        ``axis * angle``, radians, angle in ``[0, pi]`` (at exactly pi the axis sign
        follows the quaternion convention of :func:`quat_xyzw_from_matrix`).

    Raises
    ------
    ValueError
        As :func:`quat_xyzw_from_matrix` raises it, which checks ``rotation``.

    Notes
    -----
    Computed from the quaternion as ``angle = 2 atan2(|xyz|, w)``, which is
    accurate for small angles and near pi, unlike ``arccos((trace - 1) / 2)``.
    """
    q = quat_xyzw_from_matrix(rotation)
    s = float(np.linalg.norm(q[:3]))
    w = float(q[3])
    if s < _SMALL_ANGLE_RAD:
        # angle / s = 2 atan2(s, w) / s = (2 / w) (1 - s^2 / (3 w^2) + ...), w ~ 1 here
        scale = 2.0 / w * (1.0 - s * s / (3.0 * w * w))
    else:
        scale = 2.0 * np.arctan2(s, w) / s
    return q[:3] * scale + 0.0


def matrix_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector.

    Parameters
    ----------
    rotvec : (3,) float array
        ``axis * angle``, radians (any length; angles beyond pi wrap around).

    Returns
    -------
    (3, 3) float array
        :func:`matrix_from_quat_xyzw` of the quaternion ``[axis * sin(angle / 2), cos(angle / 2)]``.

    Raises
    ------
    ValueError
        If ``rotvec`` is not 3 finite numbers.
    """
    v = _as_float_array(rotvec, (3,), "rotvec")
    angle = float(np.linalg.norm(v))
    if angle < _SMALL_ANGLE_RAD:
        half_sinc = 0.5 - angle * angle / 48.0  # sin(angle / 2) / angle
    else:
        half_sinc = np.sin(0.5 * angle) / angle
    return matrix_from_quat_xyzw(np.append(v * half_sinc, np.cos(0.5 * angle)))
