"""``cubecal sweep``: seeds, cells, resuming, and the same rows whatever the executor (in-process, process pool, Dask)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sim.sweeps.trial import LATER_FACTORS

import sim.sweeps.sweep as sweep
from sim.sweeps.sweep import SweepSpec, build_trials, run_sweep
from sim.cli import main

from _twin_cache import COVERAGE_SWEEP_GROUP, COVERAGE_TRIALS, coverage_sweep_rows

SPEC = SweepSpec(levels={"touch_sigma_mm": [0.0, 0.2]}, trials=1, seed=4)
NOT_COMPARED = {"wall_s", "capture_s"}  # timings
#: Coverage: the count of trials within the bound must lie within this many binomial standard deviations of 95 %.
K_BINOMIAL = 4.0


def _comparable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in NOT_COMPARED} for r in rows]


@pytest.fixture(scope="module")
def inline_sweep(tmp_path_factory) -> tuple[Path, list[dict]]:
    out = tmp_path_factory.mktemp("sweep-inline")
    return out, run_sweep(SPEC, out, workers=1, progress=False)


def test_cells_and_seeds_are_reproducible_and_shared_across_cells() -> None:
    spec = SweepSpec(levels={"camera": ["zivid-one-plus-m", "kinect360"], "vertices": [9, 15]}, trials=3, seed=11)
    a, b = build_trials(spec), build_trials(spec)
    assert a == b and len(a) == 4 * 3
    seeds = {(tuple(sorted(s["cell"].items())), s["trial"]): s["seed"] for s in a}
    for t in range(3):
        assert len({v for (c, tt), v in seeds.items() if tt == t}) == 1  # common random numbers across cells
    subsets = [s["vertex_ids"] for s in a if s["cell"]["vertices"] == 9]
    assert all(len(ids) == 9 and len(set(ids)) == 9 and all(1 <= i <= 15 for i in ids) for ids in subsets)
    assert build_trials(SweepSpec(levels=spec.levels, trials=3, seed=12))[0]["seed"] != a[0]["seed"]


def test_a_sweep_writes_rows_summary_and_figures(inline_sweep) -> None:
    import pyarrow.parquet as pq

    out, rows = inline_sweep
    table = pq.read_table(out / "trials.parquet").to_pylist()
    assert len(table) == 2 and [r["touch_sigma_mm"] for r in table] == [0.0, 0.2]
    for r in table:
        assert r["status"] == "ok" and r["verdict"] in ("ok", "poor")
        assert {"seed", "rotation_error_deg", "translation_error_mm", "work_volume_rms_mm", "residual_rms_mm", "predicted_sigma_mm",
                "predicted_bound95_mm", "within_bound95", "wall_s"} <= set(r)
        # the row's verdict on the bound is its true error at the working point against its predicted 95 % bound
        assert r["within_bound95"] == (r["error_at_working_point_mm"] <= r["predicted_bound95_mm"])
    # More touch error, more calibration error (common random numbers make the comparison sharp).
    assert table[1]["work_volume_rms_mm"] > table[0]["work_volume_rms_mm"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["varied"] == ["touch_sigma_mm"] and len(summary["cells"]) == 2
    assert (out / "sweep_touch_sigma_mm.png").stat().st_size > 10_000


def test_an_interrupted_sweep_resumes_and_skips_what_it_has(inline_sweep, tmp_path: Path, monkeypatch) -> None:
    out, rows = inline_sweep
    resumed = tmp_path / "resumed"
    resumed.mkdir()
    for name in ("sweep.json",):
        (resumed / name).write_text((out / name).read_text())
    lines = (out / "trials.jsonl").read_text().splitlines()
    # The first trial finished; the second was cut off mid-line by the interruption.
    (resumed / "trials.jsonl").write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])
    calls = []
    real = sweep.run_trial
    monkeypatch.setattr(sweep, "run_trial", lambda s: calls.append(s) or real(s))
    again = run_sweep(SPEC, resumed, workers=1, progress=False)
    assert len(calls) == 1
    assert _comparable(again) == _comparable(rows)


def test_a_sweep_written_before_the_frames_factor_resumes_without_running_again(inline_sweep, tmp_path: Path, monkeypatch) -> None:
    """Rows written before ``frames``, ``noisy_frames``, ``estimator`` and ``target`` existed have no such columns and were keyed
    without them: they still count as done for the sweep that names their levels then (24 frames, ``--noisy-frames 0``,
    ``--estimator intersect``, the default target, ``--stacked-fit kabsch``), in the folder whose ``sweep.json`` does not name them."""
    out, rows = inline_sweep
    old = tmp_path / "old"
    old.mkdir()
    (old / "sweep.json").write_text((out / "sweep.json").read_text())
    lines = []
    for line in (out / "trials.jsonl").read_text().splitlines():
        row = json.loads(line)
        for name in LATER_FACTORS:
            row.pop(name)
        cell = {k: row[k] for k in sweep.FACTORS if k not in LATER_FACTORS}
        row["_key"] = json.dumps({"cell": cell, "trial": row["trial"]}, sort_keys=True)
        lines.append(json.dumps(row))
    (old / "trials.jsonl").write_text("\n".join(lines) + "\n")
    calls = []
    monkeypatch.setattr(sweep, "run_trial", lambda s: calls.append(s) or {})
    run_sweep(SweepSpec(levels={**SPEC.levels, "frames": [24], "noisy_frames": [0], "estimator": ["intersect"], "stacked_fit": ["kabsch"]}, trials=SPEC.trials,
                        seed=SPEC.seed), old, workers=1, progress=False)
    assert calls == []
    # A scan that grows when its first frame is noisy (today's noisy_frames) is another trial than one that never does.
    monkeypatch.setattr(sweep, "run_trial", lambda s: calls.append(s) or (_ for _ in ()).throw(KeyboardInterrupt))
    with pytest.raises(KeyboardInterrupt):
        run_sweep(SweepSpec(levels={**SPEC.levels, "frames": [24], "estimator": ["intersect"], "stacked_fit": ["kabsch"]}, trials=SPEC.trials, seed=SPEC.seed), old,
                  workers=1, progress=False)
    assert len(calls) == 1 and calls[0]["cell"]["noisy_frames"] == 24
    calls.clear()
    # At today's default of 12 frames they are other trials: a 24-frame scan's row does not count as a 12-frame one's.
    monkeypatch.setattr(sweep, "run_trial", lambda s: calls.append(s) or (_ for _ in ()).throw(KeyboardInterrupt))
    with pytest.raises(KeyboardInterrupt):
        run_sweep(SweepSpec(levels={**SPEC.levels, "estimator": ["intersect"], "stacked_fit": ["kabsch"]}, trials=SPEC.trials, seed=SPEC.seed), old,
                  workers=1, progress=False)
    assert len(calls) == 1 and calls[0]["cell"]["frames"] == 12


def test_rows_written_before_a_result_column_resume_with_it_empty(inline_sweep, tmp_path: Path, monkeypatch) -> None:
    """A row resumed from a folder written before a result column existed (``scan_frames``, ``scan_noise_scale``) lacks it:
    the table holds every column of every row, the old row's empty, wherever it stands among the rows."""
    import pyarrow.parquet as pq

    out, rows = inline_sweep
    newer = ("scan_frames", "scan_noise_scale", "capture_s")
    for csv in (False, True):
        old = tmp_path / f"old-{csv}"
        old.mkdir()
        (old / "sweep.json").write_text((out / "sweep.json").read_text())
        lines = (out / "trials.jsonl").read_text().splitlines()
        second = {k: v for k, v in json.loads(lines[1]).items() if k not in newer}  # the second row from before those columns
        (old / "trials.jsonl").write_text("\n".join([lines[0], json.dumps(second)]) + "\n")
        monkeypatch.setattr(sweep, "run_trial", lambda s: pytest.fail("a done trial was run again"))
        run_sweep(SPEC, old, workers=1, progress=False, csv=csv)
        if csv:
            import csv as csv_mod

            with (old / "trials.csv").open(newline="") as f:
                table = list(csv_mod.DictReader(f))
            assert table[0]["capture_s"] == str(rows[0]["capture_s"]) and table[1]["capture_s"] == ""
        else:
            table = pq.read_table(old / "trials.parquet").to_pylist()
            assert table[0]["capture_s"] == rows[0]["capture_s"] and table[1]["capture_s"] is None
        assert all(name in table[0] for name in newer) and str(table[1]["trial"]) == str(rows[1]["trial"])


