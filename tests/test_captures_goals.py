"""Issue 29, point 5's goals, read from the committed captures sweep with the default options
(``assets/sweeps/captures_defaults_*``: ``cubecal sweep --camera zivid-one-plus-m,kinect360 --captures 1,2,4,8 --trials 20
--seed 1``). The medians are recomputed from the sweep's rows (``trials.parquet``, the sweep's own output) and compared
with its summary, then with the goals: the Kinect's median error at unseen poses at least 1.4 times lower with 4
captures than with 1 and 2 times lower with 8; the Zivid's never worse with more captures. The captures page
(``docs/results/captures.md``) states the ratios it reads from this sweep; they must be these."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "assets" / "sweeps"
CAPTURES = (1, 2, 4, 8)


def _medians() -> dict[tuple[str, int], float]:
    import pyarrow.parquet as pq

    rows = pq.read_table(SWEEPS / "captures_defaults_trials.parquet").to_pylist()
    out = {}
    for camera in ("zivid-one-plus-m", "kinect360"):
        for k in CAPTURES:
            values = [r["unseen_pose_rms_mm"] for r in rows if r["camera"] == camera and r["captures"] == k]
            assert len(values) == 20 and all(r["status"] == "ok" for r in rows if r["camera"] == camera and r["captures"] == k)
            out[camera, k] = float(np.median(values))
    return out


def test_the_committed_sweep_runs_the_defaults_and_its_summary_is_its_rows() -> None:
    sweep = json.loads((SWEEPS / "captures_defaults_sweep.json").read_text())["spec"]
    assert sweep["levels"] == {"camera": ["zivid-one-plus-m", "kinect360"], "captures": list(CAPTURES)} and sweep["trials"] == 20
    summary = json.loads((SWEEPS / "captures_defaults_summary.json").read_text())
    medians = _medians()
    for cell in summary["cells"]:
        key = (cell["cell"]["camera"], cell["cell"]["captures"])
        assert abs(cell["unseen_pose_rms_mm"]["median"] - medians[key]) < 1e-12, key
    # Every factor but the two varied at its default: the defaults' fit (auto), estimator (model), 12 frames.
    fixed = (SWEEPS / "captures_defaults_summary.md").read_text()
    for line in ("- stacked_fit: auto (default)", "- estimator: model (default)", "- frames: 12 (default)", "- table_candidates: 1 (default)"):
        assert line in fixed, line


def test_more_captures_help_as_issue_29_asks() -> None:
    m = _medians()
    assert m["kinect360", 1] / m["kinect360", 4] >= 1.4
    assert m["kinect360", 1] / m["kinect360", 8] >= 2.0
    zivid = [m["zivid-one-plus-m", k] for k in CAPTURES]
    assert all(b <= a for a, b in zip(zivid, zivid[1:])), zivid


def test_the_captures_page_states_the_sweeps_ratios() -> None:
    m = _medians()
    page = (ROOT / "docs" / "results" / "captures.md").read_text()
    for k in (4, 8):
        stated = re.search(rf"([\d.]+) times lower with {k} captures", page)
        assert stated is not None, k
        assert stated[1] == f"{m['kinect360', 1] / m['kinect360', k]:.2f}", (k, stated[1])
