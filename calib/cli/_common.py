"""What every command of the calibrator shares, below them all: the parser class, the one-line refusal, the output
checks (nothing replaced without --force) and reading a matrix option with its kind checked.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from ..errors import InputError
from ..io import MatrixFile, check_output_file, load_matrix, plausibility_warnings

__all__ = ["FORCE_FILES_HELP", "MAX_CAUSE_CHARS", "refusal_text", "refuse_overwrite", "check_output", "CommandParser", "read_matrix_option"]


#: --force of a command that writes named output files.
FORCE_FILES_HELP = ("replace output files that exist (without it, an existing file is refused, saying whether cubecal wrote it); "
                    "each file written is recorded in its folder's cubecal-manifest.json")


MAX_CAUSE_CHARS = 200  # the first line of a refusal: its cause, short enough to read at a glance


def refusal_text(prog: str, exc: BaseException) -> str:
    """What the command line prints for a refusal: ``prog: error: <cause>``, then the message's hint lines.

    A domain error's message leads with its cause on its first line (at most ``MAX_CAUSE_CHARS``
    characters); the lines after it, if any, are hints that fit that cause, printed indented below it.
    """
    lines = [line for line in str(exc).splitlines() if line.strip()] or [exc.__class__.__name__]
    return "\n".join([f"{prog}: error: {lines[0]}", *(f"  {line.strip()}" for line in lines[1:])])


def refuse_overwrite(path: Path, force: bool, what: str) -> None:
    """Refuse an existing ``path`` without --force (naming whether cubecal wrote it); its write is then recorded in its folder's manifest."""
    check_output_file(path, force=force, what=what)


def check_output(path: Path, force: bool, what: str) -> None:
    """Refuse an output that would replace a file without --force, or that cannot be written, before any work."""
    refuse_overwrite(path, force, what)
    if path.is_dir():
        raise InputError(f"{what} {path}: is a folder, expected a file name")
    if not path.parent.exists():
        raise InputError(f"{what} {path}: folder {path.parent} does not exist")


def _warn(command: str, msg: str) -> None:
    print(f"cubecal {command}: warning: {msg}", file=sys.stderr)


# A value that is a list of numbers, the first of them negative: "-9,-32,0,0,10,0" or "-0.1 0.2 0.3". argparse
# takes a token that starts with "-" for an option unless it looks like one negative number; this lets
# ``--joints -9,-32,...`` (and ``--roi -0.2,0.2,...``) work without "=", as a user types them.
_NEGATIVE_NUMBERS = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?([,; ]\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)*[,;]?$")


class CommandParser(argparse.ArgumentParser):
    """cubecal's argument parser: no abbreviated options, and negative number lists taken as values.

    ``allow_abbrev=False``: ``--cloud`` is never read as ``--cloud-units`` on a command that has only the
    latter. Sub-parsers made by :meth:`add_subparsers` are of this class too.
    """

    def __init__(self, *args, **kwargs) -> None:
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBERS


def read_matrix_option(path: str | Path, *, kind: str, option: str, command: str) -> MatrixFile:
    """The matrix file an option names, refused if its header says another kind; a warning if it does not say its kind.

    Raises
    ------
    InputError
        Unreadable, not a rigid 4x4, or of another kind (naming the kind it holds and the option that takes it).
    """
    mf = load_matrix(path, kind=kind, option=option)
    if not mf.kind_checked:
        _warn(command, f"matrix file {mf.path} does not say its kind (no '# kind:' line); read as the {kind} that {option} takes, not checked")
    for w in plausibility_warnings(mf):
        _warn(command, w)
    return mf


def _unchecked_hint(kind_report: dict, option: str) -> str:
    """For a failed verification of a file that does not say its kind (``kind_report`` of :meth:`MatrixFile.kind_report`): what it may be instead."""
    if kind_report["checked"]:
        return ""
    other = "if it holds mount_from_camera, give it to --mount with --robot and --joints" if option == "--matrix" else "if it holds base_from_camera, give it to --matrix"
    return f"; {kind_report['file']} does not say its kind: {other}"
