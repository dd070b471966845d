"""Issue 29's goals, read from the committed trust study (``assets/trust/summary.json``): the study is the one the
issue asks for (500 trials, a seed other than 0, set-up failures redrawn, the arm and the scale drawn), and it meets
every goal. The figures are recomputed from its rows (``trust.csv`` is the study's own output) rather than trusted."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TRUST = ROOT / "assets" / "trust"
#: The same study with 12-frame Kinect scans (issue 30) and the prior of issue 31, before a noisy scan grew.
TRUST_12_FRAMES = ROOT / "assets" / "trust_12frames"
#: The same study at today's defaults: 12-frame Kinect scans that grow to 24 frames when the first frame is noisy.
TRUST_GROWN = ROOT / "assets" / "trust_grown"


def _summary(folder: Path = TRUST) -> dict:
    return json.loads((folder / "summary.json").read_text())


def _rows(folder: Path = TRUST) -> list[dict]:
    with (folder / "trust.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_the_committed_study_is_the_one_issue_29_asks_for() -> None:
    s = _summary()
    assert s["trials"] == 500 and s["seed"] != 0
    assert "setup_redraws" in s and "sharpness" in s and s["goals"]["levels_of"] == ["camera", "robot", "absolute_accuracy", "noise_scale"]


def _assert_goals(folder: Path) -> None:
    s, rows = _summary(folder), _rows(folder)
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


def test_the_committed_study_meets_the_goals() -> None:
    _assert_goals(TRUST)


def test_the_same_study_with_12_frame_scans_is_that_command() -> None:
    s = _summary(TRUST_12_FRAMES)
    assert s["trials"] == 500 and s["seed"] == _summary()["seed"]
    rows = [json.loads(line) for line in (TRUST_12_FRAMES / "trust.jsonl").read_text().splitlines()]
    assert len(rows) == 500
    assert {r["frames"] for r in rows if r["camera"] == "kinect360"} == {12}
    before = [json.loads(line) for line in (TRUST / "trust.jsonl").read_text().splitlines()]
    assert {r["frames"] for r in before if r["camera"] == "kinect360"} == {24}  # the study above: 24-frame scans


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="issue 30's 12-frame Kinect scans, before a noisy scan grew: 19 of 500 trials refused (3.8 %, goal under 2 %), 18 of them Kinect "
                   "scans at 2.4-3 times the datasheet's noise, and 97.1 % within the 95 % bound (goal 93-97 %); the 24-frame study "
                   "above met every goal. Strict: once a change meets the goals again, this fails and the docs must follow.")
def test_the_same_study_with_12_frame_scans_meets_the_goals() -> None:
    _assert_goals(TRUST_12_FRAMES)


def test_the_same_study_at_todays_defaults_is_that_command_with_scans_that_grow() -> None:
    """The same seed and cells as the studies above (each trial's camera, noise scale and arm), 12-frame Kinect scans
    that go on to 24 frames exactly where the first frame measured more than twice the datasheet's noise (the rows'
    ``scan_frames`` and ``scan_noise_scale``, the refused trials' too), and the summary's count of them recomputed."""
    from sim.twin.capture import ScanOptions

    s = _summary(TRUST_GROWN)
    assert s["trials"] == 500 and s["seed"] == _summary()["seed"]
    rows = [json.loads(line) for line in (TRUST_GROWN / "trust.jsonl").read_text().splitlines()]
    before = {r["trial"]: r for r in (json.loads(line) for line in (TRUST_12_FRAMES / "trust.jsonl").read_text().splitlines())}
    assert len(rows) == 500 and all((r["camera"], r["noise_scale"], r["absolute_accuracy"]) == (before[r["trial"]]["camera"], before[r["trial"]]["noise_scale"],
                                                                                           before[r["trial"]]["absolute_accuracy"]) for r in rows)
    scan = ScanOptions()
    kinect = [r for r in rows if r["camera"] == "kinect360"]
    assert {(r["frames"], r["noisy_frames"]) for r in kinect} == {(scan.frames, scan.noisy_frames)}
    for r in kinect:
        assert r["scan_frames"] == (scan.noisy_frames if r["scan_noise_scale"] > scan.noisy_above else scan.frames), r["trial"]
    assert all(r["scan_frames"] is None for r in rows if r["camera"] != "kinect360")
    grown = [r for r in kinect if r["scan_frames"] > r["frames"]]
    assert 0 < len(grown) < len(kinect)
    assert s["scans"]["fused"] == len(kinect) and s["scans"]["grown"] == len(grown)
    assert s["scans"]["refused_grown"] == sum(r["status"] != "ok" for r in grown)


def test_the_same_study_at_todays_defaults_meets_the_goals() -> None:
    _assert_goals(TRUST_GROWN)
