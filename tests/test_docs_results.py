"""The results pages' tables are rendered from the committed study outputs (``docs/_ext/results_table.py``).

Issue 27's done-when: every results table on the site changes when its ``summary.json`` or CSV changes and the site
is rebuilt. Checked here on a tiny Sphinx project (myst-parser and the directive, a few seconds): a copy of a committed
CSV and of a committed ``summary.json``, built; one number changed in each copy, rebuilt incrementally; the rendered
HTML cells must have changed to the new numbers and nothing else. And: no results page keeps a typed table, except
those whose numbers come from the demos (checked against ``tests/golden.json`` by ``tests/test_golden.py``) or from a
command with no committed output, each listed below with its reason.
"""

from __future__ import annotations

import csv
import html
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from _docs import DOCS, ROOT

sys.path.insert(0, str(DOCS / "_ext"))
import results_table  # noqa: E402  (docs/_ext is not a package)

#: The typed tables a results page may keep: (page, header row) -> why its numbers are not rendered from an asset.
TYPED = {
    ("calibration-error.md", "| | Zivid ONE+ M | Kinect 360 |"): "golden: study all (tests/test_golden.py)",
    ("error-budget.md", "| source | Zivid ONE+ M | Kinect 360 |"): "golden: study all (tests/test_golden.py)",
    ("repeatability.md", "| | median | 10–90 % | share in the paper's band | paper |"): "golden: study all",
    ("captures.md", "| | Zivid, 1 capture | Kinect, 1 capture | Zivid, 4 captures | Kinect, 4 captures |"): "golden: demos",
    ("captures.md", "| | Kabsch | Kabsch, `--table-candidates 3` | GLS | GLS, `--table-candidates 3` |"): "golden: demos",
    ("captures.md", "| | Zivid, 4 captures, Kabsch | Zivid, 4 captures, GLS | Kinect, 4 captures, Kabsch | Kinect, 4 captures, GLS |"):
        "golden: demos",
    ("peers.md", "| method | Zivid, 5 poses (cubecal: 1 capture) | Zivid, 10 poses (cubecal: 4 captures) | Kinect, 5 poses "
                 "(cubecal: 1 capture) | Kinect, 10 poses (cubecal: 4 captures) |"): "golden: peers quick",
    ("peers.md", "| method | touches | poses | captures / images |"): "no numbers measured: each method's cost",
    ("speed.md", "| figure | value |"): "cubecal bench: timings of this machine, no committed output",
    ("speed.md", "| stage, per frame | seconds |"): "cubecal bench: timings of this machine, no committed output",
}


def _require_docs_tools() -> None:
    missing = [m for m in ("sphinx", "myst_parser") if importlib.util.find_spec(m) is None]
    if missing:
        if os.environ.get("CUBECAL_REQUIRE_DOCS") == "1":
            pytest.fail(f"CUBECAL_REQUIRE_DOCS=1 but {', '.join(missing)} not installed: pip install -c requirements.lock -e '.[docs]'")
        pytest.skip(f"the docs extra is not installed ({', '.join(missing)})")


def _tables(page_html: str) -> list[list[list[str]]]:
    """Each rendered results table of a page: its rows, each a list of cell texts (header row first)."""
    tables = []
    for block in re.findall(r'<div class="results-table[^"]*">(.*?)</table>', page_html, re.S):
        rows = []
        for row in re.findall(r"<tr.*?</tr>", block, re.S):
            rows.append([html.unescape(re.sub(r"<[^>]+>", "", c)).strip() for c in re.findall(r"<t[hd].*?</t[hd]>", row, re.S)])
        tables.append(rows)
    return tables


PAGE = """# Tiny

```{results-table} assets/efficiency.csv
:index: camera, noise
:pivot: estimator
:filter: camera == zivid-one-plus-m
| noise | intersect | model |
|---|---|---|
| {noise} | {intersect[ratio]:.3f} ± {intersect[ratio_se]:.3f} | {model[ratio]:.3f} |
```

```{results-table} assets/summary.json
| | all {calibrated} |
|---|---|
| within the 95 % bound | {coverage_95:.1p} % |
| `ok` beyond 3σ | {ok_beyond_3sigma} |
```
"""


def _build(src: Path, out: Path) -> str:
    subprocess.run([sys.executable, "-m", "sphinx", "-W", "-q", "-b", "html", str(src), str(out)], check=True,
                   capture_output=True, text=True, cwd=src)
    return (out / "index.html").read_text()


def _touch_later(path: Path) -> None:
    stat = path.stat()  # an incremental build compares modification times: make the change visible at any resolution
    os.utime(path, (stat.st_atime + 10, stat.st_mtime + 10))


