"""OpenCV's hand-eye solvers for the forearm camera, with this cell's frames named and its conventions checked.

The camera rides the arm's forearm (``link_3``, moved by J1-J3 only), which OpenCV's eye-in-hand calibration calls
the *gripper*; the *target* is a ChArUco board fixed in the cell. From ``N`` arm poses we know

- ``base_from_mount[i]``: forward kinematics of the reported joints, mount (``link_3``) frame to robot base frame;
- ``camera_from_board[i]``: from solvePnP on the image, board frame to camera optical frame (x right, y down,
  z forward);

and two fixed unknowns: ``X = mount_from_camera`` (the hand-eye transform) and ``Z = base_from_board`` (where the
board stands). Every pose closes the loop ``base_from_mount[i] @ X @ camera_from_board[i] = Z``.

AX=XB (``cv2.calibrateHandEye``; TSAI, PARK, HORAUD, ANDREFF, DANIILIDIS)
    eliminates ``Z`` by pairing poses: with ``A = inv(base_from_mount[i]) @ base_from_mount[j]`` (``mount_i_from_mount_j``)
    and ``B = camera_from_board[i] @ inv(camera_from_board[j])`` (``camera_i_from_camera_j``), ``A X = X B``. It gives
    ``X`` only; :func:`solve_hand_eye` then recovers ``Z`` as the mean over the poses of
    ``base_from_mount[i] @ X @ camera_from_board[i]`` (rotation: chordal mean, the SVD projection of the summed
    rotations onto SO(3); translation: arithmetic mean) and reports the poses' spread about it.
AX=ZB, robot-world/hand-eye (``cv2.calibrateRobotWorldHandEye``; SHAH, LI)
    solves ``X`` and ``Z`` together from the poses themselves, not their differences.

OpenCV's names, mapped to ours (each checked by ``tests/test_handeye.py`` on exact synthetic data, where passing the
inverse instead fails by far more than 1 mm or 0.1 deg). OpenCV's ``a2b`` is the transform taking a point from
frame ``a`` to frame ``b``, our ``b_from_a``:

=========================  ==============================  ========================================
OpenCV argument            meaning                         here
=========================  ==============================  ========================================
``R/t_gripper2base``       gripper -> base                 ``base_from_mount``
``R/t_target2cam``         target -> camera                ``camera_from_board``
``R/t_cam2gripper`` (out)  camera -> gripper               ``mount_from_camera``
``R/t_world2cam``          world (the board) -> camera     ``camera_from_board``
``R/t_base2gripper``       base -> gripper                 ``inv(base_from_mount)`` = ``mount_from_base``
``R/t_base2world`` (out)   base -> world                   ``inv(base_from_board)`` = ``board_from_base``
``R/t_gripper2cam`` (out)  gripper -> camera               ``inv(mount_from_camera)`` = ``camera_from_mount``
=========================  ==============================  ========================================

Note that the two functions take the robot's poses in opposite directions (``gripper2base`` against
``base2gripper``) and return the hand-eye transform in opposite directions (``cam2gripper`` against
``gripper2cam``).

Two pitfalls of the Python bindings, both avoided here:

- ``method`` must be passed by keyword. Passed as the fifth positional argument it lands in the output array
  ``R_cam2gripper`` and the default (TSAI) runs instead, so every "method" gives the same answer (OpenCV issue
  #27625; the documentation note of pull request #28074).
- Inputs must be float64. ``CV_32F`` rotation vectors go through ``Rodrigues`` without a cast to ``CV_64F`` and the
  solvers then compute wrong results (OpenCV issue #25421). Every array is converted to float64 here, and the
  rotations are passed as (3, 3) matrices, the translations as (3, 1) columns.

A motion set whose relative rotations are all about parallel axes (or hardly rotate at all) leaves AX=XB
unobservable (OpenCV's documentation: at least two motions with non-parallel rotation axes); such input is refused
with :class:`calib.InputError` before any solver runs (see :func:`motion_spread`).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import cv2
import numpy as np

from calib import CalibrationError, InputError, invert_transform

__all__ = [
    "HAND_EYE_METHODS",
    "ROBOT_WORLD_METHODS",
    "METHODS",
    "MIN_POSES",
    "ROTATION_ATOL",
    "DEFAULT_MIN_ROTATION_RAD",
    "DEFAULT_MIN_AXIS_SPREAD_RAD",
    "TSAI_MIN_PAIR_ROTATION_RAD",
    "TSAI_MIN_PAIRS",
    "HandEyeError",
    "MotionSpread",
    "HandEyeResult",
    "HandEyeFailure",
    "motion_spread",
    "solve_hand_eye",
    "solve_all",
]

HAND_EYE_METHODS: Mapping[str, int] = MappingProxyType({
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
})
"""The AX=XB methods of ``cv2.calibrateHandEye``, by lower-case name."""

ROBOT_WORLD_METHODS: Mapping[str, int] = MappingProxyType({
    "shah": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
    "li": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI,
})
"""The AX=ZB methods of ``cv2.calibrateRobotWorldHandEye``, by lower-case name."""

METHODS: tuple[str, ...] = (*HAND_EYE_METHODS, *ROBOT_WORLD_METHODS)
"""Every method name, AX=XB first, in the order :func:`solve_all` runs them."""

MIN_POSES = 3
"""Fewest arm poses accepted: two motions with non-parallel rotation axes need three poses."""

ROTATION_ATOL = 1e-6
"""Largest element of ``|R^T R - I|`` (and of ``|det R - 1|``) accepted for an input or output rotation."""

DEFAULT_MIN_ROTATION_RAD = float(np.deg2rad(1.0))
"""Relative rotations smaller than this (radians) carry no usable axis and are left out of the axis spread."""

DEFAULT_MIN_AXIS_SPREAD_RAD = float(np.deg2rad(2.0))
"""Smallest axis spread (radians, see :func:`motion_spread`) accepted before AX=XB counts as unobservable."""

TSAI_MIN_PAIR_ROTATION_RAD = float(2.0 * np.arcsin(0.15))
"""OpenCV's TSAI leaves out every pose pair whose relative rotation ``theta`` has ``2 sin(theta / 2) < 0.3`` (theta
below 17.2 deg) and, with fewer than ``TSAI_MIN_PAIRS`` pairs left, logs "Hand-eye calibration failed! Not enough
informative motions--include larger rotations." and returns a transform it did not solve, without raising. Measured
with OpenCV 4.14.0 on exact synthetic data (three poses turned by theta about x and about y): it returned the identity
at 17.0 deg and solved to round-off at 17.5 deg. :func:`solve_all` reports TSAI as failed on such poses."""

TSAI_MIN_PAIRS = 2
"""Pairs TSAI needs after leaving out the small rotations (see ``TSAI_MIN_PAIR_ROTATION_RAD``)."""

_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


class HandEyeError(CalibrationError):
    """An OpenCV hand-eye solver failed (raised ``cv2.error``) or returned a non-finite or non-rigid transform."""


@dataclass(frozen=True)
class MotionSpread:
    """How well a set of arm poses excites AX=XB: the relative rotations between every pair of poses.

    Attributes
    ----------
    n_pairs : int
        Pose pairs ``i < j`` examined, ``N (N - 1) / 2``.
    n_rotating_pairs : int
        Pairs whose relative rotation of the mount is at least ``min_rotation_rad``; only these enter
        ``axis_spread_rad``.
    max_rotation_rad : float, radians
        Largest relative rotation angle of the mount over all pairs.
    axis_spread_rad : float, radians
        Spread of the rotating pairs' axes, in the mount frame: ``2 atan(sqrt(l2 / l1))`` with ``l1 >= l2`` the two
        largest eigenvalues of the mean of ``a a^T`` over the unit axes ``a`` (sign-free). Two equally represented
        axes at angle ``theta`` give ``theta``; axes that are all parallel give 0. 0 as well when no pair rotates.
    rotation_angle_mismatch_rad : float, radians
        Largest ``|angle(A_ij) - angle(B_ij)|`` over all pairs, the arm's relative rotation against the camera's.
        AX=XB makes the two equal, so a large value means the poses and images are not paired; it does *not*
        reveal an inverted transform (a rotation and its inverse, or its conjugate, share their angle).
    n_tsai_pairs : int
        Pairs that OpenCV's TSAI keeps: both relative rotations at least ``TSAI_MIN_PAIR_ROTATION_RAD``.
    """

    n_pairs: int
    n_rotating_pairs: int
    max_rotation_rad: float
    axis_spread_rad: float
    rotation_angle_mismatch_rad: float
    n_tsai_pairs: int = 0


@dataclass(frozen=True)
class HandEyeResult:
    """One OpenCV method's answer on a set of poses.

    Attributes
    ----------
    method : str
        Lower-case method name, a key of :data:`HAND_EYE_METHODS` or :data:`ROBOT_WORLD_METHODS`.
    problem : str
        ``"AX=XB"`` (``cv2.calibrateHandEye``) or ``"AX=ZB"`` (``cv2.calibrateRobotWorldHandEye``).
    mount_from_camera : (4, 4) float array, metres
        Camera optical frame (x right, y down, z forward) to mount (``link_3``) frame: OpenCV's ``cam2gripper``.
    base_from_board : (4, 4) float array, metres
        Board frame to robot base frame. AX=ZB: the solver's own. AX=XB: the mean over the poses of
        ``base_from_mount[i] @ mount_from_camera @ camera_from_board[i]`` (chordal mean rotation, mean translation).
    board_spread_rad : float, radians
        RMS over the poses of the rotation angle between each pose's ``base_from_board`` estimate (as above) and
        ``base_from_board``: 0 on exact data, and a measure of how well the poses close the loop.
    board_spread_m : float, metres
        RMS over the poses of the distance between each pose's estimated board origin and ``base_from_board``'s.
    board_max_deviation_rad : float, radians
        Largest of the per-pose rotation deviations behind ``board_spread_rad``.
    board_max_deviation_m : float, metres
        Largest of the per-pose translation deviations behind ``board_spread_m``.
    motion : MotionSpread
        The excitation of the poses (:func:`motion_spread`), the same for every method.
    """

    method: str
    problem: str
    mount_from_camera: np.ndarray
    base_from_board: np.ndarray
    board_spread_rad: float
    board_spread_m: float
    board_max_deviation_rad: float
    board_max_deviation_m: float
    motion: MotionSpread


@dataclass(frozen=True)
class HandEyeFailure:
    """A method that failed in :func:`solve_all`, kept in its report rather than hidden.

    Attributes
    ----------
    method : str
        Lower-case method name.
    problem : str
        ``"AX=XB"`` or ``"AX=ZB"``.
    message : str
        Why it failed: OpenCV's ``cv2.error`` text, or what was wrong with the transform it returned.
    """

    method: str
    problem: str
    message: str


def _problem_of(method: str) -> str:
    return "AX=XB" if method in HAND_EYE_METHODS else "AX=ZB"


def _angles_rad(rotations: np.ndarray) -> np.ndarray:
    """Rotation angles (radians, in [0, pi]) of a (K, 3, 3) stack, from atan2(|skew|/2, (trace-1)/2)."""
    skew = np.stack([rotations[:, 2, 1] - rotations[:, 1, 2],
                     rotations[:, 0, 2] - rotations[:, 2, 0],
                     rotations[:, 1, 0] - rotations[:, 0, 1]], axis=-1)
    return np.arctan2(np.linalg.norm(skew, axis=-1) / 2.0, (np.trace(rotations, axis1=1, axis2=2) - 1.0) / 2.0)


def _rotation_defect(rotations: np.ndarray) -> np.ndarray:
    """Per rotation of a (K, 3, 3) stack: max(|R^T R - I|, |det R - 1|)."""
    gram = np.swapaxes(rotations, 1, 2) @ rotations
    return np.maximum(np.abs(gram - np.eye(3)).max(axis=(1, 2)), np.abs(np.linalg.det(rotations) - 1.0))


def _as_transforms(name: str, value: object) -> np.ndarray:
    """``value`` as a float64 (N, 4, 4) stack of finite rigid transforms, or :class:`calib.InputError`."""
    try:
        array = np.array(value, dtype=np.float64)  # a copy: float32 input becomes float64 here (OpenCV #25421)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} is not a numeric array ({exc}); expected an (N, 4, 4) stack of transforms") from None
    if array.ndim != 3 or array.shape[1:] != (4, 4):
        raise InputError(f"{name} has shape {array.shape}; expected (N, 4, 4) homogeneous transforms")
    if not np.isfinite(array).all():
        bad = np.flatnonzero(~np.isfinite(array).all(axis=(1, 2)))
        raise InputError(f"{name} has non-finite values in pose(s) {bad.tolist()}; expected finite transforms")
    last_row_err = np.abs(array[:, 3, :] - _LAST_ROW).max(axis=1)
    if (last_row_err > ROTATION_ATOL).any():
        bad = np.flatnonzero(last_row_err > ROTATION_ATOL)
        raise InputError(f"{name} pose(s) {bad.tolist()} have a last row other than [0, 0, 0, 1]; expected rigid transforms")
    defect = _rotation_defect(array[:, :3, :3])
    if (defect > ROTATION_ATOL).any():
        bad = np.flatnonzero(defect > ROTATION_ATOL)
        raise InputError(f"{name} pose(s) {bad.tolist()} have a rotation block that is not orthonormal with det +1 "
                         f"(worst |R^T R - I| or |det R - 1| = {defect.max():.3g}); expected rotations within {ROTATION_ATOL:g}")
    return array


def _validated(base_from_mount: object, camera_from_board: object) -> tuple[np.ndarray, np.ndarray]:
    base_from_mount = _as_transforms("base_from_mount", base_from_mount)
    camera_from_board = _as_transforms("camera_from_board", camera_from_board)
    if len(base_from_mount) != len(camera_from_board):
        raise InputError(f"base_from_mount has {len(base_from_mount)} poses but camera_from_board has "
                         f"{len(camera_from_board)}; expected one image per arm pose")
    if len(base_from_mount) < MIN_POSES:
        raise InputError(f"{len(base_from_mount)} poses given; hand-eye calibration needs at least {MIN_POSES} "
                         "(two motions with non-parallel rotation axes)")
    return base_from_mount, camera_from_board


def _motion_spread(base_from_mount: np.ndarray, camera_from_board: np.ndarray, min_rotation_rad: float) -> MotionSpread:
    i, j = np.triu_indices(len(base_from_mount), k=1)
    rot_base_mount = base_from_mount[:, :3, :3]
    rot_camera_board = camera_from_board[:, :3, :3]
    # A_ij = mount_i_from_mount_j, rotation part; B_ij = camera_i_from_camera_j, rotation part.
    mount_i_from_mount_j = np.swapaxes(rot_base_mount[i], 1, 2) @ rot_base_mount[j]
    camera_i_from_camera_j = rot_camera_board[i] @ np.swapaxes(rot_camera_board[j], 1, 2)
    angles = _angles_rad(mount_i_from_mount_j)
    mismatch = float(np.abs(angles - _angles_rad(camera_i_from_camera_j)).max())
    rotating = angles >= min_rotation_rad
    spread = 0.0
    if rotating.any():
        rot = mount_i_from_mount_j[rotating]
        cos = np.cos(angles[rotating])[:, None, None]
        # R = cos I + sin [a]x + (1 - cos) a a^T, so the symmetric part gives a a^T without the axis' sign, even near pi.
        axis_outer = ((rot + np.swapaxes(rot, 1, 2)) / 2.0 - cos * np.eye(3)) / (1.0 - cos)
        eig = np.linalg.eigvalsh(axis_outer.mean(axis=0))  # ascending
        spread = float(2.0 * np.arctan(np.sqrt(max(eig[1], 0.0) / eig[2])))
    tsai = int(np.count_nonzero((angles >= TSAI_MIN_PAIR_ROTATION_RAD) & (_angles_rad(camera_i_from_camera_j) >= TSAI_MIN_PAIR_ROTATION_RAD)))
    return MotionSpread(n_pairs=len(angles), n_rotating_pairs=int(rotating.sum()), max_rotation_rad=float(angles.max()),
                        axis_spread_rad=spread, rotation_angle_mismatch_rad=mismatch, n_tsai_pairs=tsai)


def _check_motion(motion: MotionSpread, *, min_rotation_rad: float, min_axis_spread_rad: float) -> None:
    if motion.n_rotating_pairs == 0:
        raise InputError(f"the arm poses hardly rotate the mount (largest relative rotation "
                         f"{np.rad2deg(motion.max_rotation_rad):.3g} deg, below {np.rad2deg(min_rotation_rad):.3g} deg): "
                         "AX=XB is unobservable; expected poses rotating the mount about two non-parallel axes")
    if motion.axis_spread_rad < min_axis_spread_rad:
        raise InputError(f"the arm poses rotate the mount about parallel axes only (axis spread "
                         f"{np.rad2deg(motion.axis_spread_rad):.3g} deg, below {np.rad2deg(min_axis_spread_rad):.3g} deg): "
                         "AX=XB is unobservable; expected rotations about at least two non-parallel axes")


def motion_spread(base_from_mount: np.ndarray, camera_from_board: np.ndarray, *,
                  min_rotation_rad: float = DEFAULT_MIN_ROTATION_RAD) -> MotionSpread:
    """How well the poses excite AX=XB: relative rotation angles and the spread of their axes over all pose pairs.

    Parameters
    ----------
    base_from_mount : (N, 4, 4) float array, metres
        Mount (``link_3``) frame to robot base frame at each arm pose (forward kinematics).
    camera_from_board : (N, 4, 4) float array, metres
        Board frame to camera optical frame (x right, y down, z forward) at each pose (solvePnP).
    min_rotation_rad : float, radians, keyword-only
        Pairs rotating less than this are left out of the axis spread (their axis is ill-defined).

    Returns
    -------
    MotionSpread
        Pair count, largest relative rotation, axis spread (radians, mount frame) and the arm-camera angle mismatch.

    Raises
    ------
    calib.InputError
        If the arrays are not (N, 4, 4) finite rigid transforms with the same N >= 3.
    """
    base_from_mount, camera_from_board = _validated(base_from_mount, camera_from_board)
    return _motion_spread(base_from_mount, camera_from_board, min_rotation_rad)


def _rt_lists(target_from_source: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Contiguous float64 (3, 3) rotations and (3, 1) translations, the shapes OpenCV documents."""
    rotations = [np.ascontiguousarray(m[:3, :3], dtype=np.float64) for m in target_from_source]
    translations = [np.ascontiguousarray(m[:3, 3:4], dtype=np.float64) for m in target_from_source]
    return rotations, translations


