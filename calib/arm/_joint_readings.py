"""Joint angles checked against the arm: a solved ``mount_from_camera`` compared with the arm's nominal camera mount.

A joints file read in the wrong unit (radians as degrees) or the wrong convention (FANUC's J2/J3 coupling as URDF
angles) parses, lies within the joint limits often enough, and calibrates with small residuals: the residuals judge
the cloud against the touches at the capture pose, where the joints play no part. Only ``mount_from_camera =
inv(base_from_mount(q)) @ base_from_camera`` depends on them, and it then lands far from where the bracket holds
the camera. So the solved mount is compared with the nominal one, from the robot description (a URDF whose camera
link hangs on the mount link through fixed joints, as the LR Mate's ``link_3 -> camera_mount -> camera_optical``)
or from a file (``--nominal-mount``).

When the solved mount is beyond the tolerance, the other readings of the same numbers are tried: degrees or
radians, the FANUC convention or the URDF one (:data:`calib.JOINT_CONVENTIONS`; ``fanuc`` only on a 6-joint arm).
``base_from_camera`` of each capture comes from its cloud and the touches alone, so each reading costs one forward
kinematics per capture. A reading that lands within the tolerance (and within the joint limits) where the given one
does not is named, with the flags that select it; the calibrator never switches to it by itself.

Tolerance
---------
:data:`DEFAULT_MOUNT_TOLERANCE_MM` (20 mm, of the camera origin) and :data:`DEFAULT_MOUNT_TOLERANCE_DEG` (5 deg, of
the rotation angle between the two): a bracket made from a CAD drawing (printed or machined) and bolted through
holes with play holds the camera within a few mm and about a degree of its drawing, the camera's optical centre
is known from its datasheet to a few mm, and a bracket measured by hand may be 10 mm off; the defaults hold these
with margin. A wrong reading is far beyond them: degrees read as radians (or the reverse) put the arm somewhere
else entirely, and a FANUC/URDF mix-up turns the mount by J2 about joint_3's axis (32 deg, 93 mm at the example's
capture pose). The check catches gross mistakes, not a slightly wrong calibration (the residuals and ``cubecal
verify`` judge that). Limitation: with ``|J2|`` below the angular tolerance the FANUC and URDF readings are
within it of each other, and the check cannot tell them apart.

Frames and units: transforms are ``mount_from_camera`` (camera optical frame, x right, y down, z forward, to the
mount link), metres inside; the report and messages give mm and degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geometry import check_rigid, invert_transform, matrix_from_rpy, rotation_angle_rad
from ._kinematics import JOINT_CONVENTIONS, UrdfArm, urdf_joints_rad

__all__ = ["DEFAULT_MOUNT_TOLERANCE_DEG", "DEFAULT_MOUNT_TOLERANCE_MM", "JointReading", "MountTolerance", "NominalMount", "NominalMountCheck",
           "any_other_reading_within_limits", "check_nominal_mount", "nominal_mount_from_urdf", "read_nominal_mount", "reading_flags", "readings_of"]

#: A bracket's plausible error: the camera origin this far from the nominal mount is still ``ok`` (module docstring).
DEFAULT_MOUNT_TOLERANCE_MM = 20.0
#: And the rotation between the two, degrees.
DEFAULT_MOUNT_TOLERANCE_DEG = 5.0
#: The readings' units tried (as :func:`calib.urdf_joints_rad` takes them).
_UNITS = ("deg", "rad")
#: Words for a reading in a message.
_CONVENTION_WORDS = {"fanuc": "FANUC", "urdf": "URDF"}
_UNIT_WORDS = {"deg": "degrees", "rad": "radians"}
#: Joints of an arm on which the FANUC convention (J2/J3 coupled) is tried.
_FANUC_N_JOINTS = 6


@dataclass(frozen=True, eq=False)
class NominalMount:
    """The camera mount the bracket is meant to give.

    Attributes
    ----------
    mount_from_camera : (4, 4) float array, metres
        Camera optical frame (x right, y down, z forward) -> the mount link, as drawn.
    source : str
        ``"urdf"`` (the robot description's fixed joints) or ``"file"`` (``--nominal-mount``).
    description : str
        Where it came from, for messages: the URDF and the links, or the file.
    """

    mount_from_camera: np.ndarray
    source: str
    description: str


@dataclass(frozen=True)
class MountTolerance:
    """How far a solved mount may lie from the nominal one and be ``ok`` (defaults: a bracket's plausible error).

    Attributes
    ----------
    translation_m : float, metres
        Of the camera origin.
    rotation_rad : float, radians
        Of the rotation angle between the solved and the nominal mount.
    """

    translation_m: float = DEFAULT_MOUNT_TOLERANCE_MM * 1e-3
    rotation_rad: float = math.radians(DEFAULT_MOUNT_TOLERANCE_DEG)

    def __post_init__(self) -> None:
        for name in ("translation_m", "rotation_rad"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InputError(f"mount tolerance {name}: expected a positive number, got {value!r}")


def nominal_mount_from_urdf(arm: UrdfArm, *, mount_link: str, camera_link: str) -> NominalMount | None:
    """The nominal ``mount_from_camera`` from the URDF's fixed joints between ``mount_link`` and ``camera_link``.

    Parameters
    ----------
    arm : UrdfArm
    mount_link, camera_link : str
        URDF link names: the link the camera hangs on and the camera optical frame (x right, y down, z forward).

    Returns
    -------
    NominalMount or None
        None when the URDF has no ``camera_link``, or when ``camera_link`` does not hang on ``mount_link``
        through fixed joints only (then the URDF does not say where the bracket holds the camera on that link).
    """
    if camera_link not in arm.link_names or mount_link not in arm.link_names or camera_link == mount_link:
        return None
    link = camera_link
    while link != mount_link:
        if link == arm.root_link:
            return None
        joint, parent = arm.parent_joint(link)
        if arm._joints[joint].kind != "fixed":
            return None
        link = parent
    mount_from_camera = arm.fk(np.zeros(len(arm.joint_names)), camera_link, reference=mount_link)
    return NominalMount(mount_from_camera, "urdf", f"URDF {arm.source}: {mount_link} -> {camera_link}")


def read_nominal_mount(path: str | Path) -> NominalMount:
    """Read ``--nominal-mount``: a 4x4 matrix file (translation in mm, as cubecal's), or one line ``x y z roll pitch yaw``.

    The one-line form gives x, y, z in mm and roll, pitch, yaw in degrees, in URDF's fixed-axis convention
    (``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``, as a URDF ``<origin xyz rpy>``): the camera optical frame (x right,
    y down, z forward) in the mount link. ``#`` starts a comment.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    NominalMount
        ``source`` ``"file"``.

    Raises
    ------
    InputError
        Missing or unreadable, or neither 6 numbers nor a 4x4 matrix file.
    """
    from ._mount_report import read_mount_matrix

    path = Path(path)
    if not path.is_file():
        raise InputError(f"--nominal-mount {path}: file not found (expected a 4x4 matrix file in mm, or one line x y z roll pitch yaw in mm and degrees)")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--nominal-mount {path}: cannot be read as UTF-8 text ({exc.__class__.__name__})") from None
    fields = " ".join(line.split("#", 1)[0] for line in text.splitlines()).replace(",", " ").split()
    if len(fields) == 6:
        try:
            values = np.array([float(f) for f in fields])
        except ValueError:
            raise InputError(f"--nominal-mount {path}: expected x y z (mm) roll pitch yaw (deg), got {' '.join(fields)!r}") from None
        if not np.all(np.isfinite(values)):
            raise InputError(f"--nominal-mount {path}: expected finite numbers, got {' '.join(fields)!r}")
        m = np.eye(4)
        m[:3, :3] = matrix_from_rpy(np.radians(values[3:]))
        m[:3, 3] = values[:3] * 1e-3
        return NominalMount(m, "file", f"--nominal-mount {path} (x y z mm, roll pitch yaw deg)")
    if len(fields) != 16:
        raise InputError(f"--nominal-mount {path}: {len(fields)} numbers; expected a 4x4 matrix (16, translation in mm) or x y z roll pitch yaw (6, mm and degrees)")
    m, _ = read_mount_matrix(path)
    return NominalMount(m, "file", f"--nominal-mount {path} (4x4 matrix)")


def _deviation(mount_from_camera: np.ndarray, nominal: np.ndarray) -> tuple[float, float]:
    """(camera origin distance in metres, rotation angle in radians) between two mounts."""
    distance = float(np.linalg.norm(mount_from_camera[:3, 3] - nominal[:3, 3]))
    angle = rotation_angle_rad(nominal[:3, :3].T @ mount_from_camera[:3, :3])
    return distance, angle


def mount_file_doubt(mount_from_camera: np.ndarray, nominal: NominalMount | None, tolerance: MountTolerance = MountTolerance(), *,
                     what: str) -> tuple[str | None, str | None]:
    """What a mount file given to ``verify`` or ``camera-pose`` says against the arm's nominal mount: ``(refusal, warning)``.

    A ``mount_from_camera`` far from the nominal mount whose inverse lies within the tolerance is a ``camera_from_mount``
    (an inverted matrix, say one exported by another tool): that is refused, since every camera pose made from it would
    be wrong. Far from the nominal mount otherwise, the file may be another arm's or another bracket's: a warning.

    Parameters
    ----------
    mount_from_camera : (4, 4) float array, metres
        The file's matrix, camera optical frame (x right, y down, z forward) -> the mount link.
    nominal : NominalMount or None
        The arm's nominal mount (:func:`nominal_mount_from_urdf`); None: nothing to compare with.
    tolerance : MountTolerance
    what : str
        The file, for the messages.

    Returns
    -------
    refusal, warning : str or None
        The refusal when the matrix looks inverted, the warning when it is merely far from the nominal mount; both
        None when it lies within the tolerance or there is no nominal mount.
    """
    if nominal is None:
        return None, None
    distance, angle = _deviation(mount_from_camera, nominal.mount_from_camera)
    if distance <= tolerance.translation_m and angle <= tolerance.rotation_rad:
        return None, None
    inverse_distance, inverse_angle = _deviation(invert_transform(mount_from_camera), nominal.mount_from_camera)
    far = f"{distance * 1e3:.0f} mm / {math.degrees(angle):.1f} deg from the nominal mount ({nominal.description})"
    if inverse_distance <= tolerance.translation_m and inverse_angle <= tolerance.rotation_rad:
        return (f"{what} looks inverted: its inverse is {inverse_distance * 1e3:.1f} mm / {math.degrees(inverse_angle):.2f} deg from the nominal mount, "
                f"the matrix itself {distance * 1e3:.0f} mm\ngive mount_from_camera (camera -> mount link): invert the matrix (calib.invert_transform)"), None
    return None, f"{what} is {far}; check that it is this arm's mount_from_camera"


@dataclass(frozen=True)
class JointReading:
    """One reading of the joint numbers, and where it puts the camera's mount.

    Attributes
    ----------
    convention, unit : str
        ``fanuc``/``urdf`` and ``deg``/``rad``.
    distance_m : float, metres
        Camera origin of the reading's mount from the nominal one (with several captures, the largest over the
        captures' own mounts for a reading other than the given one; the stacked fit's for the given one).
    angle_rad : float, radians
        The rotation angle between the two (same rule).
    outside_limits : str
        Empty when every capture's joints so read lie within the URDF's limits; else the first joint outside.
    within : bool
        Within the tolerance and the limits.
    """

    convention: str
    unit: str
    distance_m: float
    angle_rad: float
    outside_limits: str
    within: bool

    def words(self) -> str:
        return f"{_CONVENTION_WORDS[self.convention]} {_UNIT_WORDS[self.unit]}"

    def as_dict(self) -> dict:
        return {"convention": self.convention, "unit": self.unit, "distance_mm": self.distance_m * 1e3, "angle_deg": math.degrees(self.angle_rad),
                "within_joint_limits": not self.outside_limits, "outside_limits": self.outside_limits or None, "within_tolerance": self.within}


def reading_flags(convention: str, unit: str, *, given_convention: str, given_unit: str) -> list[str]:
    """The command-line flags that turn the given reading into (``convention``, ``unit``)."""
    flags = [f"--joint-units {unit}"] if unit != given_unit else []
    return flags + ([f"--joint-convention {convention}"] if convention != given_convention else [])


@dataclass(frozen=True, eq=False)
class NominalMountCheck:
    """The solved mount against the nominal one, and the other readings of the joints.

    Attributes
    ----------
    nominal : NominalMount or None
        None when the check could not be done (``not_done`` says why).
    tolerance : MountTolerance
    given : JointReading or None
        The reading the calibration used.
    alternatives : tuple of JointReading
        The other readings (each costs one forward kinematics per capture, so all are tried; only when the given
        one is beyond the tolerance do they decide anything).
    captures : tuple of (index, name, distance_m, angle_rad)
        With several captures: each capture's own mount (under the given reading) against the nominal one; index
        0-based into the captures given (a capture whose cloud gave no calibration is missing).
    not_done : str
        Why the check was not done (empty when it was).
    within : bool (property)
        The given reading's mount is within the tolerance (False when not done).
    explained_by : JointReading or None (property)
        When the given reading is beyond the tolerance, the nearest other reading within it.
    """

    nominal: NominalMount | None
    tolerance: MountTolerance
    given: JointReading | None = None
    alternatives: tuple[JointReading, ...] = ()
    captures: tuple[tuple[int, str, float, float], ...] = ()
    not_done: str = ""

    @property
    def done(self) -> bool:
        return self.nominal is not None and self.given is not None

    @property
    def within(self) -> bool:
        return self.done and self.given.within

    @property
    def explained_by(self) -> JointReading | None:
        if not self.done or self.given.within:
            return None
        fits = [r for r in self.alternatives if r.within]
        return min(fits, key=self._score) if fits else None

    def _score(self, r: JointReading) -> float:
        return max(r.distance_m / self.tolerance.translation_m, r.angle_rad / self.tolerance.rotation_rad)

    def refusal(self, *, joints_line_in: str | None = None) -> str:
        """The one-line refusal when another reading explains the mount: the cause, the numbers, the fix.

        ``joints_line_in``: the file whose ``# joints:`` line stated the reading (the fix then names the line to
        write, by the file's name, rather than flags, which would contradict the file).
        """
        best, given = self.explained_by, self.given
        assert best is not None and given is not None
        so_given = (f"outside the joint limits when read as {given.words()}" if given.outside_limits else
                    f"{given.distance_m * 1e3:.0f} mm / {math.degrees(given.angle_rad):.1f} deg when read as {given.words()}")
        if joints_line_in:
            fix = f"make {Path(joints_line_in).name}'s joints line '# joints: {best.convention}, {best.unit}'"
        else:
            fix = "pass " + " ".join(reading_flags(best.convention, best.unit, given_convention=given.convention, given_unit=given.unit))
        return (f"joints look like {best.words()} (a mount {best.distance_m * 1e3:.1f} mm / {math.degrees(best.angle_rad):.2f} deg from nominal "
                f"when read so, {so_given}); {fix}")

    def poor_reason(self) -> str:
        """The verdict's reason when the given reading is beyond the tolerance and no other reading explains it."""
        g = self.given
        return (f"mount_from_camera is {g.distance_m * 1e3:.1f} mm / {math.degrees(g.angle_rad):.2f} deg from the nominal mount "
                f"({self.nominal.description}), beyond {self.tolerance.translation_m * 1e3:g} mm / {math.degrees(self.tolerance.rotation_rad):g} deg, "
                f"and no other reading of the joints lands within it: check the mount link, the bracket, and the joints recorded with the cloud")

    def as_dict(self) -> dict:
        """JSON-ready (mm, degrees): ``done``, the nominal's source, distance, angle, tolerances, within, the readings tried."""
        out = {"done": self.done, "tolerance_mm": self.tolerance.translation_m * 1e3, "tolerance_deg": math.degrees(self.tolerance.rotation_rad)}
        if not self.done:
            return out | {"reason": self.not_done}
        m = np.array(self.nominal.mount_from_camera, float)
        m[:3, 3] *= 1e3
        best = self.explained_by
        return out | {
            "nominal_source": self.nominal.source, "nominal": self.nominal.description, "nominal_mount_from_camera": m.tolist(),
            "joints": {"convention": self.given.convention, "unit": self.given.unit},
            "distance_mm": self.given.distance_m * 1e3, "angle_deg": math.degrees(self.given.angle_rad), "within": self.within,
            "other_readings": [r.as_dict() for r in self.alternatives],
            "explained_by": None if best is None else {"convention": best.convention, "unit": best.unit},
            "captures": [{"capture": k + 1, "name": n, "distance_mm": d * 1e3, "angle_deg": math.degrees(a)} for k, n, d, a in self.captures],
            "meaning": "distance of the camera origin and rotation angle between the solved mount_from_camera and the nominal mount; "
                       "other_readings: the same joint numbers read otherwise (degrees or radians, FANUC or URDF convention); one within the tolerance "
                       "when the given one is not makes the calibration refuse, naming it",
        }


def _limits_text(arm: UrdfArm, q_urdf_rad: np.ndarray) -> str:
    """The first joint outside its URDF limits ('' if none)."""
    lo, hi = arm.joint_limits_rad[:, 0], arm.joint_limits_rad[:, 1]
    for k, row in enumerate(np.atleast_2d(q_urdf_rad)):
        bad = np.flatnonzero((np.isfinite(lo) & (row < lo - 1e-6)) | (np.isfinite(hi) & (row > hi + 1e-6)))
        if len(bad):
            j = int(bad[0])
            return f"{arm.joint_names[j]} = {math.degrees(row[j]):.4g} deg" + (f" (capture {k + 1})" if len(q_urdf_rad) > 1 else "")
    return ""


def readings_of(arm: UrdfArm) -> list[tuple[str, str]]:
    """The (convention, unit) readings tried on ``arm``: both units, ``urdf``, and ``fanuc`` on a 6-joint arm."""
    conventions = [c for c in JOINT_CONVENTIONS if c != "fanuc" or len(arm.joint_names) == _FANUC_N_JOINTS]
    return [(c, u) for c in conventions for u in _UNITS]


def any_other_reading_within_limits(arm: UrdfArm, given: np.ndarray, *, convention: str, unit: str) -> bool:
    """Whether some reading other than (``convention``, ``unit``) puts every capture's joints within the URDF's limits."""
    given = np.atleast_2d(np.asarray(given, float))
    return any(not _limits_text(arm, urdf_joints_rad(given, convention=c, unit=u))
               for c, u in readings_of(arm) if (c, u) != (convention, unit))


def check_nominal_mount(
    arm: UrdfArm,
    given: np.ndarray,
    base_from_camera: np.ndarray,
    *,
    convention: str,
    unit: str,
    mount_link: str,
    nominal: NominalMount | None,
    tolerance: MountTolerance = MountTolerance(),
    mount_from_camera: np.ndarray | None = None,
    names: list[str] | None = None,
    not_done: str = "",
) -> NominalMountCheck:
    """Compare the solved mount with the nominal one; beyond the tolerance, try the other readings of the joints.

    Parameters
    ----------
    arm : UrdfArm
    given : (K, n) float array
        Each capture's joint numbers as given (in ``convention`` and ``unit``).
    base_from_camera : (K, 4, 4) float array, metres
        Each capture's own calibration (camera optical frame, x right, y down, z forward -> ``base``), from its cloud
        and the touches, which do not depend on the joints; NaN for a capture that gave none.
    convention, unit : str
        The reading the calibration used.
    mount_link : str
        The link the camera hangs on.
    nominal : NominalMount or None
        None: the check is not done (``not_done`` says why).
    tolerance : MountTolerance
    mount_from_camera : (4, 4) float array, metres, optional
        The solved mount (the stacked fit with several captures); default: the captures' own mounts under the
        given reading, the worst one.
    names : list of K str, optional
        How the captures are named (their clouds).
    not_done : str
        Why there is no nominal mount.

    Returns
    -------
    NominalMountCheck
    """
    if nominal is None:
        return NominalMountCheck(None, tolerance, not_done=not_done or "no nominal mount")
    given = np.atleast_2d(np.asarray(given, float))
    poses = np.asarray(base_from_camera, float).reshape(-1, 4, 4)
    have = np.all(np.isfinite(poses.reshape(len(poses), -1)), axis=1)
    names = [f"capture {k + 1}" for k in range(len(given))] if names is None else list(names)

    def own_mounts(c: str, u: str) -> tuple[np.ndarray, str]:
        q = urdf_joints_rad(given, convention=c, unit=u)
        base_from_mount = arm.fk(q, mount_link)
        return invert_transform(base_from_mount[have]) @ poses[have], _limits_text(arm, q)

    def reading(c: str, u: str, solved: np.ndarray | None) -> tuple[JointReading, np.ndarray]:
        mounts, outside = own_mounts(c, u)
        deviations = [_deviation(m, nominal.mount_from_camera) for m in mounts] if solved is None else [_deviation(solved, nominal.mount_from_camera)]
        d, a = (max(x[0] for x in deviations), max(x[1] for x in deviations)) if deviations else (math.nan, math.nan)
        within = not outside and d <= tolerance.translation_m and a <= tolerance.rotation_rad
        return JointReading(c, u, d, a, outside, bool(within)), mounts

    solved = None if mount_from_camera is None else check_rigid(mount_from_camera, "mount_from_camera")
    given_reading, mounts = reading(convention, unit, solved)
    captures = ()
    if len(given) > 1:
        own = [_deviation(m, nominal.mount_from_camera) for m in mounts]
        captures = tuple((int(k), names[k], d, a) for k, (d, a) in zip(np.flatnonzero(have), own))
    alternatives = tuple(reading(c, u, None)[0] for c, u in readings_of(arm) if (c, u) != (convention, unit))
    return NominalMountCheck(nominal, tolerance, given_reading, alternatives, captures)
