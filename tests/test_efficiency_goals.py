"""Issue 29, point 6, on the committed efficiency study (``assets/efficiency``): the default estimator within 1.1 times the
complete bound in every row, or the row named on the results page with a measured reason. Recomputed here from the
trials (``efficiency_trials.csv``), not read from the study's own table, and compared with both."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "assets" / "efficiency"
GOAL = 1.1
#: The rows that miss the goal, each with the reason the results page gives (docs/results/efficiency.md).
MISSED = {("kinect360", "camera random"), ("kinect360", "random")}


def _rows(name: str) -> list[dict]:
    with open(STUDY / name, newline="") as fh:
        return list(csv.DictReader(fh))


def _recomputed() -> dict:
    """Per (camera, noise): the model estimator's RMS error and the RMS of each bound part over its trials, metres."""
    out = {}
    for r in _rows("efficiency_trials.csv"):
        if r["model_status"] != "ok":
            continue
        parts = out.setdefault((r["camera"], r["noise"]), {k: [] for k in ("error", "crlb", "prior", "drift", "complete")})
        for k in parts:
            parts[k].append(float(r[f"model_{k}_m2"]))
    return {key: {k: float(np.sqrt(np.mean(v))) for k, v in parts.items()} for key, parts in out.items()}


def test_the_committed_study_has_the_complete_bound_for_every_row():
    table = {(r["camera"], r["noise"]): r for r in _rows("efficiency.csv") if r["estimator"] == "model"}
    assert set(table) == {(c, n) for c in ("zivid-one-plus-m", "kinect360") for n in ("camera random", "random", "all")}
    recomputed = _recomputed()
    for key, row in table.items():
        r = recomputed[key]
        assert np.isclose(float(row["rms_mm"]), r["error"] * 1e3, rtol=1e-9) and np.isclose(float(row["complete_mm"]), r["complete"] * 1e3, rtol=1e-9), key
        # the complete bound is its parts, added in quadrature trial by trial
        assert np.isclose(r["complete"] ** 2, r["crlb"] ** 2 + r["prior"] ** 2 + r["drift"] ** 2, rtol=1e-9), key


def test_the_default_estimator_is_within_the_goal_of_the_complete_bound_or_the_row_is_explained():
    recomputed = _recomputed()
    page = (ROOT / "docs" / "results" / "efficiency.md").read_text()
    for key, r in recomputed.items():
        ratio = r["error"] / r["complete"]
        if key in MISSED:
            assert ratio > GOAL, f"{key} now meets the goal ({ratio:.3f}): take it out of MISSED and the page's reading"
            assert f"{ratio:.3f}" in page, f"the page does not give {key}'s ratio {ratio:.3f}"
        else:
            assert ratio <= GOAL, f"{key}: the default estimator at {ratio:.3f} times the complete bound, goal {GOAL}"
    # The page's quadrature reading of the Kinect's camera-random row, from the trials.
    k = recomputed[("kinect360", "camera random")]
    excess = np.sqrt(max(k["error"] ** 2 - k["complete"] ** 2, 0.0)) * 1e3
    for value in (f"{k['error'] * 1e3:.4f} mm", f"{k['crlb'] * 1e3:.4f} mm", f"{k['drift'] * 1e3:.4f} mm", f"{excess:.3f} mm"):
        assert value in page, value
