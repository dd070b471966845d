"""The calibrator's command line: ``cubecal calibrate``, ``verify``, ``transform``, ``camera-pose`` and ``target``.

``sim.cli`` builds the whole ``cubecal`` command on these: :class:`CommandParser`, :func:`add_calibrator_commands`,
:func:`refusal_text` (one line on stderr and exit code 2 for a domain error), :func:`check_output` and the
shared option helpers. ``_common`` holds what every command shares, ``_arm`` the options of a camera on the arm,
``_main`` the commands; each imports only the ones below it.
"""

from ._common import FORCE_FILES_HELP, MAX_CAUSE_CHARS, CommandParser, check_output, read_matrix_option, refusal_text, refuse_overwrite
from ._main import add_calibrate_command, add_calibrator_commands

__all__ = ["CommandParser", "refusal_text", "add_calibrator_commands", "add_calibrate_command", "refuse_overwrite", "check_output", "read_matrix_option",
           "FORCE_FILES_HELP", "MAX_CAUSE_CHARS"]
