"""The docs' "Past the wall, over 10 trials" table (rendered by docs/_ext/results_table.py) against the two sweeps' committed summaries
(``assets/sweeps/wall_kinect_summary.md``, Kabsch, and ``wall_kinect_gls_summary.md``, GLS), cell by cell; and the claim
that with one table candidate the Kabsch cells are the captures sweep's (``captures_kinect_summary.md``) as printed."""

from __future__ import annotations

import os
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


def _wall_directive() -> str:
    """The page's "Past the wall, over 10 trials" table: its results-table directive (rendered from the summaries)."""
    text = page("results/captures")  # the README's table, moved to the docs' results
    sweeps = os.path.relpath(ROOT / "assets" / "sweeps", ROOT / "docs" / "results")  # as the page names them, from its folder
    start = text.index(f"```{{results-table}} {sweeps}/wall_kinect_summary.md {sweeps}/wall_kinect_gls_summary.md")
    return text[start:text.index("```\n", start + 3)]


def test_the_wall_table_is_rendered_from_the_committed_sweeps() -> None:
    """The table is rendered at build time from the two summaries (correct by construction, ``tests/test_docs_results.py``
    checks the rendering); here: that each column reads the summary and table candidates its header names, and that
    the rendered rows are the summaries' cells."""
    import sys

    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    import results_table

    block = _wall_directive().splitlines()
    options = dict(line[1:].split(": ", 1) for line in block if line.startswith(":"))
    body = [line for line in block if line.startswith("|")]
    assert options["pivot"] == "file, table_candidates" and options["index"] == "captures, absolute_accuracy"
    header, template = [c.strip() for c in body[0].strip("|").split("|")], [c.strip() for c in body[2].strip("|").split("|")]
    names = {"Kabsch": COLUMNS[0], "Kabsch, `--table-candidates 3`": COLUMNS[1], "GLS": COLUMNS[2], "GLS, `--table-candidates 3`": COLUMNS[3]}
    for label, cell in zip(header[1:], template[1:], strict=True):
        name, candidates = names[label]
        assert cell == (f"{{{name[:-3]}[{candidates}][unseen-pose RMS mm (median, 10-90 %)]}}, "
                        f"{{{name[:-3]}[{candidates}][within predicted 95 %]}}"), (label, cell)
    rendered = results_table.render_markdown(
        body, [results_table.load(SWEEPS / name) for name in ("wall_kinect_summary.md", "wall_kinect_gls_summary.md")],
        index=options["index"], pivot=options["pivot"], labels=options["labels"],
        file_stems=["wall_kinect_summary", "wall_kinect_gls_summary"])
    rows = {parts[0]: parts[1:] for line in rendered.splitlines()[2:]
            for parts in [[p.strip() for p in line.strip("|").split("|")]]}
    assert set(rows) == set(ROWS)
    summaries = {name: _summary_cells(name) for name, _ in COLUMNS}
    for label, cell in ROWS.items():
        for shown, (name, candidates) in zip(rows[label], COLUMNS, strict=True):
            rms, within = summaries[name][f"{cell}, table_candidates={candidates}"]
            assert shown == f"{rms}, {within}", (label, name, candidates, shown)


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
