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


def pytest_configure(config) -> None:
    """The folder the workers of this run share (``tests/_twin_cache.py``), made by the controller (or the only process)
    before any worker starts, so every worker inherits its name (and the shared touching programs' folder in it,
    ``sim.cell.touch``); removed when the run ends."""
    import os
    import tempfile

    from _twin_cache import SHARED_ENV

    if not hasattr(config, "workerinput"):
        config._cubecal_shared = tempfile.mkdtemp(prefix="ccs-")  # short: refusals print these paths
        os.environ[SHARED_ENV] = config._cubecal_shared
        # The touching programs too: planned once per run, by the first of the workers (or of their pools) to need each.
        from sim.cell.touch import PROGRAM_CACHE_ENV

        os.environ[PROGRAM_CACHE_ENV] = os.path.join(config._cubecal_shared, "programs")


def pytest_unconfigure(config) -> None:
    import shutil

    folder = getattr(config, "_cubecal_shared", None)
    if folder:
        shutil.rmtree(folder, ignore_errors=True)


def pytest_collection_modifyitems(config, items) -> None:
    """How pytest-xdist (``--dist loadgroup``, pyproject's addopts) spreads the tests over the workers, and in what order.

    - A test with its own ``xdist_group`` mark keeps it (the readers of one heavy case).
    - Any other slow test is a group of its own, so the heavy studies spread over the workers.
    - Every other test is grouped with its module, whose module-scoped fixtures are then made once.
    Slow groups come first: the longest pieces of work start first and the short ones fill in behind them.
    """
    slow_first = []
    for item in items:
        own = item.get_closest_marker("xdist_group")
        slow = item.get_closest_marker("slow") is not None
        if own is None:
            item.add_marker(pytest.mark.xdist_group(item.nodeid if slow else item.module.__name__))
        slow_first.append(not (slow or own is not None))
    order = sorted(range(len(items)), key=lambda i: slow_first[i])  # stable: collection order within each part
    items[:] = [items[i] for i in order]


@pytest.fixture
def no_display(monkeypatch):
    """No display (neither DISPLAY nor WAYLAND_DISPLAY), and any attempt to start a viewer process fails the test."""
    import subprocess

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)

    def no_viewer(*args, **kwargs):
        raise AssertionError(f"a viewer was started without a display: {args}")

    monkeypatch.setattr(subprocess, "Popen", no_viewer)


@pytest.fixture(autouse=True)
def every_refusal_leads_with_a_short_cause(monkeypatch):
    """Every refusal that ``cubecal`` prints in-process during any test: its cause line is at most 200 characters.

    It wraps the one function that formats a refusal (``calib.cli.refusal_text``, as ``sim.cli.commands`` calls it),
    so the rule is checked on every refusal the suite provokes, not only in the tests written for messages.
    """
    import sys

    commands = sys.modules.get("sim.cli.commands")
    if commands is None:  # imported only by tests that run the command line; they import it before running it
        import sim.cli.commands as commands
    from _refusal import assert_refusal

    original = commands.refusal_text
    long_causes: list[str] = []

    def checked(prog: str, exc: BaseException) -> str:
        text = original(prog, exc)
        try:
            assert_refusal(text, prog=prog)
        except AssertionError as failure:
            long_causes.append(str(failure))
        return text

    monkeypatch.setattr(commands, "refusal_text", checked)
    yield
    assert not long_causes, "a refusal's first line broke the rule (tests/_refusal.py):\n" + "\n".join(long_causes)
