"""pytest options of the project's own tests."""

from __future__ import annotations


def pytest_addoption(parser) -> None:
    parser.addoption(
        "--update-golden",
        action="store_true",
        default=False,
        help="write the numbers the golden tests compute into tests/golden.json instead of comparing with it "
        "(after a change that moves them on purpose; update the README in the same commit)",
    )
