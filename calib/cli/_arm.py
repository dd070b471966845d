"""The calibrator commands' arm options: ``--robot``, ``--joints``, the joints' convention, the mount link; and ``cubecal camera-pose``.

``--robot`` is a URDF path, or a robot name when the command line was built with a resolver (``cubecal``'s
resolves the project's robots: the LR Mate without the twin, a zoo arm with it).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..arm import (
    DEFAULT_MOUNT_TOLERANCE_DEG, DEFAULT_MOUNT_TOLERANCE_MM, JOINT_CONVENTIONS, JOINT_UNITS, MountTolerance, NominalMount, UrdfArm,
    camera_pose, check_joint_limits, default_joint_convention, mount_file_doubt, nominal_mount_from_urdf, parse_joints, read_nominal_mount,
    urdf_joints_rad,
)
from ..errors import InputError
from ..io import write_json, write_matrix
from ._common import FORCE_FILES_HELP, check_output, read_matrix_option

__all__ = ["add_arm_options", "arm_from_args", "joints_from_args", "camera_at_joints", "add_camera_pose_command", "base_from_camera_at", "add_mount_check_options",
           "mount_check_from_args"]


def add_arm_options(p: argparse.ArgumentParser, *, joints_help: str, resolver=None, required: bool = False) -> None:
    """``--robot``, ``--joints``, ``--joint-convention``, ``--joint-units``, ``--mount-link``, ``--camera-link`` on parser ``p``.

    ``required``: ``--robot`` and ``--joints`` are required (a command that means nothing without them).
    """
    g = p.add_argument_group("the arm (a camera on the forearm)")
    g.add_argument("--robot", required=required, help="the arm: a URDF file, or a robot name (lrmate200id; ur3, ur5, ur10 with cubecal[twin])")
    g.add_argument("--joints", required=required, help=joints_help)
    g.add_argument("--joint-convention", choices=JOINT_CONVENTIONS,
                   help="how the joints are given: fanuc (the FANUC controller's J1-J6, J3 against the horizontal) or urdf (the URDF's angles); "
                        "default: the robot's controller (fanuc for the LR Mate, urdf for the URs and other URDFs)")
    g.add_argument("--joint-units", choices=JOINT_UNITS, help="unit of the joint angles (default deg)")
    g.add_argument("--mount-link", help="the link the camera hangs on (default: the first link above --camera-link that a joint moves: link_3 on the LR Mate)")
    g.add_argument("--camera-link", default="camera_optical", help="the camera optical frame's link in the URDF (default camera_optical)")
    p.set_defaults(resolve_robot=resolver)


def arm_from_args(args: argparse.Namespace) -> UrdfArm:
    """The arm ``--robot`` names: a URDF path, or a name the command line's resolver knows.

    Raises
    ------
    InputError
        No such file or robot, or an unreadable URDF.
    """
    text = args.robot
    path = Path(text)
    if path.suffix.lower() in (".urdf", ".xml") or path.is_file():
        if not path.is_file():
            raise InputError(f"--robot {text}: URDF file not found")
        return UrdfArm.from_urdf(path)
    resolver = getattr(args, "resolve_robot", None)
    if resolver is None:
        raise InputError(f"--robot {text!r}: not a URDF file; give the arm's URDF path")
    return UrdfArm.from_urdf(resolver(text))


def joints_from_args(args: argparse.Namespace, arm: UrdfArm, text: str, *, check_limits: bool = True) -> tuple[np.ndarray, np.ndarray, str, str]:
    """``(as given (n,), URDF radians (n,), convention, unit)`` of a ``--joints`` value on ``arm``.

    ``check_limits=False`` leaves the joint limits to the caller (``calibrate`` checks them with the other readings
    of the numbers, against the nominal mount).

    Raises
    ------
    InputError
        Not numbers, the wrong count for the arm, or outside the joint limits.
    """
    given, stated_convention, stated_unit = parse_joints(text)
    for name, flag, stated in (("convention", args.joint_convention, stated_convention), ("unit", args.joint_units, stated_unit)):
        if flag is not None and stated is not None and flag != stated:
            raise InputError(f"--joints {text}: the file states joint {name} {stated!r}, but --joint-{'units' if name == 'unit' else name} {flag} was given; give one or the other")
    convention = args.joint_convention or stated_convention or default_joint_convention(arm)
    unit = args.joint_units or stated_unit or "deg"
    if len(given) != len(arm.joint_names):
        raise InputError(f"--joints {text!r}: {len(given)} angles, but robot {arm.name!r} has {len(arm.joint_names)} joints ({', '.join(arm.joint_names)})")
    q = urdf_joints_rad(given, convention=convention, unit=unit)
    if check_limits:
        check_joint_limits(arm, q, where=f"--joints {text!r}", convention=convention, unit=unit)
    return given, q, convention, unit


def add_mount_check_options(p: argparse.ArgumentParser) -> None:
    """``--nominal-mount``, ``--mount-tolerance-mm``, ``--mount-tolerance-deg`` on ``calibrate``'s parser ``p``."""
    g = p.add_argument_group("the mount check (a camera on the forearm)")
    g.add_argument("--nominal-mount", help="the bracket's nominal mount_from_camera to check the solved one against: a 4x4 matrix file (translation in mm), "
                                           "or a file with one line x y z roll pitch yaw (mm, degrees; URDF fixed-axis rpy, R = Rz(yaw) Ry(pitch) Rx(roll)); "
                                           "'none' skips the check. Default: the URDF's fixed joints from the mount link to --camera-link, when it has them")
    g.add_argument("--mount-tolerance-mm", type=float, default=DEFAULT_MOUNT_TOLERANCE_MM,
                   help=f"the solved mount's camera origin may lie this far from the nominal one (default {DEFAULT_MOUNT_TOLERANCE_MM:g}: a bracket from CAD, "
                        "printed or machined, bolted through holes with play, and a camera origin known from its datasheet, with margin; a wrong joint reading "
                        "is tens of mm to metres off)")
    g.add_argument("--mount-tolerance-deg", type=float, default=DEFAULT_MOUNT_TOLERANCE_DEG,
                   help=f"and its rotation this far (default {DEFAULT_MOUNT_TOLERANCE_DEG:g}; a FANUC/URDF mix-up turns the mount by J2). Beyond either the "
                        "verdict is poor, or, when another reading of the joints (deg/rad, fanuc/urdf) lands within them, the calibration is refused naming it")


