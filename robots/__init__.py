"""Arm descriptions (URDF with primitive geometry) and their kinematics.

Joint convention
----------------
Every :class:`Robot` method takes and returns **URDF joint angles in
radians**. A FANUC controller shows different numbers: it couples J2 and J3,
measuring J3 against the base, so ``joint_3 (URDF) = J3 + J2`` and the other
joints map one to one. Convert controller angles explicitly, after
``numpy.deg2rad``, with :func:`urdf_from_fanuc_joints`, and back with
:func:`fanuc_from_urdf_joints`. Nothing converts them implicitly.

Robots
------
:func:`available_robots` lists the FANUC LR Mate 200iD (its URDF is here) and
the zoo: the 6-axis arms of the installed ``example-robot-data`` package
(``ur3``, ``ur5``, ``ur10``), whose URDFs are generated from the package's,
with its kinematics verbatim, primitive geometry, and the twin's camera and
tool added (``robots._zoo``). A UR's joint angles are its URDF's, as its
controller shows them. The tool of every arm is a welding-torch-like pointer
(:class:`TorchTool`); :data:`LRMATE_TORCH` is the LR Mate's, and a zoo arm's
is it, scaled.

Frames and units
----------------
Frames are URDF link names. ``base_link`` is the URDF root; ``base`` is the
FANUC world frame (``base_link`` raised 0.330 m along z; a UR's is
``base_link`` turned 180 deg about z); ``tool0`` is the ROS-Industrial flange
frame; ``tcp`` is the tool tip; ``camera_optical`` the forearm camera (x
right, y down, z forward). A pose is returned as
``reference_from_frame``, a (4, 4) transform in metres.

Examples
--------
>>> import numpy as np
>>> from robots import load_robot, urdf_from_fanuc_joints
>>> robot = load_robot("lrmate200id")
>>> q_rad = urdf_from_fanuc_joints(np.deg2rad([0, 0, 0, 0, -90, 0]))
>>> base_from_tcp = robot.fk(q_rad, "tcp", reference="base")
>>> result = robot.ik(base_from_tcp, q0_rad=np.zeros(6) + 0.1)
>>> bool(result.converged)
True
"""

from robots._descriptions import ACCURACY_NOTES, controller_joint_convention, stated_absolute_accuracy_m
from robots._urdf_paths import robot_urdf_path

# The names below need pinocchio; they are imported on first use, so that ``robots.robot_urdf_path`` and
# ``robots.controller_joint_convention`` work on a calibrator-only install (no pinocchio).
_EXPORTS = {
    "IKError": "robots._errors",
    "IKResult": "robots._ik",
    "LRMATE_TORCH": "robots._zoo",
    "Robot": "robots._robot",
    "TorchTool": "robots._zoo",
    "available_robots": "robots._robot",
    "fanuc_from_urdf_joints": "robots._kinematics",
    "load_robot": "robots._robot",
    "urdf_from_fanuc_joints": "robots._kinematics",
}

__all__ = sorted([*_EXPORTS, "ACCURACY_NOTES", "controller_joint_convention", "robot_urdf_path", "stated_absolute_accuracy_m"])


def __getattr__(name: str):
    """The pinocchio-backed names, imported on first use."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'robots' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
