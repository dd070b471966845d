"""Where each robot's description lives, and how its controller shows the joints: without pinocchio.

The calibrator's commands (``cubecal calibrate --robot NAME``) run on a cell PC without the twin's
dependencies; they read a robot's URDF with the calibrator's own kinematics (``calib.UrdfArm``) and need
only its path and its controller's joint convention. The LR Mate's URDF ships in this package; a zoo arm's is
generated from ``example-robot-data`` by :func:`robots.load_robot`, which needs pinocchio (``cubecal[twin]``).
:func:`robots.robot_urdf_path` (``robots._urdf_paths``) finds either; this module imports nothing of the package.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PACKAGED_URDFS", "PACKAGE_DIR", "controller_joint_convention"]

#: This package's folder, where the packaged URDFs lie.
PACKAGE_DIR = Path(__file__).resolve().parent

#: Robots whose URDF is a file of this package (relative path).
PACKAGED_URDFS = {"lrmate200id": "lrmate200id/lrmate200id.urdf"}
#: How each robot's controller shows the joints (``calib.JOINT_CONVENTIONS``); the others show their URDF's angles.
_CONTROLLER_CONVENTIONS = {"lrmate200id": "fanuc"}


def controller_joint_convention(name: str) -> str:
    """``"fanuc"`` (J1-J6 with the J2/J3 coupling) for the LR Mate; ``"urdf"`` (its URDF's angles) for the zoo's URs.

    Parameters
    ----------
    name : str
        A robot name.

    Returns
    -------
    str
        One of ``calib.JOINT_CONVENTIONS``.
    """
    return _CONTROLLER_CONVENTIONS.get(name, "urdf")
