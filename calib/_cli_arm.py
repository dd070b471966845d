"""The calibrator commands' arm options: ``--robot``, ``--joints``, the joints' convention, the mount link; and ``cubecal camera-pose``.

``--robot`` is a URDF path, or a robot name when the command line was built with a resolver (``cubecal``'s
resolves the project's robots: the LR Mate without the twin, a zoo arm with it).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ._captures import JOINT_UNITS, check_joint_limits, parse_joints
from ._errors import InputError
from ._io import write_json, write_matrix
from ._mounted import read_mount_matrix
from ._kinematics import JOINT_CONVENTIONS, UrdfArm, camera_pose, default_joint_convention, urdf_joints_rad

__all__ = ["add_arm_options", "arm_from_args", "joints_from_args", "add_camera_pose_command", "base_from_camera_at"]


def add_arm_options(p: argparse.ArgumentParser, *, joints_help: str, resolver=None) -> None:
    """``--robot``, ``--joints``, ``--joint-convention``, ``--joint-units``, ``--mount-link``, ``--camera-link`` on parser ``p``."""
    g = p.add_argument_group("the arm (a camera on the forearm)")
    g.add_argument("--robot", help="the arm: a URDF file, or a robot name (lrmate200id; ur3, ur5, ur10 with cubecal[twin])")
    g.add_argument("--joints", help=joints_help)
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


def joints_from_args(args: argparse.Namespace, arm: UrdfArm, text: str) -> tuple[np.ndarray, np.ndarray, str, str]:
    """``(as given (n,), URDF radians (n,), convention, unit)`` of a ``--joints`` value on ``arm``.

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
    check_joint_limits(arm, q, where=f"--joints {text!r}", convention=convention, unit=unit)
    return given, q, convention, unit


def _mount_link(args: argparse.Namespace, arm: UrdfArm, file_mount: str | None, source: str) -> str:
    if args.mount_link and file_mount and args.mount_link != file_mount:
        raise InputError(f"--mount-link {args.mount_link} differs from {source}'s mount link {file_mount}; the matrix holds only on its own link")
    link = args.mount_link or file_mount or arm.default_mount_link(args.camera_link)
    arm.fk(np.zeros(len(arm.joint_names)), link)  # an unknown link is refused here, naming the links
    return link


def base_from_camera_at(args: argparse.Namespace) -> tuple[np.ndarray, dict]:
    """``base_from_camera`` (4, 4), metres, at ``--joints`` from ``--mount``, and what it was computed from (for reports)."""
    if not args.robot or not args.joints:
        raise InputError("--mount needs --robot (the arm) and --joints (where it is)")
    arm = arm_from_args(args)
    mount_from_camera, file_mount = read_mount_matrix(args.mount)
    mount_link = _mount_link(args, arm, file_mount, f"mount file {args.mount}")
    given, q, convention, unit = joints_from_args(args, arm, args.joints)
    base_from_camera = camera_pose(arm, mount_from_camera, q, mount_link=mount_link)
    info = {"mount_file": str(args.mount), "robot": arm.name, "urdf": str(arm.source), "mount_link": mount_link,
            "joints": {"convention": convention, "unit": unit, "as_given": given.tolist(), "urdf_deg": np.degrees(q).tolist()}}
    return base_from_camera, info


def _run_camera_pose(args: argparse.Namespace) -> int:
    from .cli import check_output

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
        write_matrix(args.out, base_from_camera, comment=f"camera pose at joints {info['joints']['as_given']} ({info['joints']['convention']}, {info['joints']['unit']}) "
                                                         f"of {info['robot']}, from {args.mount}")
        print(f"written to {args.out}")
    if args.report:
        write_json(args.report, info | {"base_from_camera": m.tolist(), "units": {"translation": "mm"}})
    return 0


def add_camera_pose_command(sub: "argparse._SubParsersAction", *, resolver=None) -> None:
    """``cubecal camera-pose --mount FILE --robot NAME|URDF --joints ...``: the camera's pose at any joints."""
    from .cli import FORCE_FILES_HELP

    p = sub.add_parser("camera-pose", help="the camera's pose base_from_camera at any joints, from a forearm calibration (mount_from_camera)",
                       description="base_from_camera(q) = base_from_mount(q) @ mount_from_camera, with the arm's forward kinematics from its URDF. "
                                   "Prints the 4x4 (translation in mm); --out writes it as a matrix file.")
    p.add_argument("--mount", required=True, help="the mount_from_camera matrix file (cubecal calibrate --mount-out; translation in mm)")
    add_arm_options(p, joints_help="the joint angles: J1,...,J6 (or a file of them), in --joint-convention and --joint-units", resolver=resolver)
    p.add_argument("--out", help="matrix file to write (base_from_camera at those joints, translation in mm)")
    p.add_argument("--report", help="JSON file to write (the matrix and what it came from)")
    p.add_argument("--force", action="store_true", help=FORCE_FILES_HELP)
    p.set_defaults(func=_run_camera_pose)
