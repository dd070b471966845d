"""The README's two commands are what CI runs, and the pictures of the README and the docs' target page exist."""

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    blocks = text.split("```")
    code = [b.split("\n", 1)[1].strip() for b in blocks[1::2] if b.startswith(("bash", "sh"))]
    return code[:2]


def test_ci_runs_the_readme_commands():
    setup, tests = _readme_commands()
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert setup in ci and tests in ci, f"README commands {setup!r}, {tests!r} not in .ci/run"
    assert "pytest" in tests and "cubecal demo" in setup


def test_readme_pictures_exist():
    assert "assets/demo/summary.png" in (ROOT / "README.md").read_text()
    page = ROOT / "docs" / "reference" / "target.md"  # the README's target section, moved
    assert os.path.relpath(ROOT / "assets" / "target.png", page.parent) in page.read_text()
    for picture in ("demo/summary.png", "target.png"):
        assert (ROOT / "assets" / picture).stat().st_size > 10_000
