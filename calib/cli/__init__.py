"""The calibrator's command line: ``cubecal calibrate``, ``verify``, ``transform``, ``camera-pose`` and ``target``.

``sim.cli`` builds the whole ``cubecal`` command on these: :class:`CommandParser`, :func:`add_calibrator_commands`,
:func:`refusal_text` (one line on stderr and exit code 2 for a domain error), :func:`check_output` and the
shared option helpers.
"""

from ._main import (
    FORCE_FILES_HELP,
    MAX_CAUSE_CHARS,
    CommandParser,
    add_calibrate_command,
    add_calibrator_commands,
    check_output,
    read_matrix_option,
    refusal_text,
    refuse_overwrite,
)

__all__ = ["CommandParser", "refusal_text", "add_calibrator_commands", "add_calibrate_command", "refuse_overwrite", "check_output", "read_matrix_option",
           "FORCE_FILES_HELP", "MAX_CAUSE_CHARS"]
