"""The robot's error model: what separates the TCP the controller reports from where the tip really is.

Four sources, each configurable and each drawn from its own seeded stream:

Inside, every magnitude is SI (metres, radians: ``touch_sigma_m`` ...); millimetres and degrees only at the
edges (the CLI's ``--touch-sigma-mm``, :meth:`RobotErrorModel.from_mm`, :meth:`RobotErrorModel.as_mm`).

- **Touch positioning** (``touch_sigma_m``, default 0.05 mm per axis): an
  operator jogs the tip onto a corner by eye, at the slowest jog increment, and
  leaves it a little off. Per touch, an isotropic 3D Gaussian offset of the
  physical tip from the true corner. 0.05 mm is a careful operator with a
  pointed tip and a magnifier; by eye alone, 0.1-0.3 mm is common.
- **Repeatability** (``repeatability_sigma_m``): servo and encoder scatter
  about the commanded joint angles, seen as an isotropic 3D Gaussian scatter of
  the physical tip, per move. The default (0.0027 mm per axis) gives the
  paper's measured mean all-vs-all distance of 0.006 mm (mean |X - Y| =
  4 sigma / sqrt(pi) for two isotropic 3D draws). FANUC specifies +-0.02 mm
  (ISO 9283), a bound the scatter stays well inside.
- **Absolute accuracy** (``absolute_accuracy``, off by default): the real arm's
  kinematic parameters differ from the nominal model the controller computes
  with, by ``link_sigma_m`` per axis on every joint origin (machining and
  assembly of the castings) and ``joint_zero_sigma_rad`` on every joint's zero
  (encoder mastering). The arm moves with the perturbed model and reports with
  the nominal one. The defaults (0.1 mm, 0.01 deg) give a TCP position error of
  about 0.46 mm RMS (0.26 mm per axis) at the LR Mate's touches
  (``absolute_error_rms_mm`` measures it; the error budget prints it). An arm
  named by its kinematics' state (:meth:`RobotErrorModel.of_arm`, the trust
  study's and the sweeps' ``arm`` factor) is one of that state's class: those
  errors scaled, on each robot, so that their per-axis RMS at the touches is
  the class value the calibrator states (``calib.ARM_ACCURACY_CLASSES_M``:
  0.30 mm uncalibrated, 0.11 mm calibrated).
- **TCP calibration error** (``tcp_error_m``, default 0): the real tip sits
  this far from the nominal ``tcp`` frame, in a direction drawn once per arm
  (a fixed offset, as a four-point TCP teach leaves it; 0.1-0.3 mm is
  typical).

A touch: the physical tip ends at ``corner + touch error``. The joint angles
are those at which the physical arm (perturbed model, true tip) puts its tip
there with the taught orientation; the controller reports the nominal model's
``tcp`` at those angles. Repeatability moves the physical tip off what the
angles say, so the report is off by the same scatter.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from calib import InputError

if TYPE_CHECKING:  # the error model's defaults are read by the CLI's parser, which must not need pinocchio
    from robots import Robot

__all__ = ["RobotErrorModel", "PhysicalArm", "make_arm", "kinematic_sigma_m", "touch_with_errors", "replay_taught_points", "absolute_error_rms_mm",
           "DEFAULT_REPEATABILITY_SIGMA_MM", "DEFAULT_TOUCH_SIGMA_MM", "DEFAULT_LINK_SIGMA_MM", "DEFAULT_JOINT_ZERO_SIGMA_DEG",
           "ROBOT_SOURCES", "Touches", "robot_streams"]

#: The paper's 0.006 mm mean all-vs-all distance: sigma = 0.006 sqrt(pi) / 4 per axis.
DEFAULT_REPEATABILITY_SIGMA_MM = 0.006 * np.sqrt(np.pi) / 4.0
DEFAULT_TOUCH_SIGMA_MM = 0.05
#: Absolute accuracy, when on: per axis on every joint origin, and on every joint's zero.
DEFAULT_LINK_SIGMA_MM = 0.1
DEFAULT_JOINT_ZERO_SIGMA_DEG = 0.01
#: The robot's error sources, by the names the error budget uses.
ROBOT_SOURCES = ("touch", "repeatability", "absolute_accuracy", "tcp")


_MM = 1e-3  # metres per millimetre


@dataclass(frozen=True)
class RobotErrorModel:
    """Magnitudes of the robot-side error sources (see the module docstring), SI units.

    Attributes
    ----------
    touch_sigma_m : float, metres
        The operator's touch positioning error, per axis.
    repeatability_sigma_m : float, metres
        The tip's scatter per move, per axis.
    absolute_accuracy : bool
        The arm moves with perturbed kinematics (``link_sigma_m``, ``joint_zero_sigma_rad``).
    link_sigma_m : float, metres
        Per axis on every joint origin, when ``absolute_accuracy``.
    joint_zero_sigma_rad : float, radians
        On every joint's zero, when ``absolute_accuracy``.
    tcp_error_m : float, metres
        How far the real tip sits from the nominal ``tcp``.
    accuracy_class_m : float or None, metres per axis
        With ``absolute_accuracy``: the arm is one of this class. Its kinematic errors (``link_sigma_m``,
        ``joint_zero_sigma_rad`` give their shape) are scaled, per robot, so that their expected TCP position error at
        the touches is this value per axis (:func:`kinematic_sigma_m`): the literature's class value
        (``calib.ARM_ACCURACY_CLASSES_M``, what a user of such an arm states) holds for every arm of the zoo. None: the
        magnitudes as given, whatever error they make on this robot.
    """

    touch_sigma_m: float = DEFAULT_TOUCH_SIGMA_MM * _MM
    repeatability_sigma_m: float = DEFAULT_REPEATABILITY_SIGMA_MM * _MM
    absolute_accuracy: bool = False
    link_sigma_m: float = DEFAULT_LINK_SIGMA_MM * _MM
    joint_zero_sigma_rad: float = float(np.radians(DEFAULT_JOINT_ZERO_SIGMA_DEG))
    tcp_error_m: float = 0.0
    accuracy_class_m: float | None = None

    def __post_init__(self) -> None:
        for name in ("touch_sigma_m", "repeatability_sigma_m", "link_sigma_m", "joint_zero_sigma_rad", "tcp_error_m"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"robot error {name} must be a finite number >= 0, got {value}")
        if self.accuracy_class_m is not None and not (np.isfinite(self.accuracy_class_m) and self.accuracy_class_m > 0):
            raise InputError(f"robot error accuracy_class_m must be a finite number > 0, got {self.accuracy_class_m}")

    @classmethod
    def from_mm(cls, *, touch_sigma_mm: float = DEFAULT_TOUCH_SIGMA_MM, repeatability_sigma_mm: float = DEFAULT_REPEATABILITY_SIGMA_MM,
                absolute_accuracy: bool = False, link_sigma_mm: float = DEFAULT_LINK_SIGMA_MM,
                joint_zero_sigma_deg: float = DEFAULT_JOINT_ZERO_SIGMA_DEG, tcp_error_mm: float = 0.0) -> "RobotErrorModel":
        """The model from magnitudes in millimetres and degrees, as the CLI and the sweep state them.

        Raises
        ------
        ValueError
            A magnitude that is negative or not finite (named by its SI field).
        """
        return cls(touch_sigma_m=touch_sigma_mm * _MM, repeatability_sigma_m=repeatability_sigma_mm * _MM, absolute_accuracy=absolute_accuracy,
                   link_sigma_m=link_sigma_mm * _MM, joint_zero_sigma_rad=float(np.radians(joint_zero_sigma_deg)), tcp_error_m=tcp_error_mm * _MM)

    def as_mm(self) -> dict:
        """The magnitudes in millimetres and degrees, for reports: ``touch_sigma_mm``, ``repeatability_sigma_mm``,
        ``link_sigma_mm``, ``joint_zero_sigma_deg``, ``tcp_error_mm`` (15 significant digits, so that 0.05 mm reads 0.05)."""
        def show(value: float) -> float:
            return float(f"{value:.15g}")

        return {"touch_sigma_mm": show(self.touch_sigma_m / _MM), "repeatability_sigma_mm": show(self.repeatability_sigma_m / _MM),
                "link_sigma_mm": show(self.link_sigma_m / _MM), "joint_zero_sigma_deg": show(float(np.degrees(self.joint_zero_sigma_rad))),
                "tcp_error_mm": show(self.tcp_error_m / _MM)}

    def off(self) -> "RobotErrorModel":
        """No robot error at all."""
        return replace(self, touch_sigma_m=0.0, repeatability_sigma_m=0.0, absolute_accuracy=False, tcp_error_m=0.0)

    def only(self, source: str) -> "RobotErrorModel":
        """Just one source (``touch``, ``repeatability``, ``absolute_accuracy`` or ``tcp``) at this model's magnitude."""
        if source not in ROBOT_SOURCES:
            raise InputError(f"unknown robot error source {source!r}; expected one of {', '.join(ROBOT_SOURCES)}")
        off = self.off()
        return {
            "touch": replace(off, touch_sigma_m=self.touch_sigma_m),
            "repeatability": replace(off, repeatability_sigma_m=self.repeatability_sigma_m),
            "absolute_accuracy": replace(off, absolute_accuracy=True),
            "tcp": replace(off, tcp_error_m=self.tcp_error_m),
        }[source]

    @classmethod
    def of_arm(cls, kinematics: str, **magnitudes_mm) -> "RobotErrorModel":
        """An arm whose kinematics are ``"uncalibrated"`` or ``"calibrated"``: an arm of that state's class
        (``calib.arm_accuracy_m``: 0.30 or 0.11 mm per axis at the touches, from the literature), its kinematic errors of
        the default shape (``DEFAULT_LINK_SIGMA_MM`` on every joint origin, ``DEFAULT_JOINT_ZERO_SIGMA_DEG`` on every zero,
        a calibrated arm's scaled by ``calib.CALIBRATED_OVER_UNCALIBRATED``) scaled on each robot to its class
        (``accuracy_class_m``), with the other magnitudes as :meth:`from_mm` takes them."""
        import calib

        if kinematics not in calib.ARM_KINEMATICS:
            raise InputError(f"arm kinematics {kinematics!r}: expected one of {', '.join(calib.ARM_KINEMATICS)}")
        f = 1.0 if kinematics == "uncalibrated" else calib.CALIBRATED_OVER_UNCALIBRATED
        shape = cls.from_mm(absolute_accuracy=True, link_sigma_mm=DEFAULT_LINK_SIGMA_MM * f, joint_zero_sigma_deg=DEFAULT_JOINT_ZERO_SIGMA_DEG * f, **magnitudes_mm)
        return replace(shape, accuracy_class_m=calib.arm_accuracy_m(kinematics))

    @property
    def kinematics(self) -> str:
        """What a user of this arm would state (``calib.ARM_KINEMATICS``): ``"uncalibrated"`` with kinematic errors larger than a
        calibration leaves, else ``"calibrated"`` (an exact arm, the twin's default, is a calibrated arm idealised)."""
        import calib

        if self.absolute_accuracy and self.accuracy_class_m is not None:  # an arm of a class: the state whose class is nearest
            return min(calib.ARM_KINEMATICS, key=lambda k: abs(calib.arm_accuracy_m(k) - self.accuracy_class_m))
        calibrated_link_m = DEFAULT_LINK_SIGMA_MM * _MM * calib.CALIBRATED_OVER_UNCALIBRATED
        return "uncalibrated" if self.absolute_accuracy and self.link_sigma_m > calibrated_link_m * (1 + 1e-9) else "calibrated"

    @property
    def is_off(self) -> bool:
        """True if no source is on."""
        return self.touch_sigma_m == 0 and self.repeatability_sigma_m == 0 and not self.absolute_accuracy and self.tcp_error_m == 0


