"""The trust study and the sweep with the GLS stacked fit (``--stacked-fit gls``) and ``--table-candidates``: the same
trials as a Kabsch study of the same seed, the same keys for the folders written before these were options, and a
one-capture trial the same under both fits."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import calib

from sim.cli import main
from sim.studies.trust import draw_trial

from sim.sweeps.trial import run_trial, trial_key

from _docs import page

ZIVID = ("zivid-one-plus-m",)


def test_a_gls_study_draws_the_trials_a_kabsch_study_draws() -> None:
    for t in range(60):
        kabsch, gls = draw_trial(0, t, stacked_fit="kabsch"), draw_trial(0, t, stacked_fit="gls")
        assert kabsch["cell"]["stacked_fit"] == "kabsch" and gls["cell"]["stacked_fit"] == "gls"
        assert {**kabsch["cell"], "stacked_fit": "gls"} == gls["cell"]
        assert {k: v for k, v in kabsch.items() if k not in ("cell", "draw")} == {k: v for k, v in gls.items() if k not in ("cell", "draw")}
        assert {**kabsch["draw"], "stacked_fit": "gls"} == gls["draw"]  # what a redraw draws from: the same but for the fit


def test_the_kabsch_trials_keep_the_keys_they_had_before_the_fit_was_an_option() -> None:
    """At the values trials had before they were factors (Kabsch, one table candidate) the new factors are left out of a
    trial's key, so that a folder written before them resumes; the default fit now (auto) is another trial."""
    for t in range(5):
        cell = draw_trial(0, t, stacked_fit="kabsch")["cell"]
        assert draw_trial(0, t)["cell"]["stacked_fit"] == calib.DEFAULT_STACKED_FIT == "auto"
        assert trial_key({**cell, "stacked_fit": "auto"}, t) != trial_key(cell, t)
        before = {k: v for k, v in cell.items() if k not in ("stacked_fit", "table_candidates")}
        assert trial_key(cell, t) == trial_key(before, t)
        assert trial_key({**cell, "stacked_fit": "gls"}, t) != trial_key(cell, t)
        assert trial_key({**cell, "table_candidates": 3}, t) != trial_key(cell, t)


def test_a_kabsch_folder_is_not_resumed_as_a_gls_study(tmp_path: Path, capfd) -> None:
    out = tmp_path / "trust"
    out.mkdir()
    # A Kabsch study's folder, as cubecal wrote it (so its manifest lists trust.json: the folder is cubecal's to resume).
    with calib.output_folder(out, command="cubecal study trust"):
        calib.write_json(out / "trust.json", {"seed": 0, "cameras": list(ZIVID), "estimator": "model", "format": 1})
    code = main(["study", "trust", "--trials", "1", "--cameras", ZIVID[0], "--stacked-fit", "gls", "--out", str(out)])
    err = capfd.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "stacked fit kabsch" in err[0], err
    assert not (out / "trust.jsonl").exists()


@pytest.mark.parametrize("flag,bad,expected", [("--stacked-fit", "ols", "factor stacked_fit: levels are auto, kabsch, gls"),
                                               ("--table-candidates", "0", "factor table_candidates: levels must be at least 1")])