def test_a_rebuilt_site_shows_the_changed_numbers(tmp_path: Path) -> None:
    _require_docs_tools()
    src, out = tmp_path / "src", tmp_path / "out"
    (src / "assets").mkdir(parents=True)
    shutil.copy(ROOT / "assets" / "efficiency" / "efficiency.csv", src / "assets" / "efficiency.csv")
    shutil.copy(ROOT / "assets" / "trust" / "summary.json", src / "assets" / "summary.json")
    (src / "conf.py").write_text(f"import sys\nsys.path.insert(0, {str(DOCS / '_ext')!r})\n"
                                 "extensions = ['myst_parser', 'results_table']\nexclude_patterns = ['_build']\n")
    (src / "index.md").write_text(PAGE)

    # The expectation, read independently of the directive: the committed files' numbers, formatted as the page asks.
    with (src / "assets" / "efficiency.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["camera"] == "zivid-one-plus-m"]
    summary = json.loads((src / "assets" / "summary.json").read_text())
    before = _tables(_build(src, out))
    assert len(before) == 2
    zivid_random_model = next(r for r in rows if r["noise"] == "camera random" and r["estimator"] == "model")
    assert before[0][1] == ["camera random",
                            f"{float(next(r for r in rows if r['noise'] == 'camera random' and r['estimator'] == 'intersect')['ratio']):.3f}"
                            f" ± {float(next(r for r in rows if r['noise'] == 'camera random' and r['estimator'] == 'intersect')['ratio_se']):.3f}",
                            f"{float(zivid_random_model['ratio']):.3f}"]
    assert [r[0] for r in before[0][1:]] == [r["noise"] for r in rows if r["estimator"] == "intersect"]  # Kinect filtered out
    assert before[1] == [["", f"all {summary['calibrated']}"], ["within the 95 % bound", f"{100 * summary['coverage_95']:.1f} %"],
                         ["ok beyond 3σ", str(summary["ok_beyond_3sigma"])]]

    # One number changed in each copy, then an incremental rebuild (no -E: the files are the page's dependencies).
    text = (src / "assets" / "efficiency.csv").read_text()
    assert text.count(zivid_random_model["ratio"]) == 1
    (src / "assets" / "efficiency.csv").write_text(text.replace(zivid_random_model["ratio"], "1.23456"))
    summary["coverage_95"] = 0.5
    (src / "assets" / "summary.json").write_text(json.dumps(summary))
    for name in ("efficiency.csv", "summary.json"):
        _touch_later(src / "assets" / name)
    after = _tables(_build(src, out))

    changed = {(t, r, c) for t in range(2) for r in range(len(before[t])) for c in range(len(before[t][r]))
               if before[t][r][c] != after[t][r][c]}
    assert changed == {(0, 1, 2), (1, 1, 1)}, changed
    assert after[0][1][2] == "1.235" and after[1][1][1] == "50.0 %"


def test_a_key_the_data_lacks_fails_the_build_and_says_which() -> None:
    data = [results_table.load(ROOT / "assets" / "efficiency" / "efficiency.csv")]
    with pytest.raises(results_table.TableDataError, match=r"cell '\{rms\}': no key 'rms' in the data"):
        results_table.render_markdown(["| a |", "|---|", "| {rms} |"], data)
    with pytest.raises(results_table.TableDataError, match=r"filter key 'cam' is in no record"):
        results_table.render_markdown(["| a |", "|---|", "| {camera} |"], data, filter_expr="cam == kinect360")
    with pytest.raises(results_table.TableDataError, match=r"no record is left to show"):
        results_table.render_markdown(["| a |", "|---|", "| {camera} |"], data, filter_expr="camera == nikon")


def test_a_parquet_and_a_sweep_summary_render_their_cells(tmp_path: Path) -> None:
    """The two other readers, against the files read by another route (pyarrow; the summary's own table lines)."""
    import pyarrow.parquet as pq

    trials = pq.read_table(ROOT / "assets" / "sweeps" / "wall_kinect_trials.parquet").to_pylist()
    md = results_table.render_markdown(
        ["| trial | used |", "|---|---|", "| {trial} | {captures_used} |"],
        [results_table.load(ROOT / "assets" / "sweeps" / "wall_kinect_trials.parquet")],
        filter_expr="captures == 4 and table_candidates == 3 and absolute_accuracy == 0")
    expected = [f"| {r['trial']} | {r['captures_used']} |" for r in trials
                if r["captures"] == 4 and r["table_candidates"] == 3 and r["absolute_accuracy"] == 0]
    assert md.splitlines()[2:] == expected and len(expected) == 10
    summary = ROOT / "assets" / "sweeps" / "kinect_frames_summary.md"
    lines = [line for line in summary.read_text().splitlines() if line.startswith("| frames=")]
    md = results_table.render_markdown(["| frames | rotation |", "|---|---|", "| {frames} | {rotation deg (median)} |"],
                                       [results_table.load(summary)], filter_expr="camera == kinect360")
    assert md.splitlines()[2:] == [f"| {line.split('|')[1].strip()[7:]} | {line.split('|')[6].strip()} |" for line in lines]


def _typed_tables(text: str) -> list[str]:
    """The header row of each Markdown table of a page outside a fenced block (a results-table's body is fenced)."""
    headers, fenced, previous = [], False, False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
            previous = False
            continue
        table = line.startswith("|") and not fenced
        if table and not previous:
            headers.append(line.rstrip())
        previous = table
    return headers


def test_no_results_page_types_a_table_a_committed_asset_holds() -> None:
    found = {(p.name, header) for p in sorted((DOCS / "results").glob("*.md")) for header in _typed_tables(p.read_text())}
    assert found - set(TYPED) == set(), "typed tables on results pages: render them with results-table, or list them in TYPED with why"
    assert set(TYPED) - found == set(), "TYPED lists tables no page has any more"


def test_every_results_table_reads_a_committed_asset() -> None:
    """Each results-table directive of the site names files that are committed study outputs under assets/."""
    directives = []
    for p in sorted(DOCS.rglob("*.md")):
        for m in re.finditer(r"^```\{results-table\} (.+)$", p.read_text(), re.M):
            for argument in m[1].split():
                path = (p.parent / argument).resolve()
                assert path.is_file() and path.is_relative_to(ROOT / "assets"), (p.name, argument)
                directives.append(argument)
    assert len(directives) >= 14  # the results pages' tables, as of this test
