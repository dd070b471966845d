"""The README's "Past the wall, over 10 trials" table against the two sweeps' committed summaries
(``assets/sweeps/wall_kinect_summary.md``, Kabsch, and ``wall_kinect_gls_summary.md``, GLS), cell by cell; and the claim
that with one table candidate the Kabsch cells are the captures sweep's (``captures_kinect_summary.md``) as printed."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "assets" / "sweeps"
ROWS = {"2 captures": "captures=2, absolute_accuracy=0", "2 captures, arm's absolute accuracy on": "captures=2, absolute_accuracy=1",
        "4 captures": "captures=4, absolute_accuracy=0", "4 captures, arm's absolute accuracy on": "captures=4, absolute_accuracy=1"}
#: README column -> (summary file, table candidates)
COLUMNS = (("wall_kinect_summary.md", 1), ("wall_kinect_summary.md", 3), ("wall_kinect_gls_summary.md", 1), ("wall_kinect_gls_summary.md", 3))


def _summary_cells(name: str) -> dict[str, tuple[str, str]]:
    """cell -> (unseen-pose RMS column, within-bound column) of a sweep's summary.md table."""
    cells = {}
    for line in (SWEEPS / name).read_text().splitlines():
        parts = [p.strip() for p in line.strip().strip("|").split("|")]
        if len(parts) == 8 and parts[0].startswith("captures="):
            cells[parts[0]] = (parts[4], parts[6])
    assert cells, name
    return cells


def _readme_table() -> dict[str, list[str]]:
    text = (ROOT / "README.md").read_text()
    start = text.index("**Past the wall, over 10 trials.**")
    rows = {}
    for line in text[start:].splitlines():
        parts = [p.strip() for p in line.strip().strip("|").split("|")]
        if line.startswith("| ") and parts[0] in ROWS:
            rows[parts[0]] = parts[1:]
        elif rows and not line.startswith("|"):
            break
    return rows


def test_the_readme_wall_table_is_the_committed_sweeps() -> None:
    rows = _readme_table()
    assert set(rows) == set(ROWS)
    summaries = {name: _summary_cells(name) for name, _ in COLUMNS}
    for label, cell in ROWS.items():
        for shown, (name, candidates) in zip(rows[label], COLUMNS, strict=True):
            m = re.fullmatch(r"([\d.]+) mm \[([\d.]+)–([\d.]+)\], (\d+) %", shown)
            assert m, (label, shown)
            rms, within = summaries[name][f"{cell}, table_candidates={candidates}"]
            assert rms == f"{m[1]} ({m[2]}-{m[3]})", (label, name, candidates, shown, rms)
            assert within == f"{m[4]} %", (label, name, candidates, shown, within)


def test_one_table_candidate_gives_the_captures_sweeps_kinect_cells() -> None:
    wall, captures = _summary_cells("wall_kinect_summary.md"), _summary_cells("captures_kinect_summary.md")
    for cell in ROWS.values():
        assert wall[f"{cell}, table_candidates=1"] == captures[cell], cell
    # One capture used of two, by either fit, is one capture's Kabsch: the GLS sweep's cells are the Kabsch sweep's.
    gls = _summary_cells("wall_kinect_gls_summary.md")
    for cell in ("captures=2, absolute_accuracy=0", "captures=2, absolute_accuracy=1"):
        assert gls[f"{cell}, table_candidates=1"] == wall[f"{cell}, table_candidates=1"], cell
