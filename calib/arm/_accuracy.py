"""The arm's stated absolute accuracy: how far its reported TCP may lie from where the tip really is.

An arm reports its TCP from the nominal kinematics its controller computes with; the real links and joint zeros
differ from them (machining, assembly, encoder mastering). The resulting error is smooth over the arm's work
space: over a target a few centimetres wide it is almost the same at every touch, so the touched vertices move
together, Kabsch takes the shift into the result, and no residual shows it. The uncertainty adds it as a known
error common to every touch (``calib.SolveOptions.robot_accuracy_sigma_m``), per axis.

Class values
------------
Makers state repeatability (ISO 9283; FANUC states +-0.02 mm for the LR Mate 200iD), rarely absolute accuracy.
The values below are classes from the literature, per axis:

- ``uncalibrated``: 0.3 mm per axis. Nubiola and Bonev measured a mean position error of 0.968 mm (largest
  2.158 mm) over the work space of an ABB IRB 1600 (1.45 m reach) before calibration, with a laser tracker
  ("Absolute calibration of an ABB IRB 1600 robot using a laser tracker", Robotics and Computer-Integrated
  Manufacturing 29 (2013) 236-245). Kinematic errors act through the links' lengths, so scaled by reach to a small
  arm's (the LR Mate 200iD's 0.717 m) that is a mean of 0.48 mm, and the mean norm of a 3-D Gaussian error is
  1.60 times its per-axis sigma: 0.30 mm. The twin's kinematic errors (0.1 mm on every joint origin, 0.01 degrees on
  every zero) give 0.26 mm per axis at the LR Mate's touches; an arm the twin draws as an uncalibrated or a
  calibrated one has them scaled, on each robot, to its class value at its touches.
- ``calibrated``: 0.11 mm per axis. The same study reached a mean of 0.364 mm (largest 0.696 mm) after identifying
  the kinematic parameters, 0.376 of the uncalibrated mean; 0.376 x 0.30 mm is 0.11 mm.

An arm whose calibration certificate states another value states it with ``--robot-accuracy-mm``.
"""

from __future__ import annotations

from ..errors import InputError

__all__ = ["ARM_KINEMATICS", "ARM_ACCURACY_CLASSES_M", "CALIBRATED_OVER_UNCALIBRATED", "ARM_ACCURACY_SOURCE", "arm_accuracy_m"]

#: The states of an arm's kinematics a user can name (``--arm-kinematics``).
ARM_KINEMATICS = ("uncalibrated", "calibrated")
#: The class value of each state, metres per axis at the touches (module docstring).
ARM_ACCURACY_CLASSES_M = {"uncalibrated": 0.30e-3, "calibrated": 0.11e-3}
#: The calibrated class over the uncalibrated one (Nubiola and Bonev 2013: mean 0.364 mm after, 0.968 mm before).
CALIBRATED_OVER_UNCALIBRATED = 0.364 / 0.968
#: Where the class values come from, for reports and robot descriptions.
ARM_ACCURACY_SOURCE = ("class values from Nubiola and Bonev, Robotics and Computer-Integrated Manufacturing 29 (2013) 236-245: "
                       "mean TCP error 0.968 mm before, 0.364 mm after kinematic calibration (ABB IRB 1600, laser tracker)")


def arm_accuracy_m(kinematics: str) -> float:
    """The stated absolute accuracy (metres per axis) of an arm whose kinematics are ``"uncalibrated"`` or ``"calibrated"``.

    Parameters
    ----------
    kinematics : {"uncalibrated", "calibrated"}
        Whether the arm's kinematic parameters were identified (a maker's calibration option or a laser-tracker
        calibration) or are the nominal ones.

    Returns
    -------
    float
        Metres per axis, an error common to every touch.

    Raises
    ------
    InputError
        Another state.
    """
    if kinematics not in ARM_ACCURACY_CLASSES_M:
        raise InputError(f"arm kinematics {kinematics!r}: expected one of {', '.join(ARM_KINEMATICS)}")
    return ARM_ACCURACY_CLASSES_M[kinematics]