def _transform_from_cv(method: str, what: str, rotation: object, translation: object) -> np.ndarray:
    """A (4, 4) transform from OpenCV's output, or :class:`HandEyeError` if it is missing, non-finite or not rigid."""
    rotation = None if rotation is None else np.asarray(rotation, dtype=np.float64)
    translation = None if translation is None else np.asarray(translation, dtype=np.float64).reshape(-1)
    if rotation is None or translation is None or rotation.shape != (3, 3) or translation.shape != (3,):
        raise HandEyeError(f"{method}: OpenCV returned no usable {what} (rotation {None if rotation is None else rotation.shape}, "
                           f"translation {None if translation is None else translation.shape})")
    if not (np.isfinite(rotation).all() and np.isfinite(translation).all()):
        raise HandEyeError(f"{method}: OpenCV returned a non-finite {what}")
    defect = float(_rotation_defect(rotation[None])[0])
    if defect > ROTATION_ATOL:
        raise HandEyeError(f"{method}: OpenCV returned a {what} whose rotation is not orthonormal "
                           f"(|R^T R - I| or |det R - 1| = {defect:.3g} > {ROTATION_ATOL:g})")
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def _chordal_mean(rotations: np.ndarray) -> np.ndarray:
    """The rotation nearest (Frobenius) to the mean of a (K, 3, 3) stack: SVD projection onto SO(3)."""
    u, _, vt = np.linalg.svd(rotations.sum(axis=0))
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def _solve_validated(base_from_mount: np.ndarray, camera_from_board: np.ndarray, method: str, motion: MotionSpread) -> HandEyeResult:
    if method == "tsai" and motion.n_tsai_pairs < TSAI_MIN_PAIRS:
        raise HandEyeError(f"tsai: only {motion.n_tsai_pairs} pose pair(s) rotate by {np.rad2deg(TSAI_MIN_PAIR_ROTATION_RAD):.1f} deg or more; "
                           f"OpenCV's TSAI leaves the others out and needs {TSAI_MIN_PAIRS} (it would log 'Not enough informative motions' "
                           "and return a transform it did not solve)")
    if method in HAND_EYE_METHODS:
        r_gripper2base, t_gripper2base = _rt_lists(base_from_mount)
        r_target2cam, t_target2cam = _rt_lists(camera_from_board)
        try:
            r_cam2gripper, t_cam2gripper = cv2.calibrateHandEye(
                r_gripper2base, t_gripper2base, r_target2cam, t_target2cam, method=HAND_EYE_METHODS[method])
        except cv2.error as exc:
            raise HandEyeError(f"{method}: cv2.calibrateHandEye failed: {str(exc).strip()}") from exc
        mount_from_camera = _transform_from_cv(method, "cam2gripper", r_cam2gripper, t_cam2gripper)
        per_pose = base_from_mount @ mount_from_camera @ camera_from_board
        base_from_board = np.eye(4)
        base_from_board[:3, :3] = _chordal_mean(per_pose[:, :3, :3])
        base_from_board[:3, 3] = per_pose[:, :3, 3].mean(axis=0)
    else:
        r_world2cam, t_world2cam = _rt_lists(camera_from_board)
        r_base2gripper, t_base2gripper = _rt_lists(invert_transform(base_from_mount))
        try:
            r_base2world, t_base2world, r_gripper2cam, t_gripper2cam = cv2.calibrateRobotWorldHandEye(
                r_world2cam, t_world2cam, r_base2gripper, t_base2gripper, method=ROBOT_WORLD_METHODS[method])
        except cv2.error as exc:
            raise HandEyeError(f"{method}: cv2.calibrateRobotWorldHandEye failed: {str(exc).strip()}") from exc
        board_from_base = _transform_from_cv(method, "base2world", r_base2world, t_base2world)
        camera_from_mount = _transform_from_cv(method, "gripper2cam", r_gripper2cam, t_gripper2cam)
        base_from_board = invert_transform(board_from_base[None])[0]
        mount_from_camera = invert_transform(camera_from_mount[None])[0]
        per_pose = base_from_mount @ mount_from_camera @ camera_from_board
    deviation_rad = _angles_rad(base_from_board[:3, :3].T @ per_pose[:, :3, :3])
    deviation_m = np.linalg.norm(per_pose[:, :3, 3] - base_from_board[:3, 3], axis=1)
    return HandEyeResult(
        method=method, problem=_problem_of(method), mount_from_camera=mount_from_camera, base_from_board=base_from_board,
        board_spread_rad=float(np.sqrt(np.mean(deviation_rad ** 2))), board_spread_m=float(np.sqrt(np.mean(deviation_m ** 2))),
        board_max_deviation_rad=float(deviation_rad.max()), board_max_deviation_m=float(deviation_m.max()), motion=motion)