def mount_check_from_args(args: argparse.Namespace) -> tuple[NominalMount | str | None, MountTolerance]:
    """``(nominal_mount, tolerance)`` for :func:`calib.calibrate_mounted_files` from ``--nominal-mount`` and the tolerances.

    Raises
    ------
    InputError
        An unreadable nominal-mount file, or a tolerance that is not a positive number.
    """
    for flag, value in (("--mount-tolerance-mm", args.mount_tolerance_mm), ("--mount-tolerance-deg", args.mount_tolerance_deg)):
        if not (np.isfinite(value) and value > 0):
            raise InputError(f"{flag} {value:g}: expected a positive number")
    tolerance = MountTolerance(translation_m=args.mount_tolerance_mm * 1e-3, rotation_rad=float(np.radians(args.mount_tolerance_deg)))
    if args.nominal_mount is None:
        return "urdf", tolerance
    if args.nominal_mount.lower() == "none":
        return None, tolerance
    return read_nominal_mount(args.nominal_mount), tolerance


def _mount_link(args: argparse.Namespace, arm: UrdfArm, file_mount: str | None, source: str) -> str:
    if args.mount_link and file_mount and args.mount_link != file_mount:
        raise InputError(f"--mount-link {args.mount_link} differs from {source}'s mount link {file_mount}; the matrix holds only on its own link")
    link = args.mount_link or file_mount or arm.default_mount_link(args.camera_link)
    arm.fk(np.zeros(len(arm.joint_names)), link)  # an unknown link is refused here, naming the links
    return link


def base_from_camera_at(args: argparse.Namespace, *, command: str = "camera-pose") -> tuple[np.ndarray, dict]:
    """``base_from_camera`` (4, 4), metres, at ``--joints`` from ``--mount``, and what it was computed from (for reports).

    A ``--mount`` file of another kind (``base_from_camera``) is refused; one that does not say its kind is read as
    ``mount_from_camera`` with a warning (``command`` names the command in it), and ``mount_kind`` in the result says so.
    """
    _, base_from_camera, info = mounted_camera_at(args, command=command)
    return base_from_camera, info


