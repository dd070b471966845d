"""Issue 31's goals, read from the committed drift study (``assets/drift``): recomputed from its rows (``drift_trials.csv``,
one row per check), not taken from its summary, and compared with the summary it wrote.

- false alarms (a check of an unmoved camera that says ``moved``) at most 5 %, for both cameras;
- a 2 mm bump of the Zivid detected in at least 95 % of its checks;
- the smallest bump detected in 95 % of the checks, per camera (reported; it must exist for the Zivid's translations);
- the estimated move within its bound of the true one in at least 90 % of the checks.
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DRIFT = ROOT / "assets" / "drift"
CAMERAS = ("zivid-one-plus-m", "kinect360")


def _rows() -> list[dict]:
    with (DRIFT / "drift_trials.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_the_committed_drift_study_is_the_one_issue_31_asks_for() -> None:
    s = json.loads((DRIFT / "summary.json").read_text())
    assert s["seeds"] >= 20 and sorted(s["cameras_run"]) == sorted(CAMERAS)
    assert (DRIFT / "drift.png").is_file() and (DRIFT / "drift.csv").is_file()


def _checked() -> tuple[dict, list[dict], dict]:
    s, rows = json.loads((DRIFT / "summary.json").read_text()), _rows()
    checked = [r for r in rows if r["verdict"] in ("holds", "moved", "cannot tell")]
    assert len(checked) >= 0.95 * len(rows)
    by = defaultdict(list)
    for r in checked:
        by[(r["camera"], float(r["bump_mm"]), float(r["bump_deg"]))].append(r["detected"] == "True")
    return s, checked, by


def _camera_goals(camera: str) -> None:
    s, checked, by = _checked()
    still = by[(camera, 0.0, 0.0)]
    assert len(still) >= 20
    false_alarm = sum(still) / len(still)
    assert abs(false_alarm - s["cameras"][camera]["false_alarm"]) < 1e-12
    assert false_alarm <= 0.05, (camera, false_alarm)
    mine = [r for r in checked if r["camera"] == camera]
    within = sum(r["within_bound"] == "True" for r in mine) / len(mine)
    assert within >= 0.90, (camera, within)


def test_the_committed_drift_study_meets_the_zivids_goals() -> None:
    _camera_goals("zivid-one-plus-m")
    s, _, by = _checked()
    zivid_2mm = by[("zivid-one-plus-m", 2.0, 0.0)]
    assert sum(zivid_2mm) / len(zivid_2mm) >= 0.95
    sizes = sorted(t for (c, t, d) in by if c == "zivid-one-plus-m" and d == 0.0 and t > 0 and sum(by[(c, t, d)]) >= 0.95 * len(by[(c, t, d)]))
    assert sizes and sizes[0] == s["cameras"]["zivid-one-plus-m"]["smallest_translation_detected_95_mm"]


def test_the_committed_drift_study_meets_the_kinects_goals() -> None:
    _camera_goals("kinect360")
    s, _, by = _checked()
    # Reported, as the issue asks: the smallest turn seen in 95 % of checks (its shifts are not, up to 5 mm: a coarse check).
    turns = sorted(d for (c, t, d) in by if c == "kinect360" and t == 0.0 and d > 0 and sum(by[(c, t, d)]) >= 0.95 * len(by[(c, t, d)]))
    assert turns and turns[0] == s["cameras"]["kinect360"]["smallest_rotation_detected_95_deg"]
