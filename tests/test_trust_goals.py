"""Issue 29's goals, read from the committed trust study (``assets/trust/summary.json``): the study is the one the
issue asks for (500 trials, a seed other than 0, set-up failures redrawn, the arm and the scale drawn), and it meets
every goal. The figures are recomputed from its rows (``trust.csv`` is the study's own output) rather than trusted."""

from __future__ import annotations

import csv
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TRUST = ROOT / "assets" / "trust"


def _summary() -> dict:
    return json.loads((TRUST / "summary.json").read_text())


def _rows() -> list[dict]:
    with (TRUST / "trust.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_the_committed_study_is_the_one_issue_29_asks_for() -> None:
    s = _summary()
    assert s["trials"] == 500 and s["seed"] != 0
    assert "setup_redraws" in s and "sharpness" in s and s["goals"]["levels_of"] == ["camera", "robot", "absolute_accuracy", "noise_scale"]


def test_the_committed_study_meets_the_goals() -> None:
    s, rows = _summary(), _rows()
    assert len(rows) == s["trials"]
    ok = [r for r in rows if r["status"] == "ok"]
    refused = len(rows) - len(ok)
    inside = [r["within_bound95"] == "True" for r in ok]
    coverage = sum(inside) / len(ok)
    assert abs(coverage - s["coverage_95"]) < 1e-12
    assert 0.93 <= coverage <= 0.97, coverage
    assert refused < 0.02 * len(rows), refused
    beyond = [r for r in ok if r["verdict"] == "ok" and float(r["error_at_working_point_mm"]) > 3.0 * float(r["predicted_sigma_mm"])]
    assert not beyond, [r["trial"] for r in beyond]
    for name, levels in s["coverage_by_factor"].items():
        if name in s["goals"]["levels_of"]:
            for level, d in levels.items():
                assert d["coverage"] >= 0.90, (name, level, d)
    assert s["goals_met"] is True
    assert s["sharpness"]["all"]["bound95_median_mm"] > 0