def mounted_camera_at(args: argparse.Namespace, *, command: str = "camera-pose") -> tuple[np.ndarray, np.ndarray, dict]:
    """:func:`base_from_camera_at` with the ``--mount`` file's ``mount_from_camera`` (4, 4), metres, first: the file read once."""
    if not args.robot or not args.joints:
        raise InputError("--mount needs --robot (the arm) and --joints (where it is)")
    mount_file = read_matrix_option(args.mount, kind="mount_from_camera", option="--mount", command=command)
    arm = arm_from_args(args)
    mount_from_camera, file_mount = mount_file.matrix, mount_file.entry("mount_link")
    mount_link = _mount_link(args, arm, file_mount, f"mount file {args.mount}")
    # A mount far from the arm's nominal one, whose inverse is the nominal one, is an inverted matrix: refused.
    refusal, doubt = mount_file_doubt(mount_from_camera, nominal_mount_from_urdf(arm, mount_link=mount_link, camera_link=args.camera_link),
                                      what=f"mount file {args.mount}")
    if refusal:
        raise InputError(refusal)
    if doubt:
        print(f"cubecal {command}: warning: {doubt}", file=sys.stderr)
    base_from_camera, info = camera_at_joints(args, arm, mount_from_camera, mount_link)
    return mount_from_camera, base_from_camera, {"mount_file": str(args.mount), "mount_kind": mount_file.kind_report("mount_from_camera", "--mount"), **info}


def camera_at_joints(args: argparse.Namespace, arm, mount_from_camera: np.ndarray, mount_link: str) -> tuple[np.ndarray, dict]:
    """``base_from_camera`` (4, 4), metres, of a camera ``mount_from_camera`` on ``mount_link`` of ``arm`` at ``--joints``
    (read in the arm's convention, ``--joints-deg``/``--joints-rad``), and what it came from: the robot, its URDF, the link
    and the joints as given and in the URDF's degrees."""
    given, q, convention, unit = joints_from_args(args, arm, args.joints)
    info = {"robot": arm.name, "urdf": str(arm.source), "mount_link": mount_link,
            "joints": {"convention": convention, "unit": unit, "as_given": given.tolist(), "urdf_deg": np.degrees(q).tolist()}}
    return camera_pose(arm, mount_from_camera, q, mount_link=mount_link), info


def _run_camera_pose(args: argparse.Namespace) -> int:
    if args.out and args.report and Path(args.out).resolve() == Path(args.report).resolve():
        raise InputError(f"report file {args.report}: the same file as --out")
    if args.out:
        check_output(Path(args.out), args.force, "matrix file")
    if args.report:
        check_output(Path(args.report), args.force, "report file")
    base_from_camera, info = base_from_camera_at(args)
    m = base_from_camera.copy()
    m[:3, 3] *= 1e3
    print(f"base_from_camera at joints {', '.join(f'{v:g}' for v in info['joints']['as_given'])} ({info['joints']['convention']}, {info['joints']['unit']}) "
          f"of {info['robot']}, camera on {info['mount_link']} (translation in mm):")
    for row in m:
        print(" ".join(f"{v: .9f}" for v in row))
    if args.out:
        q = info["joints"]
        write_matrix(args.out, base_from_camera, program="cubecal camera-pose",
                     entries=[("valid at", f"the joints {', '.join(f'{v:g}' for v in q['as_given'])} ({q['convention']}, {q['unit']}) of {info['robot']} only")],
                     comment=f"camera pose from {args.mount} (camera on {info['mount_link']})")
        print(f"written to {args.out}")
    if args.report:
        write_json(args.report, info | {"base_from_camera": m.tolist(), "units": {"translation": "mm"}})
    return 0


def add_camera_pose_command(sub: "argparse._SubParsersAction", *, resolver=None) -> None:
    """``cubecal camera-pose --mount FILE --robot NAME|URDF --joints ...``: the camera's pose at any joints."""
    p = sub.add_parser("camera-pose", help="the camera's pose base_from_camera at any joints, from a forearm calibration (mount_from_camera)",
                       description="base_from_camera(q) = base_from_mount(q) @ mount_from_camera, with the arm's forward kinematics from its URDF. "
                                   "Prints the 4x4 (translation in mm); --out writes it as a matrix file.")
    p.add_argument("--mount", required=True, help="the mount_from_camera matrix file (cubecal calibrate --mount-out; translation in mm); a file of another kind is refused")
    add_arm_options(p, joints_help="the joint angles: J1,...,J6 (or a file of them), in --joint-convention and --joint-units", resolver=resolver, required=True)
    p.add_argument("--out", help="matrix file to write (base_from_camera at those joints, translation in mm)")
    p.add_argument("--report", help="JSON file to write (the matrix and what it came from)")
    p.add_argument("--force", action="store_true", help=FORCE_FILES_HELP)
    p.set_defaults(func=_run_camera_pose)