def test_a_different_sweep_in_the_same_folder_is_refused(inline_sweep) -> None:
    out, _ = inline_sweep
    with pytest.raises(ValueError, match="holds a different sweep"):
        run_sweep(SweepSpec(levels={"touch_sigma_mm": [0.0, 0.3]}, trials=1, seed=4), out, progress=False)


@pytest.mark.slow  # a Dask LocalCluster and a process pool
def test_the_rows_do_not_depend_on_the_executor(inline_sweep, tmp_path: Path) -> None:
    """Two worker processes and a Dask LocalCluster give the in-process rows, bit for bit (wall time aside)."""
    from dask.distributed import LocalCluster

    _, rows = inline_sweep
    pooled = run_sweep(SPEC, tmp_path / "pool", workers=2, progress=False)
    assert _comparable(pooled) == _comparable(rows)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dasked = run_sweep(SPEC, tmp_path / "dask", executor="dask", scheduler=cluster.scheduler_address, progress=False)
    assert _comparable(dasked) == _comparable(rows)


def test_sweep_cli_reads_a_toml_config_and_refuses_bad_factors(tmp_path: Path, capfd) -> None:
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('trials = 2\nseed = 3\n[factors]\nvertices = [9, 99]\n')
    code = main(["sweep", "--config", str(cfg), "--out", str(tmp_path / "s")])
    _, err = capfd.readouterr()
    assert code == 2 and "factor vertices: levels must lie in 9..15" in err and len(err.strip().splitlines()) == 1
    code = main(["sweep", "--camera", "zivid,kinect360", "--out", str(tmp_path / "s")])
    _, err = capfd.readouterr()
    assert code == 2 and "unknown camera 'zivid'" in err
    cfg.write_text("trials = 2\n[factors]\nflux = [1]\n")
    code = main(["sweep", "--config", str(cfg), "--out", str(tmp_path / "s")])
    _, err = capfd.readouterr()
    assert code == 2 and "unknown sweep factor 'flux'" in err
    assert not (tmp_path / "s").exists()


