"""The results pages' tables are rendered from the committed study outputs (``docs/_ext/results_table.py``).

Issue 27's done-when: every results table on the site changes when its ``summary.json`` or CSV changes and the site
is rebuilt. Checked here on a tiny Sphinx project (myst-parser and the directive, a few seconds): a copy of a committed
CSV and of a committed ``summary.json``, built; one number changed in each copy, rebuilt incrementally; the rendered
HTML cells must have changed to the new numbers and nothing else. And: no results page keeps a typed table, except
those with no measured numbers, each listed below with its reason. The
tables of the demos' and studies' golden figures are rendered from ``tests/golden.json`` (``tests/test_golden.py``
checks them, rendered, against that file's values).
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
    ("peers.md", "| method | touches | poses | captures / images |"): "no numbers measured: each method's cost",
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
    # (the ratio field of that row only: the complete bound's ratio equals it where the two bounds are the same)
    with (src / "assets" / "efficiency.csv").open(newline="") as f:
        reader = csv.DictReader(f)
        fields, table = reader.fieldnames, list(reader)
    for r in table:
        if r["camera"] == "zivid-one-plus-m" and r["noise"] == "camera random" and r["estimator"] == "model":
            r["ratio"] = "1.23456"
    with (src / "assets" / "efficiency.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(table)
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
    """Each results-table directive of the site names files that are committed study outputs under assets/, or the
    golden file (``tests/golden.json``, committed, and rewritten only by ``pytest tests/test_golden.py --update-golden``)."""
    directives = []
    for p in sorted(DOCS.rglob("*.md")):
        for m in re.finditer(r"^```\{results-table\} (.+)$", p.read_text(), re.M):
            for argument in m[1].split():
                path = (p.parent / argument).resolve()
                assert path.is_file(), f"{p.name} reads {argument}, which is not in the checkout (commit the study's or the bench's output)"
                assert path.is_relative_to(ROOT / "assets") or path == ROOT / "tests" / "golden.json", (p.name, argument)
                directives.append(argument)
    assert len(directives) >= 23  # the results pages' tables, as of this test


def test_a_golden_case_is_selected_by_its_key_and_a_key_the_file_lacks_fails() -> None:
    """``:key:`` picks one case of the golden file (or names several); a case it lacks fails and says which."""
    golden = json.loads((ROOT / "tests" / "golden.json").read_text())
    data = [results_table.load(ROOT / "tests" / "golden.json")]
    md = results_table.render_markdown(["| a | b |", "|---|---|", "| {robot_mean_mm:.4f} | {kinect360 budget all_mm:.2f} |"], data, key="study all")
    assert md.splitlines()[2] == f"| {golden['study all']['robot_mean_mm']:.4f} | {golden['study all']['kinect360 budget all_mm']:.2f} |"
    md = results_table.render_markdown(["| a | b |", "|---|---|", "| {s[robot_mean_mm]} | {z[rotation_error_deg]} |"], data,
                                       key="s = study all; z = demo --estimator intersect zivid-one-plus-m")
    assert md.splitlines()[2] == f"| {golden['study all']['robot_mean_mm']} | {golden['demo --estimator intersect zivid-one-plus-m']['rotation_error_deg']} |"
    with pytest.raises(results_table.TableDataError, match=r"no key 'study al' on the :key: path 'study al' \(keys there: demo "):
        results_table.render_markdown(["| a |", "|---|", "| {robot_mean_mm} |"], data, key="study al")
    with pytest.raises(results_table.TableDataError, match=r"cell '\{robot_mean\}': no key 'robot_mean' in the data"):
        results_table.render_markdown(["| a |", "|---|", "| {robot_mean} |"], data, key="study all")
    with pytest.raises(results_table.TableDataError, match=r"key 'demo zivid-one-plus-m' is not NAME = PATH"):
        results_table.render_markdown(["| a |", "|---|", "| {s} |"], data, key="s = study all; demo zivid-one-plus-m")


def test_a_field_marked_optional_shows_a_dash_where_the_data_lacks_it() -> None:
    data = [{"a": 1.5}]
    md = results_table.render_markdown(["| a | b |", "|---|---|", "| {a?:.2f} | {b?:.2f} |"], data)
    assert md.splitlines()[2] == "| 1.50 | – |"
    with pytest.raises(results_table.TableDataError, match=r"no key 'b' in the data"):
        results_table.render_markdown(["| b |", "|---|", "| {b:.2f} |"], data)


def test_lets_derive_values_from_the_data() -> None:
    """Shares of a sum of squares and a ratio, as the error budget shows them, against the same arithmetic done here."""
    golden = json.loads((ROOT / "tests" / "golden.json").read_text())["study all"]
    data = [results_table.load(ROOT / "tests" / "golden.json")]
    lets = ("parts = {kinect360 budget touch_mm}**2 + {kinect360 budget tcp_mm}**2; share = {kinect360 budget touch_mm}**2 / parts; "
            "ratio = parts**0.5 / {kinect360 budget all_mm}")
    md = results_table.render_markdown(["| share | ratio |", "|---|---|", "| {share:.1p} % | {ratio:.3f} |"], data, key="study all", lets=lets)
    touch, tcp = golden["kinect360 budget touch_mm"], golden["kinect360 budget tcp_mm"]
    assert md.splitlines()[2] == f"| {100 * touch**2 / (touch**2 + tcp**2):.1f} % | {(touch**2 + tcp**2) ** 0.5 / golden['kinect360 budget all_mm']:.3f} |"
    with pytest.raises(results_table.TableDataError, match=r"let 'x': no key 'nothing' in the data"):
        results_table.render_markdown(["| a |", "|---|", "| {x} |"], data, key="study all", lets="x = {nothing} + 1")
    with pytest.raises(results_table.TableDataError, match=r"let 'x': '__import__\(\"os\"\)' is not arithmetic"):
        results_table.render_markdown(["| a |", "|---|", "| {x} |"], data, key="study all", lets='x = __import__("os")')
    with pytest.raises(results_table.TableDataError, match=r"let 'x': no name 'y'"):
        results_table.render_markdown(["| a |", "|---|", "| {x} |"], data, key="study all", lets="x = y + 1; y = 2")
    # Per row, with a pivot: a missing pivot record makes the let a dash.
    rows = [{"m": "a", "c": "z", "v": 2.0}, {"m": "a", "c": "k", "v": 4.0}, {"m": "b", "c": "k", "v": 1.0}]
    md = results_table.render_markdown(["| m | z / k |", "|---|---|", "| {m} | {r:.2f} |"], [rows], index="m", pivot="c",
                                       lets="r = {z[v]} / {k[v]}")
    assert md.splitlines()[2:] == ["| a | 0.50 |", "| b | – |"]


def test_a_json_lines_file_renders_its_figures_by_name(tmp_path: Path) -> None:
    """``cubecal bench``'s output format (``sim/cli/bench.py``'s ``_emit``: one object per line), read by ``.jsonl``."""
    lines = [{"name": "trial_zivid_s", "value": 2.5, "unit": "s", "cores": 2, "repeats": 3, "touch_s": 0.5, "capture_s": 1.25, "calibrate_s": 0.75},
             {"name": "sensor_zivid_fps", "value": 0.7412, "unit": "frames/s", "cores": 2, "pixels": 2_000_000}]
    path = tmp_path / "bench.jsonl"
    path.write_text("".join(json.dumps(line) + "\n" for line in lines) + "\n")  # a trailing blank line is no record
    assert results_table.load(path) == lines
    md = results_table.render_markdown(
        ["| figure | value |", "|---|---|", "| trial (touch {trial_zivid_s[touch_s]:.2f} s) | {trial_zivid_s[value]:.2f} {trial_zivid_s[unit]} |",
         "| sensor | {sensor_zivid_fps[value]:.2f} {sensor_zivid_fps[unit]} |"], [results_table.load(path)], by="name")
    assert md.splitlines()[2:] == ["| trial (touch 0.50 s) | 2.50 s |", "| sensor | 0.74 frames/s |"]
    # As records, too: a filter over the figures' names.
    md = results_table.render_markdown(["| name | unit |", "|---|---|", "| {name} | {unit} |"], [results_table.load(path)],
                                       filter_expr="unit == frames/s")
    assert md.splitlines()[2:] == ["| sensor_zivid_fps | frames/s |"]
    with pytest.raises(results_table.TableDataError, match=r"no key 'trial_kinect_s' in the data"):
        results_table.render_markdown(["| a |", "|---|", "| {trial_kinect_s[value]} |"], [results_table.load(path)], by="name")
    path.write_text(path.read_text() + json.dumps(lines[0]) + "\n")
    with pytest.raises(results_table.TableDataError, match=r"two records have name 'trial_zivid_s'; :by: needs one record per value"):
        results_table.render_markdown(["| a |", "|---|", "| {trial_zivid_s[value]} |"], [results_table.load(path)], by="name")
    path.write_text(json.dumps(lines[0]) + "\n[1, 2]\n")
    with pytest.raises(results_table.TableDataError, match=r"bench.jsonl line 2 is a JSON list, not an object"):
        results_table.load(path)
    path.write_text(json.dumps(lines[0]) + "\n{oops\n")
    with pytest.raises(results_table.TableDataError, match=r"bench.jsonl line 2 is not JSON"):
        results_table.load(path)
