"""Every Python block of the README and of the docs' pages runs as written: plain blocks as scripts, blocks that define
tests under pytest (the README's Python API section moved to ``docs/howto/python.md`` and ``docs/howto/twin-in-ci.md``).

They run from the checkout's top folder (the pages' paths are relative to it) in a child interpreter, each on
its own, so that a block relying on an earlier one's names fails here as it would for a reader.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from _docs import pages

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [ROOT / "README.md", *pages()]
BLOCKS = [block for source in SOURCES for block in re.findall(r"```python\n(.*?)```", source.read_text(), re.S)]


def test_the_readme_has_python_blocks() -> None:
    assert len(BLOCKS) >= 5
    assert any("def test_" in b and "twin_cell" in b for b in BLOCKS), "the README shows the twin_cell fixture"


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs(index: int, tmp_path: Path) -> None:
    block = BLOCKS[index]
    if "def test_" in block:
        path = tmp_path / f"test_readme_block_{index}.py"
        path.write_text(block)
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir", str(tmp_path), str(path)]
    else:
        cmd = [sys.executable, "-c", block]
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, f"Python block {index} (README or docs) failed:\n{block}\n--- stdout\n{run.stdout[-3000:]}\n--- stderr\n{run.stderr[-3000:]}"
    if "def test_" in block:
        assert re.search(r"\b[1-9][0-9]* passed\b", run.stdout) and "failed" not in run.stdout, run.stdout