def test_csv_output(tmp_path: Path, inline_sweep) -> None:
    out, rows = inline_sweep
    target = tmp_path / "csv"
    target.mkdir()
    (target / "sweep.json").write_text((out / "sweep.json").read_text())
    (target / "trials.jsonl").write_text((out / "trials.jsonl").read_text())
    run_sweep(SPEC, target, csv=True, progress=False)
    text = (target / "trials.csv").read_text().splitlines()
    assert len(text) == 3 and "work_volume_rms_mm" in text[0]
    assert np.isfinite(float(text[1].split(",")[text[0].split(",").index("work_volume_rms_mm")]))


@pytest.mark.slow
@pytest.mark.xdist_group(COVERAGE_SWEEP_GROUP)  # the trials tests/test_calibrate_twin.py's scatter check reads: made once, on one worker
def test_the_predicted_95_bound_covers_95_percent_of_trials() -> None:
    """48 default Zivid trials: the share whose true error at the working point lies within the calibrator's 95 % bound.

    With n trials and a true coverage of 95 %, the count is binomial: within 4 sqrt(n 0.05 0.95) of 0.95 n. With
    48 trials that is 45.6 +- 6.0, so the check fails below 40 (a bound too tight); it cannot see one too wide.
    """
    rows = coverage_sweep_rows()  # made once a run (tests/_twin_cache.py); the scatter check reads it too
    ok = [r for r in rows if r["status"] == "ok"]
    n, k = len(ok), sum(r["within_bound95"] for r in ok)
    ratios = np.array([r["error_at_working_point_mm"] / r["predicted_sigma_mm"] for r in ok])
    print(f"coverage: {k} of {n} calibrated trials ({100 * k / n:.1f} %) within the predicted 95 % bound; "
          f"{len(rows) - n} refused; true error / predicted sigma: median {np.median(ratios):.3f}, max {ratios.max():.3f}")
    assert n >= 0.9 * COVERAGE_TRIALS
    assert abs(k - 0.95 * n) <= K_BINOMIAL * np.sqrt(n * 0.05 * 0.95)


def test_the_sweeps_default_estimator_is_the_calibrators() -> None:
    import calib
    from sim.studies.trust import draw_trial
    from sim.twin.run import TwinConfig

    assert sweep.FACTORS["estimator"][1] == calib.DEFAULT_ESTIMATOR == TwinConfig().estimator == draw_trial(0, 0)["cell"]["estimator"]
    assert sweep.FACTORS["stacked_fit"][1] == calib.DEFAULT_STACKED_FIT == TwinConfig().stacked_fit == draw_trial(0, 0)["cell"]["stacked_fit"]
    assert LATER_FACTORS["estimator"] == "intersect"  # what every row written before the factor existed ran


def test_the_capture_cache_key_is_what_determines_a_capture() -> None:
    """The key changes with what a capture depends on (the seed, the camera, the scan, the joints, the index), and not with
    the calibrator's settings or the counts of captures and unseen poses, so a sweep of estimators scans each capture once."""
    from dataclasses import replace

    from sim.twin.capture import ScanOptions
    from sim.twin.run import TwinConfig, capture_cache_key

    base = TwinConfig(camera="kinect360", seed=4)
    q = np.radians([0.0, -30.0, -32.0, 0.0, 10.0, 0.0])
    key = capture_cache_key(base, 1, q)
    same = [replace(base, estimator="intersect"), replace(base, stacked_fit="gls"), replace(base, table_candidates=3),
            replace(base, vertex_ids=tuple(range(1, 10))), replace(base, detection_voxel_mm=1.0), replace(base, captures=4),
            replace(base, unseen_poses=0)]
    assert [capture_cache_key(c, 1, q) for c in same] == [key] * len(same)
    other = [replace(base, seed=5), replace(base, camera="zivid-one-plus-m"), replace(base, noise_scale=2.0), replace(base, scan=ScanOptions(frames=3)),
             replace(base, correlated_errors=False)]
    keys = {capture_cache_key(c, 1, q) for c in other} | {capture_cache_key(base, 2, q), capture_cache_key(base, 1, q + 1e-6)}
    assert key not in keys and len(keys) == len(other) + 2