@dataclass(frozen=True, eq=False)
class PhysicalArm:
    """One real arm: the nominal model it reports with, and the model it really moves with.

    ``physical`` is ``nominal`` itself when the arm has neither kinematic nor TCP error.
    """

    nominal: Robot
    physical: Robot
    joint_origin_offsets_m: np.ndarray
    joint_zero_offsets_rad: np.ndarray
    tcp_offset_m: np.ndarray

    @property
    def exact(self) -> bool:
        return self.physical is self.nominal


def robot_streams(seed_sequence: np.random.SeedSequence) -> dict[str, np.random.Generator]:
    """One generator per source, so that turning a source on or off never changes another's draws.

    The children are derived from the sequence's spawn key, not with ``spawn()`` (which counts its calls):
    every call with the same sequence gives the same streams.
    """
    ss = seed_sequence
    return {name: np.random.default_rng(np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, 1000 + i), pool_size=ss.pool_size))
            for i, name in enumerate(ROBOT_SOURCES)}


#: The finite step (metres, radians) of :func:`kinematic_sigma_m`'s first-order propagation.
_KINEMATIC_STEP = 1e-5


def kinematic_sigma_m(robot: Robot, model: RobotErrorModel, joints_rad: np.ndarray) -> float:
    """Per-axis RMS (metres) of the TCP position error that ``model``'s kinematic errors (``link_sigma_m`` on every joint
    origin, ``joint_zero_sigma_rad`` on every zero, independent) make at ``joints_rad`` (K, 6), to first order: the
    derivatives of the TCP's position by each of the 4 x 6 parameters (finite steps of ``_KINEMATIC_STEP``), weighted by
    the parameters' variances, averaged over the K poses and the three axes."""
    joints = np.atleast_2d(np.asarray(joints_rad, float))
    n = len(robot.joint_names)

    def tcp(arm: Robot) -> np.ndarray:
        return np.array([arm.fk(q, "tcp", reference="base")[:3, 3] for q in joints])

    nominal = tcp(robot)
    total = 0.0
    for j in range(n):
        for axis in range(3):
            step = np.zeros((n, 3))
            step[j, axis] = _KINEMATIC_STEP
            total += model.link_sigma_m**2 * float(np.sum(((tcp(robot.perturbed(joint_origin_offsets_m=step)) - nominal) / _KINEMATIC_STEP) ** 2))
        zero = np.zeros(n)
        zero[j] = _KINEMATIC_STEP
        total += model.joint_zero_sigma_rad**2 * float(np.sum(((tcp(robot.perturbed(joint_zero_offsets_rad=zero)) - nominal) / _KINEMATIC_STEP) ** 2))
    return float(np.sqrt(total / (3 * len(joints))))


