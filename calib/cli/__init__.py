"""The calibrator's command line: ``cubecal calibrate``, ``verify``, ``transform``, ``camera-pose``, ``check`` and ``target``.

``sim.cli`` builds the whole ``cubecal`` command on these: :class:`CommandParser`, :func:`add_calibrator_commands`,
:func:`refusal_text` (one line on stderr and exit code 2 for a domain error), :func:`check_output` and the
shared option helpers. ``_common`` holds what every command shares, ``_arm`` the options of a camera on the arm,
``_main`` the commands, ``_check`` the drift check on them; each imports only the ones below it.
"""

from ._common import FORCE_FILES_HELP, MAX_CAUSE_CHARS, CommandParser, check_output, read_matrix_option, refusal_text, refuse_overwrite
from ._check import add_check_command
from ._main import add_calibrate_command
from ._main import add_calibrator_commands as _add_main_commands


def add_calibrator_commands(sub, *, robot_resolver=None) -> None:
    """The calibrator's subcommands on ``sub``: calibrate, verify, camera-pose, transform, then check.

    ``robot_resolver``: a callable from a robot name to its URDF path, for ``--robot NAME`` (without it, ``--robot``
    takes URDF paths only).
    """
    _add_main_commands(sub, robot_resolver=robot_resolver)
    add_check_command(sub, robot_resolver=robot_resolver)


__all__ = ["CommandParser", "refusal_text", "add_calibrator_commands", "add_calibrate_command", "refuse_overwrite", "check_output", "read_matrix_option",
           "FORCE_FILES_HELP", "MAX_CAUSE_CHARS"]
