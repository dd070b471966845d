"""pytest options of the project's own tests."""

from __future__ import annotations

import pytest


def pytest_addoption(parser) -> None:
    parser.addoption(
        "--update-golden",
        action="store_true",
        default=False,
        help="write the numbers the golden tests compute into tests/golden.json instead of comparing with it "
        "(after a change that moves them on purpose; update the README in the same commit)",
    )



@pytest.fixture
def no_display(monkeypatch):
    """No display (neither DISPLAY nor WAYLAND_DISPLAY), and any attempt to start a viewer process fails the test."""
    import subprocess

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)

    def no_viewer(*args, **kwargs):
        raise AssertionError(f"a viewer was started without a display: {args}")

    monkeypatch.setattr(subprocess, "Popen", no_viewer)