def test_the_sweeps_new_factors_refuse_bad_levels(tmp_path: Path, capfd, flag: str, bad: str, expected: str) -> None:
    assert main(["sweep", flag, bad, "--trials", "1", "--out", str(tmp_path / "s")]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err
    assert not (tmp_path / "s").exists() or not any((tmp_path / "s").iterdir())


def _row(spec: dict) -> dict:
    return {k: v for k, v in run_trial(spec).items() if k not in ("wall_s", "capture_s")}


@pytest.mark.slow  # four twin trials
def test_one_capture_is_the_same_trial_under_both_fits_and_two_are_not() -> None:
    """Trial 6 of seed 0 (Zivid cameras only) has one capture: GLS is Kabsch there, row for row. Trial 1 has two: the GLS
    fit moves the estimate."""
    one = [draw_trial(0, 6, cameras=ZIVID, stacked_fit=f) for f in ("kabsch", "gls")]
    two = [draw_trial(0, 1, cameras=ZIVID, stacked_fit=f) for f in ("kabsch", "gls")]
    assert one[0]["cell"]["captures"] == 1 and two[0]["cell"]["captures"] == 2
    a, b = (_row(s) for s in one)
    assert a["status"] == "ok" and {k: v for k, v in a.items() if k != "stacked_fit"} == {k: v for k, v in b.items() if k != "stacked_fit"}
    c, d = (_row(s) for s in two)
    assert c["status"] == d["status"] == "ok" and c["captures_used"] == d["captures_used"] == 2
    assert c["error_at_working_point_mm"] != d["error_at_working_point_mm"]


def _write_study(folder: Path, rows: list[dict]) -> None:
    from sim.studies.trust import _write_csv  # noqa: PLC2701 (the study's own writer, so the columns are the study's)

    folder.mkdir()
    _write_csv(folder / "trust.csv", rows)


def _trial(t: int, camera: str, used: int, error: float, within: bool, *, arm: int = 0, status: str = "ok") -> dict:
    return {"trial": t, "seed": 1000 + t, "camera": camera, "status": status, "captures_used": used, "absolute_accuracy": arm,
            "error_at_working_point_mm": error, "work_volume_rms_mm": 2 * error, "predicted_sigma_mm": 0.1 * (t + 1), "within_bound95": within}


def test_trust_compare_pairs_the_trials_and_splits_them_by_the_captures_used(tmp_path: Path) -> None:
    """Four Kinect trials by hand: one capture (the same in both), and three with several, of which B is smaller in two;
    one trial refused by B; the figures worked out by hand."""
    from sim.studies.trust import compare_trust

    k = "kinect360"
    a = [_trial(0, k, 1, 1.0, True), _trial(1, k, 2, 2.0, False), _trial(2, k, 3, 3.0, True, arm=1), _trial(3, k, 2, 1.0, True), _trial(4, k, 2, 5.0, True)]
    b = [_trial(0, k, 1, 1.0, True), _trial(1, k, 2, 1.0, True), _trial(2, k, 3, 2.0, True, arm=1), _trial(3, k, 2, 1.5, False),
         _trial(4, k, 2, 0.0, False, status="refused: x")]
    _write_study(tmp_path / "a", a)
    _write_study(tmp_path / "b", b)
    c = compare_trust(tmp_path / "a", tmp_path / "b")
    assert (c["common"], c["both_calibrated"], c["only_a"], c["only_b"]) == (5, 4, 1, 0)
    d = c["cameras"][k]
    assert d["n"] == 4 and d["n_accurate_arm"] == 3
    assert d["a"]["error_rms_mm"] == pytest.approx(np.sqrt((1 + 4 + 9 + 1) / 4)) and d["b"]["error_rms_mm"] == pytest.approx(np.sqrt((1 + 1 + 4 + 2.25) / 4))
    assert d["a"]["work_volume_median_mm"] == pytest.approx(3.0) and d["b"]["work_volume_median_mm"] == pytest.approx(2.5)
    assert d["a"]["coverage_95"] == 0.75 and d["b"]["coverage_95"] == 0.75
    assert d["a"]["coverage_95_accurate_arm"] == pytest.approx(2 / 3) and d["b"]["coverage_95_accurate_arm"] == pytest.approx(2 / 3)
    assert (d["b_smaller_share"], d["b_same_share"]) == (0.5, 0.25)
    one, several = d["by_captures_used"]["1"], d["by_captures_used"]["2+"]
    assert one["n"] == 1 and one["b_same_share"] == 1.0
    assert several["n"] == 3 and several["b_smaller_share"] == pytest.approx(2 / 3) and several["b_same_share"] == 0.0
    assert several["a"]["coverage_95_accurate_arm"] == 0.5 and several["b"]["coverage_95_accurate_arm"] == 0.5


def test_trust_compare_refuses_studies_of_other_seeds(tmp_path: Path) -> None:
    from calib import InputError
    from sim.studies.trust import compare_trust

    _write_study(tmp_path / "a", [_trial(0, "kinect360", 1, 1.0, True)])
    _write_study(tmp_path / "b", [{**_trial(0, "kinect360", 1, 1.0, True), "seed": 7}])
    with pytest.raises(InputError, match="different trials"):
        compare_trust(tmp_path / "a", tmp_path / "b")


def test_the_readme_states_the_committed_gls_trust_comparison() -> None:
    """The README's figures of the GLS trust study are what ``cubecal study trust-compare assets/trust_model
    assets/trust_gls`` computes from the committed folders (to the digits shown)."""
    from sim.studies.trust import compare_trust

    root = Path(__file__).resolve().parents[1]
    c = compare_trust(root / "assets" / "trust_model", root / "assets" / "trust_gls")
    text = page("results/trust")  # the README's trust figures, moved to the docs' results
    for camera in ("kinect360", "zivid-one-plus-m"):
        g = c["cameras"][camera]["by_captures_used"]["2+"]
        for shown in (f"{g['a']['error_rms_mm']:.3f} mm to {g['b']['error_rms_mm']:.3f} mm", f"{g['a']['work_volume_median_mm']:.3f} mm to {g['b']['work_volume_median_mm']:.3f} mm",
                      f"{100 * g['a']['coverage_95']:.1f} % to {100 * g['b']['coverage_95']:.1f} %", f"smaller in {100 * g['b_smaller_share']:.0f} % of the {g['n']}"):
            assert shown in text, (camera, shown)
    summary = json.loads((root / "assets" / "trust_gls" / "summary.json").read_text())
    assert summary["stacked_fit"] == "gls" and summary["trials"] == 150
