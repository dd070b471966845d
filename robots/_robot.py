"""The ``Robot`` class: forward kinematics, Jacobians and IK through pinocchio."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from robots._descriptions import PACKAGED_URDFS
from robots._errors import IKError
from robots._ik import IKResult, solve_ik
from robots._kinematics import N_JOINTS
from robots._zoo import ZOO_ARMS, TorchTool, align_tool_roll, generated_urdf_path, source_urdf_path

__all__ = ["Robot", "available_robots", "load_robot"]

_PACKAGE_DIR = Path(__file__).resolve().parent

# A target's rotation block must be orthonormal to this (max |R^T R - I|).
ROTATION_ORTHONORMALITY_ATOL = 1e-9
# q0_rad may lie outside the joint limits by this much (rounding), radians.
JOINT_LIMIT_ATOL_RAD = 1e-9
# Fixed seed of the generator used for IK restarts when none is passed.
IK_DEFAULT_SEED = 20240611
IK_DEFAULT_MAX_RESTARTS = 50


@dataclass(frozen=True)
class _RobotSpec:
    urdf_relative_path: str
    ready_rad: tuple[float, ...]
    camera_link: str
    description: str
    allowed_self_contacts: tuple[tuple[str, str], ...] = ()


_ROBOTS: dict[str, _RobotSpec] = {
    # ready: forearm horizontal, wrist bent down (J5 = -90 deg): tool0 z points
    # straight down in front of the robot, away from every singularity.
    "lrmate200id": _RobotSpec(
        urdf_relative_path=PACKAGED_URDFS["lrmate200id"],
        ready_rad=(0.0, 0.0, 0.0, 0.0, -math.pi / 2, 0.0),
        camera_link="link_3",
        description="FANUC LR Mate 200iD (ROS-Industrial kinematics, hand-written primitive geometry)",
        # The hand-written upper-arm box and forearm tube overlap near the elbow once joint_3 < 0
        # (2.6 mm at the default capture pose); the real castings do not.
        allowed_self_contacts=(("link_2", "link_4"),),
    ),
}


def available_robots() -> tuple[str, ...]:
    """Names accepted by :func:`load_robot`, sorted: the LR Mate and the zoo's arms (``robots._zoo``).

    Returns
    -------
    tuple of str
        Sorted robot names, e.g. ``("lrmate200id", "ur10", "ur3", "ur5")``.
    """
    return tuple(sorted({*_ROBOTS, *ZOO_ARMS}))


def load_robot(name: str, *, tool: TorchTool | None = None) -> Robot:
    """Load a robot description: the LR Mate shipped here, or an arm of the zoo.

    A zoo arm's URDF is generated from the installed ``example-robot-data``
    package's (its kinematics verbatim, primitive geometry, the twin's camera
    and tool added; see ``robots._zoo``) and cached on disk.

    Parameters
    ----------
    name : str
        One of :func:`available_robots`.
    tool : robots._zoo.TorchTool, optional
        A zoo arm with another pointer than its default one (the LR Mate's
        torch is part of its hand-written URDF).

    Returns
    -------
    Robot
        A new object, with its own pinocchio model and data.

    Raises
    ------
    ValueError
        If ``name`` is not a known robot, or a tool is given for the LR Mate.
    FileNotFoundError
        If a zoo arm's package URDF is not installed (the message says where it looked).
    """
    spec = _ROBOTS.get(name)
    if spec is not None:
        if tool is not None:
            raise ValueError(f"robot {name!r} has its tool in its own URDF; only zoo arms take tool=")
        urdf_path = _PACKAGE_DIR / spec.urdf_relative_path
        return Robot(
            name=name,
            urdf_path=urdf_path,
            ready_rad=np.array(spec.ready_rad),
            source_urdf_path=urdf_path,
            camera_link=spec.camera_link,
            description=spec.description,
            allowed_self_contacts=spec.allowed_self_contacts,
        )
    arm = ZOO_ARMS.get(name)
    if arm is None:
        raise ValueError(
            f"unknown robot {name!r}; available robots: {', '.join(available_robots())}"
        )
    robot = Robot(
        name=name,
        urdf_path=generated_urdf_path(name, tool=tool),
        ready_rad=np.radians(arm.ready_deg),
        source_urdf_path=source_urdf_path(name),
        camera_link=arm.camera_link,
        description=f"{arm.description} (example-robot-data kinematics, generated primitive geometry)",
    )
    # The listed ready angles, with the tool's roll as the touching program holds it.
    ready = align_tool_roll(lambda q: robot.fk(q, "tcp", reference=robot.root_frame), robot.ready_rad)
    robot.ready_rad = _read_only(robot._check_q(np.clip(ready, robot.lower_rad, robot.upper_rad), name="ready_rad"))
    return robot


def _read_only(array: ArrayLike) -> NDArray[np.float64]:
    copy = np.array(array, dtype=np.float64)
    copy.setflags(write=False)
    return copy


def _skew(vector: NDArray[np.float64]) -> NDArray[np.float64]:
    """(3,) -> (3, 3) cross-product matrix, ``_skew(a) @ b == cross(a, b)``."""
    x, y, z = vector
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


class Robot:
    """A serial arm loaded from a URDF, with kinematics through pinocchio.

    All joint angles are URDF angles in radians (see :mod:`robots` for the
    FANUC controller convention). All lengths are metres. Frames are named by
    URDF link name; ``base_link`` is the URDF root (pinocchio's world).

    The object keeps one pinocchio ``Data`` as a workspace, so one ``Robot``
    must not be used from several threads at once; load one per thread.

    Parameters
    ----------
    name : str
        Robot name, e.g. ``"lrmate200id"``.
    urdf_path : pathlib.Path
        The URDF to load. Only primitive geometry is used, so no mesh
        directories are needed.
    ready_rad : (6,) float array, radians, optional
        Default IK start; the middle of the joint ranges if omitted.
    source_urdf_path : pathlib.Path, optional
        Where the kinematics come from (a zoo arm: the package's own URDF,
        with meshes); ``urdf_path`` if omitted.
    camera_link : str, optional
        The link that carries the camera bracket (the link before the wrist).
    description : str, optional
    allowed_self_contacts : tuple of (str, str), optional
        Pairs of links whose primitive shapes may overlap although they are
        not neighbours (simplified geometry); self-collision checks skip them.

    Attributes
    ----------
    name : str
    urdf_path : pathlib.Path
    joint_names : tuple of str
        The actuated joints, base to tip.
    lower_rad, upper_rad : (6,) float arrays, radians, read-only
        Joint position limits from the URDF.
    velocity_limit_rad_s : (6,) float array, rad/s, read-only
        Joint velocity limits from the URDF.
    frame_names : tuple of str
        Every URDF link name, in tree order starting with the root.
    ready_rad : (6,) float array, radians, read-only
        The default IK start.
    model : pinocchio.Model
        The kinematic model (treat it as read-only).
    root_frame : str
        The URDF root link, pinocchio's world and the twin's world frame.
    source_urdf_path : pathlib.Path
    camera_link : str or None
    description : str
    allowed_self_contacts : frozenset of frozenset of str
    """

    def __init__(
        self,
        *,
        name: str,
        urdf_path: Path,
        ready_rad: ArrayLike | None = None,
        source_urdf_path: Path | None = None,
        camera_link: str | None = None,
        description: str = "",
        allowed_self_contacts: tuple[tuple[str, str], ...] = (),
    ) -> None:
        self.name = name
        self.urdf_path = Path(urdf_path)
        self.source_urdf_path = Path(source_urdf_path) if source_urdf_path is not None else self.urdf_path
        self.camera_link = camera_link
        self.description = description
        self.allowed_self_contacts = frozenset(frozenset(pair) for pair in allowed_self_contacts)
        if not self.urdf_path.is_file():
            raise FileNotFoundError(f"URDF of robot {name!r} not found at {self.urdf_path}")
        self.model = pin.buildModelFromUrdf(str(self.urdf_path))
        self._data = self.model.createData()
        if self.model.nq != N_JOINTS or self.model.nv != N_JOINTS:
            raise ValueError(
                f"{self.urdf_path} has nq={self.model.nq}, nv={self.model.nv}; "
                f"expected {N_JOINTS} revolute joints"
            )
        self.joint_names = tuple(self.model.names[1:])
        self.lower_rad = _read_only(self.model.lowerPositionLimit)
        self.upper_rad = _read_only(self.model.upperPositionLimit)
        self.velocity_limit_rad_s = _read_only(self.model.velocityLimit)
        # Every URDF link is a BODY frame in pinocchio (fixed joints are merged
        # into frames); joint frames share the namespace but are not links.
        self.frame_names = tuple(
            frame.name for frame in self.model.frames if frame.type == pin.FrameType.BODY
        )
        self._frame_ids = {
            frame_name: self.model.getFrameId(frame_name, pin.FrameType.BODY)
            for frame_name in self.frame_names
        }
        if ready_rad is None:
            ready_rad = 0.5 * (self.lower_rad + self.upper_rad)
        self.ready_rad = _read_only(self._check_q(ready_rad, name="ready_rad"))
        self.root_frame = self.frame_names[0]
        if camera_link is not None:
            self._frame_id(camera_link, role="camera link")

    def __repr__(self) -> str:
        return f"Robot(name={self.name!r}, urdf_path={str(self.urdf_path)!r})"

    def joints_moving(self, frame: str) -> tuple[int, ...]:
        """Indices (0-5) of the joints that move ``frame`` relative to the root, base to tip.

        For the camera on the link before the wrist these are the first three:
        the wrist joints do not move it.
        """
        joint_id = self.model.frames[self._frame_id(frame)].parentJoint
        return tuple(int(j) - 1 for j in self.model.supports[joint_id] if j > 0)

    @property
    def reach_m(self) -> float:
        """Largest distance from the second joint's origin (the shoulder) to ``tool0``, metres.

        Found numerically: the best of 512 seeded random configurations within
        the limits, refined by L-BFGS-B within them. The datasheets' "reach"
        is measured to the wrist centre or from the first joint's axis and
        differs by the wrist offsets.
        """
        if getattr(self, "_reach_m", None) is None:
            self._reach_m = self._compute_reach_m()
        return self._reach_m

    def _compute_reach_m(self) -> float:
        from scipy.optimize import minimize

        shoulder_joint = self.model.joints[2].id
        tool0 = self._frame_id("tool0")
        data = self.model.createData()

        def distance(q: NDArray[np.float64]) -> float:
            pin.framesForwardKinematics(self.model, data, q)
            return float(np.linalg.norm(data.oMf[tool0].translation - data.oMi[shoulder_joint].translation))

        rng = np.random.default_rng(IK_DEFAULT_SEED)
        samples = rng.uniform(self.lower_rad, self.upper_rad, size=(512, N_JOINTS))
        best = max(samples, key=distance)
        result = minimize(lambda q: -distance(q), best, method="L-BFGS-B",
                          bounds=list(zip(self.lower_rad, self.upper_rad)))
        return max(distance(best), -float(result.fun))

    def perturbed(
        self,
        *,
        joint_origin_offsets_m: ArrayLike | None = None,
        joint_zero_offsets_rad: ArrayLike | None = None,
        frame_offsets_m: dict[str, ArrayLike] | None = None,
    ) -> "Robot":
        """A copy whose kinematic parameters deviate from the nominal ones, as a real arm's do.

        Parameters
        ----------
        joint_origin_offsets_m : (6, 3) float array, metres, optional
            Added to each joint's origin (its URDF ``<origin xyz>``), in the parent link's frame:
            errors of the link lengths and offsets.
        joint_zero_offsets_rad : (6,) float array, radians, optional
            Zero offsets: the physical joint stands at ``q + offset`` when the encoders read ``q``.
        frame_offsets_m : {frame name: (3,) metres}, optional
            Shifts a fixed frame (a ``tcp``, ``camera_optical``...) along its own axes.

        The copy keeps the name, limits and frame names; only its ``model`` differs.
        """
        other = object.__new__(Robot)
        other.__dict__.update(self.__dict__)
        model = pin.Model(self.model)
        if joint_origin_offsets_m is not None:
            d = np.asarray(joint_origin_offsets_m, float)
            if d.shape != (N_JOINTS, 3):
                raise ValueError(f"joint_origin_offsets_m must have shape ({N_JOINTS}, 3); got {d.shape}")
            for j in range(N_JOINTS):
                placement = model.jointPlacements[j + 1]
                placement.translation = placement.translation + d[j]
                model.jointPlacements[j + 1] = placement
        if joint_zero_offsets_rad is not None:
            dq = np.asarray(joint_zero_offsets_rad, float)
            if dq.shape != (N_JOINTS,):
                raise ValueError(f"joint_zero_offsets_rad must have shape ({N_JOINTS},); got {dq.shape}")
            for j in range(N_JOINTS):
                joint = model.joints[j + 1]
                jdata = joint.createData()
                joint.calc(jdata, np.zeros(model.nq))
                axis = np.asarray(jdata.S).reshape(6, -1)[3:, 0]  # motion subspace: the rotation axis, own frame
                model.jointPlacements[j + 1] = model.jointPlacements[j + 1] * pin.SE3(pin.exp3(axis * dq[j]), np.zeros(3))
        for name, offset in (frame_offsets_m or {}).items():
            frame_id = self._frame_id(name)
            placement = model.frames[frame_id].placement
            placement.translation = placement.translation + placement.rotation @ np.asarray(offset, float)
            model.frames[frame_id].placement = placement
        other.model = model
        other._data = model.createData()
        return other

    # ------------------------------------------------------------------ checks

    def _check_q(self, q_rad: ArrayLike, *, name: str = "q_rad") -> NDArray[np.float64]:
        q = np.ascontiguousarray(q_rad, dtype=np.float64)
        if q.shape != (N_JOINTS,):
            raise ValueError(
                f"{name} must have shape ({N_JOINTS},) (URDF angles, radians); got shape {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            raise ValueError(f"{name} must be finite; got {q}")
        return q

    def _frame_id(self, frame: str, *, role: str = "frame") -> int:
        frame_id = self._frame_ids.get(frame)
        if frame_id is None:
            raise ValueError(
                f"unknown {role} {frame!r} for robot {self.name!r}; "
                f"valid frames: {', '.join(self.frame_names)}"
            )
        return frame_id

    # ------------------------------------------------------------- kinematics

    def _world_from(self, frame_id: int) -> pin.SE3:
        """Placement of a frame in base_link after a forward pass (a copy)."""
        return pin.SE3(pin.updateFramePlacement(self.model, self._data, frame_id))

    def _q_and_frames(self, q_rad: ArrayLike, frame: str, reference: str) -> tuple[NDArray[np.float64], int, int]:
        """The checked joint angles and the frame ids of ``frame`` and ``reference`` (ValueError on a bad one)."""
        return self._check_q(q_rad), self._frame_id(frame), self._frame_id(reference, role="reference frame")

    def fk(self, q_rad: ArrayLike, frame: str = "tcp", *, reference: str = "base") -> NDArray[np.float64]:
        """Forward kinematics of one frame.

        Parameters
        ----------
        q_rad : (6,) float array, radians, URDF convention
            Any finite angles; forward kinematics does not enforce the limits.
        frame : str
            URDF link name of the frame to place.
        reference : str
            URDF link name of the frame to express it in; ``"base"`` is the
            FANUC world frame, ``"base_link"`` the URDF root.

        Returns
        -------
        reference_from_frame : (4, 4) float array, metres
            Maps coordinates in ``frame`` to coordinates in ``reference``.

        Raises
        ------
        ValueError
            On a bad ``q_rad`` or an unknown frame name.
        """
        q, frame_id, reference_id = self._q_and_frames(q_rad, frame, reference)
        pin.forwardKinematics(self.model, self._data, q)
        world_from_frame = self._world_from(frame_id)
        world_from_reference = self._world_from(reference_id)
        return world_from_reference.actInv(world_from_frame).homogeneous

    def fk_all(self, q_rad: ArrayLike, *, reference: str = "base_link") -> dict[str, NDArray[np.float64]]:
        """Forward kinematics of every link.

        Parameters
        ----------
        q_rad : (6,) float array, radians, URDF convention
        reference : str
            URDF link name of the frame to express the poses in.

        Returns
        -------
        dict of str to (4, 4) float array, metres
            ``reference_from_link`` for every name in :attr:`frame_names`.
        """
        q = self._check_q(q_rad)
        reference_id = self._frame_id(reference, role="reference frame")
        pin.framesForwardKinematics(self.model, self._data, q)
        reference_from_world = self._data.oMf[reference_id].inverse()
        return {
            frame_name: (reference_from_world * self._data.oMf[frame_id]).homogeneous
            for frame_name, frame_id in self._frame_ids.items()
        }

    def _pose_and_jacobian(
        self, q: NDArray[np.float64], frame_id: int, reference_id: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``reference_from_frame`` (4, 4) and its Jacobian (6, 6) in reference axes."""
        model, data = self.model, self._data
        pin.computeJointJacobians(model, data, q)  # also runs forward kinematics
        world_from_frame = self._world_from(frame_id)
        world_from_reference = self._world_from(reference_id)
        world_rot_reference = world_from_reference.rotation
        # LOCAL_WORLD_ALIGNED: velocity of the frame origin and angular
        # velocity, both in base_link axes.
        jac_frame_world = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
        linear_world = jac_frame_world[:3]
        angular_world = jac_frame_world[3:]
        if model.frames[reference_id].parentJoint != 0:
            # A moving reference: take the motion of the frame relative to it,
            # d/dt (p_f - p_r) = v_f - v_r - w_r x (p_f - p_r), w = w_f - w_r.
            jac_reference_world = pin.getFrameJacobian(
                model, data, reference_id, pin.LOCAL_WORLD_ALIGNED
            )
            offset_world = world_from_frame.translation - world_from_reference.translation
            linear_world = (
                linear_world
                - jac_reference_world[:3]
                + _skew(offset_world) @ jac_reference_world[3:]
            )
            angular_world = angular_world - jac_reference_world[3:]
        jacobian = np.vstack(
            [world_rot_reference.T @ linear_world, world_rot_reference.T @ angular_world]
        )
        return world_from_reference.actInv(world_from_frame).homogeneous, jacobian

    def jacobian(self, q_rad: ArrayLike, frame: str = "tcp", *, reference: str = "base") -> NDArray[np.float64]:
        """Geometric Jacobian of a frame, in the reference frame's axes.

        Parameters
        ----------
        q_rad : (6,) float array, radians, URDF convention
        frame : str
            URDF link name of the moving frame.
        reference : str
            URDF link name of the frame whose axes express the velocities.

        Returns
        -------
        (6, 6) float array
            Rows 0-2: linear velocity of the frame origin (m/rad); rows 3-5:
            angular velocity (rad/rad); columns: joints. For a reference fixed
            to the base (``base``, ``base_link``) this is pinocchio's
            LOCAL_WORLD_ALIGNED Jacobian rotated into the reference axes. For
            a reference on a moving link it is the motion relative to that
            link, so that it is always the derivative of
            ``fk(q_rad, frame, reference=reference)``.

        Raises
        ------
        ValueError
            On a bad ``q_rad`` or an unknown frame name.
        """
        return self._pose_and_jacobian(*self._q_and_frames(q_rad, frame, reference))[1]

    # ------------------------------------------------------ inverse kinematics

    def _check_target(self, reference_from_target: ArrayLike) -> NDArray[np.float64]:
        target = np.asarray(reference_from_target, dtype=np.float64)
        if target.shape != (4, 4):
            raise ValueError(
                f"reference_from_target must be a (4, 4) rigid transform (metres); "
                f"got shape {target.shape}"
            )
        if not np.all(np.isfinite(target)):
            raise ValueError(f"reference_from_target must be finite; got\n{target}")
        if not np.array_equal(target[3], [0.0, 0.0, 0.0, 1.0]):
            raise ValueError(
                f"reference_from_target must have last row [0, 0, 0, 1]; got {target[3]}"
            )
        rotation = target[:3, :3]
        deviation = float(np.max(np.abs(rotation.T @ rotation - np.eye(3))))
        if deviation > ROTATION_ORTHONORMALITY_ATOL or np.linalg.det(rotation) <= 0.0:
            raise ValueError(
                "reference_from_target's rotation block must be a proper rotation "
                f"(max |R^T R - I| <= {ROTATION_ORTHONORMALITY_ATOL:g}, det +1); got "
                f"deviation {deviation:.3g}, det {np.linalg.det(rotation):.6g}. "
                "Orthonormalise it first (nearest rotation by SVD)."
            )
        return target

    def ik(
        self,
        reference_from_target: ArrayLike,
        *,
        frame: str = "tcp",
        reference: str = "base",
        q0_rad: ArrayLike | None = None,
        free_z_rotation: bool = False,
        tol_m: float = 1e-10,
        tol_rad: float = 1e-9,
        max_iterations: int = 500,
        damping: float = 1e-6,
        max_restarts: int = IK_DEFAULT_MAX_RESTARTS,
        rng: np.random.Generator | None = None,
        check: bool = False,
    ) -> IKResult:
        """Joint angles that bring ``frame`` onto a target pose, within limits.

        Damped least squares (Levenberg-Marquardt with adaptive damping).
        Each step is clamped into the joint limits; an attempt that gets stuck
        is restarted from joint angles drawn within the limits by ``rng``.

        Parameters
        ----------
        reference_from_target : (4, 4) float array, metres
            Desired pose of ``frame`` in ``reference``.
        frame : str
            URDF link name of the frame to place (default the tool tip).
        reference : str
            URDF link name of the frame the target is given in.
        q0_rad : (6,) float array, radians, URDF convention, optional
            First start, within the joint limits; default :attr:`ready_rad`.
        free_z_rotation : bool
            If True, the rotation about the frame's own z axis is free: only
            the origin and the z-axis direction must match (a 5-DOF task, for
            a pointed tool whose roll does not matter).
        tol_m : float
            Position tolerance, metres.
        tol_rad : float
            Rotation tolerance (z-axis angle if ``free_z_rotation``), radians.
        max_iterations : int
            Iteration budget, shared by all restarts.
        damping : float
            Initial Levenberg-Marquardt damping (m^2 ~ rad^2); it then adapts
            (see ``robots._ik.solve_ik``).
        max_restarts : int
            Restarts from random joint angles after the first attempt.
        rng : numpy.random.Generator, optional
            Source of the restart angles; a generator seeded with
            ``IK_DEFAULT_SEED`` if omitted, so the result is reproducible.
        check : bool
            Raise :class:`IKError` if no attempt met both tolerances (as
            :meth:`ik_or_raise` does).

        Returns
        -------
        IKResult
            ``converged`` is False if no attempt met both tolerances; this
            method does not raise then unless ``check``.

        Raises
        ------
        IKError
            With ``check``, if no attempt met both tolerances; its ``result``
            is the best one.
        ValueError
            On a bad target, start, option or frame name.
        """
        target = self._check_target(reference_from_target)
        frame_id = self._frame_id(frame)
        reference_id = self._frame_id(reference, role="reference frame")
        if q0_rad is None:
            q_start = np.array(self.ready_rad)
        else:
            q_start = self._check_q(q0_rad, name="q0_rad")
            outside = (q_start < self.lower_rad - JOINT_LIMIT_ATOL_RAD) | (
                q_start > self.upper_rad + JOINT_LIMIT_ATOL_RAD
            )
            if outside.any():
                joints = ", ".join(
                    f"{self.joint_names[i]}={q_start[i]:.6g} not in "
                    f"[{self.lower_rad[i]:.6g}, {self.upper_rad[i]:.6g}]"
                    for i in np.flatnonzero(outside)
                )
                raise ValueError(
                    f"q0_rad is outside the joint limits (URDF radians): {joints}. "
                    "Controller angles need urdf_from_fanuc_joints first."
                )
        for option, value in (("tol_m", tol_m), ("tol_rad", tol_rad), ("damping", damping)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{option} must be a positive number; got {value!r}")
        if int(max_iterations) != max_iterations or max_iterations < 1:
            raise ValueError(f"max_iterations must be a positive integer; got {max_iterations!r}")
        if int(max_restarts) != max_restarts or max_restarts < 0:
            raise ValueError(f"max_restarts must be a non-negative integer; got {max_restarts!r}")
        if rng is None:
            rng = np.random.default_rng(IK_DEFAULT_SEED)

        target_position = target[:3, 3]
        target_rotation = target[:3, :3]
        target_z = target_rotation[:, 2]

        def residual(
            q: NDArray[np.float64],
        ) -> tuple[NDArray[np.float64], NDArray[np.float64], float, float]:
            reference_from_frame, jac = self._pose_and_jacobian(q, frame_id, reference_id)
            position = reference_from_frame[:3, 3]
            rotation = reference_from_frame[:3, :3]
            position_error = position - target_position
            if free_z_rotation:
                frame_z = rotation[:, 2]
                rotation_error = frame_z - target_z
                # d z / dt = w x z = -[z]x w
                rotation_jac = -_skew(frame_z) @ jac[3:]
                angle_rad = math.atan2(
                    float(np.linalg.norm(np.cross(frame_z, target_z))), float(frame_z @ target_z)
                )
            else:
                target_from_frame_rot = target_rotation.T @ rotation
                rotation_error = pin.log3(target_from_frame_rot)
                # d log3(Rt^T R) = Jlog3 . (R^T w): angular velocity in frame axes
                rotation_jac = pin.Jlog3(target_from_frame_rot) @ rotation.T @ jac[3:]
                angle_rad = float(np.linalg.norm(rotation_error))
            error = np.concatenate([position_error, rotation_error])
            task_jac = np.vstack([jac[:3], rotation_jac])
            return error, task_jac, float(np.linalg.norm(position_error)), angle_rad

        result = solve_ik(
            residual,
            q_start_rad=q_start,
            lower_rad=np.asarray(self.lower_rad),
            upper_rad=np.asarray(self.upper_rad),
            tol_m=tol_m,
            tol_rad=tol_rad,
            max_iterations=int(max_iterations),
            damping=damping,
            max_restarts=int(max_restarts),
            rng=rng,
        )
        if check and not result.converged:
            what = "position and z axis" if free_z_rotation else "pose"
            raise IKError(
                f"IK for the {what} of frame {frame!r} in {reference!r} did not converge "
                f"after {result.iterations} iterations: position error "
                f"{result.position_error_m:.3g} m (tolerance {tol_m:g} m), rotation error "
                f"{result.rotation_error_rad:.3g} rad (tolerance {tol_rad:g} rad)",
                result=result,
            )
        return result

    def ik_or_raise(self, reference_from_target: ArrayLike, **options: Any) -> IKResult:
        """Like :meth:`ik` (the same keyword options), but raise if it does not converge: ``ik(..., check=True)``.

        Returns
        -------
        IKResult
            A converged result.

        Raises
        ------
        IKError
            If no attempt met both tolerances; its ``result`` is the best one.
        ValueError
            On a bad target, start, option or frame name.
        """
        return self.ik(reference_from_target, check=True, **options)
