"""The repository needs nothing beside it: no test, script or package file names a path outside it (issue 28, item 6).

A fresh clone anywhere runs its own tests: the data the tests need from elsewhere is copied into ``tests/data``
(its README names the source and licence).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# A path that leaves the repository: a parent folder ("../", parents[1].parent), or an absolute path of a
# machine's home, work or install folders.
OUTSIDE = re.compile(r"(?<![\w.])\.\./|parents\[\d\]\.parent|\.parent\.parent\.parent|(?<![\w.])/(?:work|root|home|opt|Users)/")
CHECKED = ("tests", "calib", "sim", "robots", ".ci", "pyproject.toml")
TEXT_SUFFIXES = {".py", ".toml", ".cfg", ".sh", ".txt", ".json", ".urdf", ""}


def _tracked_files() -> list[Path]:
    listed = subprocess.run(["git", "ls-files", "--", *CHECKED], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    return [REPO / name for name in listed if Path(name).suffix in TEXT_SUFFIXES and not name.startswith("tests/data/")]


def test_the_controller_cases_are_in_the_repository() -> None:
    import json

    cases = json.loads((REPO / "tests" / "data" / "fanuc_lrmate200id_r30ib_fk.json").read_text())
    assert len(cases) == 30 and all(len(c["joints"]) == 6 and len(c["end"]) == 16 for c in cases)
    assert "mattj23/lrmate-200id" in (REPO / "tests" / "data" / "README.md").read_text()


def test_no_file_names_a_path_outside_the_repository() -> None:
    files = _tracked_files()
    assert len(files) > 100
    this = Path(__file__).resolve()
    found = [f"{path.relative_to(REPO)}:{n}: {line.strip()[:120]}" for path in files if path != this
             for n, line in enumerate(path.read_text(errors="replace").splitlines(), start=1) if OUTSIDE.search(line)]
    assert not found, "\n".join(found)


def test_the_rule_catches_what_it_means() -> None:
    """The pattern itself: it finds the ways out of a repository, and leaves its own relative paths alone."""
    for bad in ('Path(__file__).resolve().parents[1].parent / "shared"', "open('../shared/reference/x.json')", '"/work/main/assets"', "/root/.cache/x"):
        assert OUTSIDE.search(bad), bad
    for good in ('REPO / "tests" / "data"', "assets/examples/points.txt", "x = a / b", "https://example.org/x", "# metres/second"):
        assert not OUTSIDE.search(good), good