def _prepare(base_from_mount: object, camera_from_board: object, *, min_rotation_rad: float,
             min_axis_spread_rad: float) -> tuple[np.ndarray, np.ndarray, MotionSpread]:
    base_from_mount, camera_from_board = _validated(base_from_mount, camera_from_board)
    motion = _motion_spread(base_from_mount, camera_from_board, min_rotation_rad)
    _check_motion(motion, min_rotation_rad=min_rotation_rad, min_axis_spread_rad=min_axis_spread_rad)
    return base_from_mount, camera_from_board, motion


def _check_method(method: object) -> str:
    if not isinstance(method, str) or method.lower() not in METHODS:
        raise InputError(f"unknown hand-eye method {method!r}; expected one of {', '.join(METHODS)}")
    return method.lower()


def solve_hand_eye(base_from_mount: np.ndarray, camera_from_board: np.ndarray, method: str, *,
                   min_rotation_rad: float = DEFAULT_MIN_ROTATION_RAD,
                   min_axis_spread_rad: float = DEFAULT_MIN_AXIS_SPREAD_RAD) -> HandEyeResult:
    """Hand-eye calibration of the forearm camera with one OpenCV method.

    Parameters
    ----------
    base_from_mount : (N, 4, 4) float array, metres
        Mount (``link_3``) frame to robot base frame at each arm pose: forward kinematics of the reported joints
        (OpenCV's ``gripper2base``). Any float dtype; converted to float64.
    camera_from_board : (N, 4, 4) float array, metres
        Board frame to camera optical frame (x right, y down, z forward) at the same poses, from solvePnP (OpenCV's
        ``target2cam`` / ``world2cam``). Any float dtype; converted to float64.
    method : str
        One of :data:`METHODS` (case-insensitive): an AX=XB method of :data:`HAND_EYE_METHODS` or an AX=ZB method of
        :data:`ROBOT_WORLD_METHODS`.
    min_rotation_rad : float, radians, keyword-only
        Pose pairs rotating the mount less than this carry no axis; if no pair reaches it the input is refused.
    min_axis_spread_rad : float, radians, keyword-only
        Smallest spread of the relative rotation axes (:attr:`MotionSpread.axis_spread_rad`) accepted.

    Returns
    -------
    HandEyeResult
        ``mount_from_camera`` and ``base_from_board`` (4, 4, metres), the poses' spread about ``base_from_board``
        and the motion's excitation.

    Raises
    ------
    calib.InputError
        If an array is not an (N, 4, 4) stack of finite rigid transforms (rotation orthonormal with det +1 within
        :data:`ROTATION_ATOL`), the two N differ, N < :data:`MIN_POSES`, the method is unknown, or the motions are
        degenerate (no rotation, or all about parallel axes), which leaves AX=XB unobservable.
    HandEyeError
        If OpenCV raises ``cv2.error`` or returns a non-finite or non-rigid transform.
    """
    method = _check_method(method)
    base_from_mount, camera_from_board, motion = _prepare(
        base_from_mount, camera_from_board, min_rotation_rad=min_rotation_rad, min_axis_spread_rad=min_axis_spread_rad)
    return _solve_validated(base_from_mount, camera_from_board, method, motion)


