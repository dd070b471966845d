"""Joint-angle conventions: FANUC controller angles versus URDF angles.

A FANUC R-30iB controller couples J2 and J3: its J3 is measured against the
base (the forearm's angle to the horizontal), not against the upper arm. The
URDF (ROS-Industrial) joint_3 is measured against link_2, so

    joint_3 (URDF) = J3 (controller) + J2 (controller)

and the other five joints map one to one. Every ``Robot`` method takes and
returns URDF angles in radians; controller angles must pass through
:func:`urdf_from_fanuc_joints` first (and :func:`fanuc_from_urdf_joints` on
the way back). Degrees are converted at the edges with ``numpy.deg2rad``.

The coupling itself is written once, in the calibrator (:func:`calib.urdf_joints_rad` and
:func:`calib.joints_in_convention` with ``convention="fanuc"``); these names check their input as the
robots package always has (``ValueError``) and call it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calib import joints_in_convention, urdf_joints_rad

__all__ = ["fanuc_from_urdf_joints", "urdf_from_fanuc_joints"]

N_JOINTS = 6


def _as_joint_array(angles_rad: ArrayLike, *, name: str) -> NDArray[np.float64]:
    """Return a float copy of ``angles_rad`` after checking shape (6,) or (N, 6)."""
    array = np.array(angles_rad, dtype=np.float64)  # always a copy
    if array.ndim not in (1, 2) or array.shape[-1] != N_JOINTS:
        raise ValueError(
            f"{name} must have shape (6,) or (N, 6) (radians); got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite; got {array}")
    return array


def urdf_from_fanuc_joints(j_rad: ArrayLike) -> NDArray[np.float64]:
    """Convert FANUC controller joint angles to URDF joint angles.

    Parameters
    ----------
    j_rad : (6,) or (N, 6) float array, radians
        J1..J6 as the controller shows them (converted from degrees by the
        caller), J3 measured against the base.

    Returns
    -------
    q_rad : (6,) or (N, 6) float array, radians
        URDF joint_1..joint_6, with ``joint_3 = J3 + J2``. A new array.

    Raises
    ------
    ValueError
        If the shape is not (6,) or (N, 6), or a value is not finite.
    """
    return urdf_joints_rad(_as_joint_array(j_rad, name="j_rad"), convention="fanuc", unit="rad")


def fanuc_from_urdf_joints(q_rad: ArrayLike) -> NDArray[np.float64]:
    """Convert URDF joint angles to FANUC controller joint angles.

    The inverse of :func:`urdf_from_fanuc_joints`.

    Parameters
    ----------
    q_rad : (6,) or (N, 6) float array, radians
        URDF joint_1..joint_6.

    Returns
    -------
    j_rad : (6,) or (N, 6) float array, radians
        Controller J1..J6, with ``J3 = joint_3 - joint_2``. A new array.

    Raises
    ------
    ValueError
        If the shape is not (6,) or (N, 6), or a value is not finite.
    """
    return joints_in_convention(_as_joint_array(q_rad, name="q_rad"), convention="fanuc", unit="rad")
