"""Where each robot's description lives, and how its controller shows the joints: without pinocchio.

The calibrator's commands (``cubecal calibrate --robot NAME``) run on a cell PC without the twin's
dependencies; they read a robot's URDF with the calibrator's own kinematics (``calib.UrdfArm``) and need
only its path and its controller's joint convention. The LR Mate's URDF ships in this package; a zoo arm's is
generated from ``example-robot-data`` by :func:`robots.load_robot`, which needs pinocchio (``cubecal[twin]``).
:func:`robots.robot_urdf_path` (``robots._urdf_paths``) finds either; this module imports nothing of the package.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PACKAGED_URDFS", "PACKAGE_DIR", "controller_joint_convention", "ACCURACY_NOTES", "stated_absolute_accuracy_m"]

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


#: Each robot's stated absolute accuracy: the calibrator's class values (``calib.ARM_ACCURACY_CLASSES_M``, cited there),
#: with what the maker says. ``stated_absolute_accuracy_m`` reads it; the twin tells the calibrator this value.
ACCURACY_NOTES = {
    "lrmate200id": "FANUC states the LR Mate 200iD's repeatability (+-0.02 mm, ISO 9283), not its absolute accuracy: the class values apply",
    "ur3": "Universal Robots calibrates each arm's kinematics at the factory; a nominal URDF without that calibration (ur_calibration) "
           "may be off by centimetres at the TCP, the maker's driver warns: state that with --robot-accuracy-mm",
    "ur5": "as the UR3",
    "ur10": "as the UR3",
}


def stated_absolute_accuracy_m(name: str, kinematics: str) -> float:
    """The absolute accuracy (metres per axis at the touches) that robot ``name``'s description states for its kinematics.

    Parameters
    ----------
    name : str
        A robot name (``robots.available_robots()``).
    kinematics : {"uncalibrated", "calibrated"}
        Whether the arm's kinematic parameters were calibrated.

    Returns
    -------
    float
        The class value, metres per axis (``calib.arm_accuracy_m``).

    Raises
    ------
    InputError
        An unknown robot or state.
    """
    from calib import InputError, arm_accuracy_m

    if name not in ACCURACY_NOTES:
        raise InputError(f"robot {name!r} states no absolute accuracy; described robots: {', '.join(ACCURACY_NOTES)}")
    return arm_accuracy_m(kinematics)