def solve_all(base_from_mount: np.ndarray, camera_from_board: np.ndarray, *,
              methods: tuple[str, ...] = METHODS,
              min_rotation_rad: float = DEFAULT_MIN_ROTATION_RAD,
              min_axis_spread_rad: float = DEFAULT_MIN_AXIS_SPREAD_RAD) -> dict[str, HandEyeResult | HandEyeFailure]:
    """Every OpenCV hand-eye method on the same poses; a method that fails is reported, not dropped.

    Parameters
    ----------
    base_from_mount : (N, 4, 4) float array, metres
        Mount (``link_3``) frame to robot base frame at each arm pose (see :func:`solve_hand_eye`).
    camera_from_board : (N, 4, 4) float array, metres
        Board frame to camera optical frame (x right, y down, z forward) at the same poses.
    methods : tuple of str, keyword-only
        The methods to run, in order; all of :data:`METHODS` by default.
    min_rotation_rad : float, radians, keyword-only
        As in :func:`solve_hand_eye`.
    min_axis_spread_rad : float, radians, keyword-only
        As in :func:`solve_hand_eye`.

    Returns
    -------
    dict of str to HandEyeResult or HandEyeFailure
        Keyed by method name in the order run. A :class:`HandEyeFailure` carries the :class:`HandEyeError` message
        of a method whose OpenCV call raised ``cv2.error`` or returned an unusable transform.

    Raises
    ------
    calib.InputError
        For the input problems :func:`solve_hand_eye` refuses (checked once, before any method runs), or an unknown
        method name. Any other exception (a programming error) propagates.
    """
    names = [_check_method(m) for m in methods]
    base_from_mount, camera_from_board, motion = _prepare(
        base_from_mount, camera_from_board, min_rotation_rad=min_rotation_rad, min_axis_spread_rad=min_axis_spread_rad)
    out: dict[str, HandEyeResult | HandEyeFailure] = {}
    for name in names:
        try:
            out[name] = _solve_validated(base_from_mount, camera_from_board, name, motion)
        except HandEyeError as exc:
            out[name] = HandEyeFailure(method=name, problem=_problem_of(name), message=str(exc))
    return out
