"""Where each robot's description lives, and how its controller shows the joints: without pinocchio.

The calibrator's commands (``cubecal calibrate --robot NAME``) run on a cell PC without the twin's
dependencies; they read a robot's URDF with the calibrator's own kinematics (``calib.UrdfArm``) and need
only its path and its controller's joint convention. The LR Mate's URDF ships in this package; a zoo arm's is
generated from ``example-robot-data`` by :func:`robots.load_robot`, which needs pinocchio (``cubecal[twin]``).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PACKAGED_URDFS", "robot_urdf_path", "controller_joint_convention"]

_PACKAGE_DIR = Path(__file__).resolve().parent

#: Robots whose URDF is a file of this package (relative path).
PACKAGED_URDFS = {"lrmate200id": "lrmate200id/lrmate200id.urdf"}
#: How each robot's controller shows the joints (``calib.JOINT_CONVENTIONS``); the others show their URDF's angles.
_CONTROLLER_CONVENTIONS = {"lrmate200id": "fanuc"}


def robot_urdf_path(name: str) -> Path:
    """The URDF of robot ``name`` (one of :func:`robots.available_robots`).

    Parameters
    ----------
    name : str
        The LR Mate (``lrmate200id``, a file of this package, found without pinocchio) or a zoo arm (its
        generated URDF, which needs pinocchio and example-robot-data).

    Returns
    -------
    pathlib.Path
        The URDF file.

    Raises
    ------
    ValueError
        An unknown robot.
    ImportError
        A zoo arm without the twin's dependencies installed.
    """
    if name in PACKAGED_URDFS:
        return _PACKAGE_DIR / PACKAGED_URDFS[name]
    from robots._robot import load_robot

    return load_robot(name).urdf_path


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
