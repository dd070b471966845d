"""The README's "Past the wall, over 10 trials" table against the two sweeps' committed summaries
(``assets/sweeps/wall_kinect_summary.md``, Kabsch, and ``wall_kinect_gls_summary.md``, GLS), cell by cell; and the claim
that with one table candidate the Kabsch cells are the captures sweep's (``captures_kinect_summary.md``) as printed."""

from __future__ import annotations

import re
from pathlib import Path

from _docs import page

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
    text = page("results/captures")  # the README's table, moved to the docs' results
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


def _trials(name: str) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(SWEEPS / name).to_pylist()


def test_the_readme_counts_are_the_committed_trials() -> None:
    """The README's counts under the table, and under "Does the bound hold?", recounted from the two sweeps' committed
    trials (``wall_kinect_trials.parquet`` and ``wall_kinect_gls_trials.parquet``, the sweeps' ``trials.parquet``)."""
    text = " ".join(page("results/captures", "results/trust").split())
    kabsch, gls = _trials("wall_kinect_trials.parquet"), _trials("wall_kinect_gls_trials.parquet")
    assert len(kabsch) == len(gls) == 80 and all(r["status"] == "ok" for r in kabsch + gls)

    def rows(trials, **where):
        return [r for r in trials if all(r[k] == v for k, v in where.items())]

    # One candidate: the second pose's scan is refused in every trial; three: it is let in in some.
    assert all(r["captures_used"] == r["captures"] - (1 if r["captures"] > 1 else 0) for r in rows(kabsch, table_candidates=1))
    let_in = [sum(r["captures_used"] == 2 for r in rows(kabsch, captures=2, table_candidates=3, absolute_accuracy=a)) for a in (0, 1)]
    assert f"in {let_in[0]} of 10 trials with the arm accurate and {let_in[1]} of 10 with its absolute accuracy on" in text
    # Every miss of the bound in the 2-capture cells is a trial that used the second capture.
    covered = []
    for trials in (kabsch, gls):
        two = rows(trials, captures=2, table_candidates=3)
        assert all(r["within_bound95"] for r in two if r["captures_used"] == 1)
        for a in (0, 1):
            used = [r for r in two if r["captures_used"] == 2 and r["absolute_accuracy"] == a]
            covered.append(f"{sum(r['within_bound95'] for r in used)} of {len(used)}")
    assert f"the bound covered {covered[0]} and {covered[1]} under Kabsch, and {covered[2]} and {covered[3]} under GLS" in text
    # Under GLS, the trials that used more than one capture.
    multi = [r for r in gls if r["captures_used"] > 1]
    acc = [[r for r in multi if r["absolute_accuracy"] == a] for a in (0, 1)]
    assert f"add {len(multi)} Kinect trials under GLS that used more than one capture" in text
    assert f"the bound covered {sum(r['within_bound95'] for r in acc[0])} of {len(acc[0])}" in text
    assert (f"it covered {sum(r['within_bound95'] for r in acc[1])} of {len(acc[1])}, and "
            f"{sum(r['within_bound95_arm'] for r in acc[1])} of {len(acc[1])} had the arm's accuracy been stated") in text
