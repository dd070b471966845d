"""Every figure the README and the docs site show can be drawn again from committed data (issue 27, "Regenerate the
committed figures"): a sweep's figure has its trials committed beside it (``cubecal sweep --replot`` redraws it from them),
a study's figure is one that ``cubecal study STUDY --replot`` redraws from its folder (``tests/test_replot.py`` runs each),
and the rest are made by a command from committed inputs. A figure of a run whose trials were not kept cannot be shown."""

from __future__ import annotations

import re
from pathlib import Path

from test_replot import STUDIES

ROOT = Path(__file__).resolve().parents[1]
#: A Markdown image: ![alt](path.png); the alt text may hold parentheses, the path may not.
IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+\.png)\)")
#: Figures a command draws from committed inputs, and the test that runs it.
MADE_BY_A_COMMAND = {
    "assets/demo/summary.png": "cubecal demo (tests/test_teaching.py checks its three panels)",
    "assets/target.png": "cubecal target --figure (tests/test_cli_polish.py)",
}


def shown_figures() -> dict[str, list[str]]:
    """Repository path of every PNG the README and the docs' pages show -> the pages that show it."""
    shown: dict[str, list[str]] = {}
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        if "_build" in page.parts:
            continue
        for target in IMAGE.findall(page.read_text()):
            path = (page.parent / target).resolve().relative_to(ROOT).as_posix()
            shown.setdefault(path, []).append(page.relative_to(ROOT).as_posix())
    return shown


def redrawable_from(path: str) -> str | None:
    """How the figure at ``path`` is drawn again from committed data, or None."""
    if path in MADE_BY_A_COMMAND:
        return MADE_BY_A_COMMAND[path]
    figure = ROOT / path
    if figure.parent == ROOT / "assets" / "sweeps":
        trials = [p for p in figure.parent.glob("*_trials.parquet") if figure.stem.startswith(p.name[: -len("_trials.parquet")])]
        return f"cubecal sweep --replot from {trials[0].name}" if trials else None
    for study, folder, figures in STUDIES:
        if figure.parent == ROOT / "assets" / folder and figure.name in figures:
            return f"cubecal study {study} --replot"
    return None


def test_the_docs_show_figures():
    shown = shown_figures()
    assert "assets/demo/summary.png" in shown and len(shown) >= 10, shown
    for path in shown:
        assert (ROOT / path).is_file(), f"{path}, shown by {shown[path]}, is not in the repository"


def test_every_figure_shown_can_be_drawn_again_from_committed_data():
    missing = {path: pages for path, pages in shown_figures().items() if redrawable_from(path) is None}
    assert not missing, f"figures shown whose data is not committed (no trials, no --replot): {missing}"


def test_a_figure_without_its_trials_is_caught(tmp_path):
    """The rule itself: a sweep figure whose trials are not committed is not redrawable; one with them is."""
    assert redrawable_from("assets/sweeps/captures_defaults.png").endswith("captures_defaults_trials.parquet")
    assert redrawable_from("assets/sweeps/no_such_sweep.png") is None
    assert redrawable_from("assets/trust/reliability.png") == "cubecal study trust --replot"
    assert redrawable_from("assets/trust/summary.png") is None