def make_arm(robot: Robot, model: RobotErrorModel, streams: dict[str, np.random.Generator], joints_rad: np.ndarray | None = None) -> PhysicalArm:
    """Draw one arm's fixed errors (kinematic deviations and TCP offset) from its streams.

    ``joints_rad`` (K, 6): the touches' joints, where an arm of a class (``model.accuracy_class_m``) has its class value;
    its draws are those of the model's magnitudes, scaled by the class over :func:`kinematic_sigma_m` there (the same
    normal draws, so that the arm's errors keep their direction whatever the class)."""
    n = len(robot.joint_names)
    origins, zeros = np.zeros((n, 3)), np.zeros(n)
    if model.absolute_accuracy:
        kin = streams["absolute_accuracy"]
        origins = kin.standard_normal((n, 3)) * model.link_sigma_m
        zeros = kin.standard_normal(n) * model.joint_zero_sigma_rad
        if model.accuracy_class_m is not None:
            if joints_rad is None:
                raise ValueError("an arm of a stated accuracy class needs the touches' joints, where the class holds")
            factor = model.accuracy_class_m / kinematic_sigma_m(robot, model, joints_rad)
            origins, zeros = origins * factor, zeros * factor
    direction = streams["tcp"].standard_normal(3)
    offset = direction / np.linalg.norm(direction) * model.tcp_error_m
    if not model.absolute_accuracy and model.tcp_error_m == 0:
        return PhysicalArm(robot, robot, origins, zeros, offset)
    physical = robot.perturbed(joint_origin_offsets_m=origins, joint_zero_offsets_rad=zeros, frame_offsets_m={"tcp": offset})
    return PhysicalArm(robot, physical, origins, zeros, offset)


