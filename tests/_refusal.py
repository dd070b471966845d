"""What every refusal of the command line looks like, checked in one place.

``prog: error: <cause>`` on the first line of stderr, the cause at most ``calib.cli.MAX_CAUSE_CHARS``
characters, then only indented hint lines; no traceback.
"""

from __future__ import annotations

import re

from calib.cli import MAX_CAUSE_CHARS

# A path's length is the user's, not the message's: a path is counted as its file name.
_PATH = re.compile(r"(?:/[^\s/:;,'\"()]+)+/")


def assert_refusal(err: str, *, prog: str = "cubecal calibrate") -> str:
    """Check ``err`` (a command's stderr) is one refusal of ``prog``; return its cause and hints, one line each."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    errors = [i for i, line in enumerate(lines) if line.startswith(f"{prog}: error: ")]
    assert errors, f"no '{prog}: error:' line on stderr:\n{err}"
    first = errors[0]
    # Warnings may come before the refusal (a deprecated option, say); after it come only its hints.
    assert all(line.startswith(f"{prog}: warning: ") for line in lines[:first]), err
    cause = lines[first].removeprefix(f"{prog}: error: ")
    counted = _PATH.sub("", cause)
    assert len(counted) <= MAX_CAUSE_CHARS, f"the cause is {len(counted)} characters (paths as file names), more than {MAX_CAUSE_CHARS}: {cause}"
    hints = lines[first + 1:]
    assert all(line.startswith("  ") for line in hints), f"after the cause, only indented hint lines:\n{err}"
    return "\n".join([lines[first], *(h.strip() for h in hints)])