@dataclass(frozen=True, eq=False)
class Touches:
    """reported_base : (V,3) metres, the TCP the controller reports (what goes to the points file).
    physical_base : (V,3) where the physical tip was.
    joints_rad : (V,6) the joint angles of each touch (what a teach pendant stores).
    """

    reported_base: np.ndarray
    physical_base: np.ndarray
    joints_rad: np.ndarray


def touch_with_errors(arm: PhysicalArm, joints_rad: np.ndarray, corners_base: np.ndarray, model: RobotErrorModel,
                      streams: dict[str, np.random.Generator]) -> Touches:
    """Touch each corner with the error model.

    joints_rad : (V,6) the nominal program's joints at each corner (the tip exactly on it, nominal arm);
    corners_base : (V,3) metres, the true corners in ``base``.
    """
    joints_rad = np.asarray(joints_rad, float)
    corners = np.asarray(corners_base, float)
    physical = corners + streams["touch"].standard_normal(corners.shape) * model.touch_sigma_m
    scatter = streams["repeatability"].standard_normal(corners.shape) * model.repeatability_sigma_m
    reported = np.empty_like(corners)
    joints = joints_rad.copy()
    nominal = arm.nominal
    for k, q in enumerate(joints_rad):
        # The physical tip is where the operator left it; the angles carry the repeatability scatter.
        goal = nominal.fk(q, "tcp", reference="base")
        goal[:3, 3] = physical[k] - scatter[k]
        if arm.exact:
            reported[k] = goal[:3, 3]
            res = nominal.ik(goal, frame="tcp", reference="base", q0_rad=q, max_restarts=0)
        else:
            res = arm.physical.ik(goal, frame="tcp", reference="base", q0_rad=q, max_restarts=0)
        if not res.converged:
            raise RuntimeError(f"touch {k + 1}: the perturbed arm cannot reach the corner (position error {res.position_error_m * 1e3:.4f} mm)")
        joints[k] = res.q_rad
        if not arm.exact:
            reported[k] = nominal.fk(res.q_rad, "tcp", reference="base")[:3, 3]
    return Touches(reported, physical, joints)


def replay_taught_points(arm: PhysicalArm, joints_rad: np.ndarray, repetitions: int, model: RobotErrorModel,
                         rng: np.random.Generator) -> np.ndarray:
    """(R, V, 3) metres: where the physical tip is when the program replays the taught joints R times."""
    taught = np.array([arm.physical.fk(q, "tcp", reference="base")[:3, 3] for q in np.asarray(joints_rad, float)])
    return taught[None] + rng.standard_normal((repetitions, *taught.shape)) * model.repeatability_sigma_m


def absolute_error_rms_mm(arm: PhysicalArm, joints_rad: np.ndarray) -> float:
    """RMS distance (mm) between the reported and the physical TCP over the given joint angles."""
    d = [arm.physical.fk(q, "tcp", reference="base")[:3, 3] - arm.nominal.fk(q, "tcp", reference="base")[:3, 3] for q in np.asarray(joints_rad, float)]
    return float(np.sqrt(np.mean(np.sum(np.square(d), axis=1))) * 1e3)
