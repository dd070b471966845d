"""The camera-repeatability study: its files, its statistics, and (slow) the paper's figure 7."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from scipy.stats import chi

from sim.studies.budget import error_budget
from sim.studies.paper import calibration_error, camera_repeatability, max_chi_share, robot_repeatability
from sim.cli import main
from sim.cli.study import ALL_DEFAULTS, ALL_QUICK

from _manifest import assert_manifest_lists_every_file
from _twin_cache import STUDY_ALL_GROUP, study_run


def test_max_chi_share_is_the_best_over_scales():
    scales = np.geomspace(0.01, 1.0, 4000)
    brute = np.max(chi(3, scale=scales).cdf(0.2) - chi(3, scale=scales).cdf(0.1))
    assert max_chi_share(0.1, 0.2) == pytest.approx(brute, abs=1e-4)
    assert max_chi_share(1.8, 2.0) < 0.1  # a +-5 % band cannot hold 60 % of chi-3 distances


def test_study_writes_pairwise_distances_and_histogram(tmp_path):
    res = camera_repeatability("zivid-one-plus-m", captures=7, seed=1, out_dir=tmp_path, show_progress=False)
    rows = list(csv.DictReader(open(tmp_path / "camera_repeatability.csv")))
    assert len(rows) == 315 and set(rows[0]) == {"vertex", "capture_a", "capture_b", "distance_mm"}
    d = np.array([float(r["distance_mm"]) for r in rows])
    np.testing.assert_allclose(d, res["distances_mm"])
    # distances are recomputed from the vertices found in each capture
    v = res["vertices_camera"]
    assert float(rows[0]["distance_mm"]) == pytest.approx(np.linalg.norm(v[0, 0] - v[1, 0]) * 1e3)
    assert (tmp_path / "camera_repeatability.png").stat().st_size > 10_000
    assert res["summary"]["median_mm"] == pytest.approx(np.median(d))


@pytest.mark.slow  # reads `cubecal study all`, run once per session (tests/_twin_cache.py) for this and the golden figures
@pytest.mark.xdist_group(STUDY_ALL_GROUP)
def test_paper_figure_7_centres():
    """7 captures per camera, as in the paper (``cubecal study all``'s camera-repeatability studies, seed 0): the Kinect
    centres near 1.8-2.0 mm, the Zivid in 0.1-0.2 mm, ratio about ten; recomputed from the distances the study wrote."""
    run = study_run("all")
    assert run.code == 0, run.err
    assert ALL_DEFAULTS["captures"] == 7
    d = {c: np.array([float(r["distance_mm"]) for r in _csv(run.folder / c / "camera_repeatability.csv")]) for c in ("zivid-one-plus-m", "kinect360")}
    assert {c: len(v) for c, v in d.items()} == {c: 15 * 7 * 6 // 2 for c in d}  # every vertex's pairs of 7 captures
    z, k = np.median(d["zivid-one-plus-m"]), np.median(d["kinect360"])
    assert 0.1 <= z <= 0.2
    assert 1.5 <= k <= 2.3
    assert 7 <= k / z <= 20
    # centred, not skewed to zero: few Kinect distances below half the median
    assert np.percentile(d["kinect360"], 10) > 0.4 * k
    # at least 90 % of the best share Gaussian per-capture errors allow
    share = np.mean((d["zivid-one-plus-m"] >= 0.1) & (d["zivid-one-plus-m"] <= 0.2))
    assert share > 0.9 * max_chi_share(0.1, 0.2)


def _csv(path):
    return list(csv.DictReader(open(path)))


#: The report's errors against the same errors from pinocchio's pose: the engines' difference (tests/test_twin.py), with
#: the rotation's at a lever of 1.5 m.
ATOL_ENGINES_DEG = float(np.degrees(5e-6))
ATOL_ENGINES_MM = (1e-6 + 1.5 * 5e-6) * 1e3
#: One run's error is one draw of its capture's correlated errors: beyond 3 of its predicted sigmas with probability < 0.3 %.
K_ONE_DRAW = 3.0
#: A sample mean must lie within this many of its standard errors of its expectation (two-sided normal tail 6e-5).
K_SE = 4.0


def _mean_pairwise_distance_and_its_se(sigma: float, repetitions: int, points: int) -> tuple[float, float]:
    """Expectation and standard error of the robot study's statistic, from its design alone.

    Each point's tip positions in the replays are independent isotropic Gaussians of ``sigma`` per axis; the study
    averages |X_a - X_b| over every pair of replays of every point. X_a - X_b ~ N(0, 2 sigma^2 I), so
    E|X_a - X_b| = sqrt(2) sigma E[chi_3] = 4 sigma / sqrt(pi). A point's mean over pairs is a U-statistic of
    degree 2 over m = ``repetitions`` draws: Var = 2 / (m (m - 1)) (2 (m - 2) zeta1 + zeta2), with
    zeta2 = Var|X - Y| = (6 - 16 / pi) sigma^2 and zeta1 = Var_X E_Y |X - Y|, where for |X| = lambda sigma,
    E_Y |X - Y| = sigma (sqrt(2/pi) exp(-lambda^2/2) + (lambda + 1/lambda) erf(lambda/sqrt 2)) and lambda ~ chi_3.
    The points are independent.
    """
    from scipy.integrate import quad
    from scipy.special import erf

    def given_x(lam):
        return np.sqrt(2 / np.pi) * np.exp(-lam**2 / 2) + (lam + 1 / lam) * erf(lam / np.sqrt(2))

    density = chi(3).pdf
    first = quad(lambda lam: given_x(lam) * density(lam), 0, np.inf)[0]
    second = quad(lambda lam: given_x(lam) ** 2 * density(lam), 0, np.inf)[0]
    mean = 4 * sigma / np.sqrt(np.pi)
    assert first * sigma == pytest.approx(mean, rel=1e-9)  # the conditional expectation integrates to the mean
    zeta1 = (second - first**2) * sigma**2
    zeta2 = (6 - 16 / np.pi) * sigma**2
    m = repetitions
    var_point = 2 / (m * (m - 1)) * (2 * (m - 2) * zeta1 + zeta2)
    return mean, float(np.sqrt(var_point / points))


def test_robot_repeatability_reproduces_the_paper(tmp_path):
    res = robot_repeatability(seed=0, out_dir=tmp_path, show_progress=False)
    rows = _csv(tmp_path / "robot_repeatability.csv")
    assert len(rows) == 15 * 45 and set(rows[0]) == {"vertex", "repetition_a", "repetition_b", "distance_mm"}
    assert {(r["repetition_a"], r["repetition_b"]) for r in rows if r["vertex"] == "7"} == {(str(a), str(b)) for a in range(1, 11) for b in range(a + 1, 11)}
    from sim.cell.robot_errors import DEFAULT_REPEATABILITY_SIGMA_MM

    mean_mm, se_mm = _mean_pairwise_distance_and_its_se(DEFAULT_REPEATABILITY_SIGMA_MM, repetitions=10, points=15)
    assert res["summary"]["mean_mm"] == pytest.approx(mean_mm, abs=K_SE * se_mm)
    assert res["summary"]["mean_mm"] == pytest.approx(np.mean(res["distances_mm"]))
    assert mean_mm == pytest.approx(0.006, rel=1e-12)  # the paper's 0.006 mm is what the default sigma was chosen for
    assert (tmp_path / "robot_repeatability.png").stat().st_size > 10_000
    again = robot_repeatability(seed=0, show_progress=False)
    np.testing.assert_array_equal(again["distances_mm"], res["distances_mm"])
    assert not np.array_equal(robot_repeatability(seed=1, show_progress=False)["distances_mm"], res["distances_mm"])


def test_robot_repeatability_follows_its_parameter():
    from sim.cell.robot_errors import RobotErrorModel

    res = robot_repeatability(repetitions=30, seed=0, show_progress=False, robot_errors=RobotErrorModel(repeatability_sigma_m=0.02e-3))
    mean_mm, se_mm = _mean_pairwise_distance_and_its_se(0.02, repetitions=30, points=15)
    assert len(res["distances_mm"]) == 15 * 30 * 29 // 2
    assert res["summary"]["mean_mm"] == pytest.approx(mean_mm, abs=K_SE * se_mm)


def test_calibration_error_study(tmp_path):
    res = calibration_error("zivid-one-plus-m", seed=2, out_dir=tmp_path)
    rows = _csv(tmp_path / "calibration_error.csv")
    assert [int(r["vertex"]) for r in rows] == list(range(1, 16))
    xyz = np.array([[float(r[k]) for k in ("error_x_mm", "error_y_mm", "error_z_mm")] for r in rows])
    np.testing.assert_allclose(np.linalg.norm(xyz, axis=1), [float(r["error_mm"]) for r in rows], rtol=1e-6)
    cal = res["result"].calibration
    np.testing.assert_allclose(xyz, cal.residuals_m * 1e3, atol=1e-6)
    s = res["summary"]
    assert s["mean_mm"] == pytest.approx(np.mean(cal.residual_norms_m) * 1e3)
    # The errors against the truth recomputed here: the true camera pose from pinocchio's kinematics at the run's capture
    # joints (another engine than the twin's pybullet), the rotation and the origin's error from it.
    from robots import load_robot
    from scipy.spatial.transform import Rotation

    result = res["result"]
    truth = load_robot("lrmate200id").fk(result.capture_joints_rad, "camera_optical", reference="base")
    estimate = cal.base_from_camera
    assert s["rotation_error_deg"] == pytest.approx(np.degrees(Rotation.from_matrix(truth[:3, :3].T @ estimate[:3, :3]).magnitude()), abs=ATOL_ENGINES_DEG)
    assert s["translation_error_mm"] == pytest.approx(np.linalg.norm(estimate[:3, 3] - truth[:3, 3]) * 1e3, abs=ATOL_ENGINES_MM)
    # The mapping error at the target is one draw of the capture's errors: within K_ONE_DRAW of the calibrator's own predicted
    # sigma at the working point; the work volume's RMS lies between the target's and the volume's largest.
    assert result.errors["target_mapping_error_max_mm"] < K_ONE_DRAW * cal.uncertainty.working_point_sigma_m * 1e3
    assert 0 < s["work_volume_mapping_error_rms_mm"] <= s["work_volume_mapping_error_max_mm"]
    # (The study is a function of its seed: the twin's determinism is checked on its smallest case, tests/test_twin.py.)


@pytest.fixture(scope="module")
def zivid_budget(tmp_path_factory):
    out = tmp_path_factory.mktemp("budget")
    return out, error_budget("zivid-one-plus-m", trials=2, seed=3, out_dir=out, show_progress=False)


def test_error_budget_parts_add_in_quadrature(zivid_budget):
    out, res = zivid_budget
    b = res["budget"]
    rows = _csv(out / "error_budget.csv")
    assert len(rows) == (len(b["sources"]) + 1) * 2
    assert set(b["sources"]) == {"touch", "repeatability", "absolute_accuracy", "tcp", "camera_random", "camera_correlated"}
    assert sum(b["parts"][s]["share"] for s in b["sources"]) == pytest.approx(1.0)
    # Recomputed from the CSV, as the module says the budget is made: a part is the RMS over the trials of its work-volume RMS,
    # the shares are of the sum of squares, and the quadrature sum of the parts is compared with the total.
    part = {source: float(np.sqrt(np.mean([float(r["mapped_rms_mm"]) ** 2 for r in rows if r["source"] == source]))) for source in [*b["sources"], "all"]}
    for source in b["sources"]:
        assert b["parts"][source]["mapped_rms_mm"] == pytest.approx(part[source], rel=1e-6), source
        assert b["parts"][source]["share"] == pytest.approx(part[source] ** 2 / sum(part[x] ** 2 for x in b["sources"]), rel=1e-6), source
    assert b["quadrature_over_total"] == pytest.approx(np.sqrt(sum(part[x] ** 2 for x in b["sources"])) / part["all"], rel=1e-6)
    # Independent sources add in quadrature, so the ratio is 1 up to sampling: with two trials and common random numbers,
    # within the 0.8-1.25 that tests/golden.json's five-trial budgets (each camera's "budget quadrature_mm" over "budget all_mm")
    # also lie in.
    assert 0.8 < b["quadrature_over_total"] < 1.25
    # every source alone gives a nonzero error, and the robot's repeatability is negligible next to the touch error
    assert all(b["parts"][s]["mapped_rms_mm"] > 0 for s in b["sources"])
    assert b["parts"]["repeatability"]["mapped_rms_mm"] < 0.2 * b["parts"]["touch"]["mapped_rms_mm"]
    assert (out / "error_budget.png").stat().st_size > 10_000


def test_error_budget_trials_are_reproducible_and_independent_of_the_count(zivid_budget):
    _, res = zivid_budget
    one = error_budget("zivid-one-plus-m", trials=1, seed=3, show_progress=False)
    first = [r for r in res["rows"] if r[1] == 1]
    assert one["rows"] == first


@pytest.mark.slow  # reads `cubecal study all`, run once per session, whose first part is compare_cameras
@pytest.mark.xdist_group(STUDY_ALL_GROUP)
def test_compare_cameras():
    """``cubecal study all``'s comparison of the two cameras (seed 0, 7 captures, the same touches): its conclusions
    agree with the paper's, and every study's table and figure is there."""
    run = study_run("all")
    assert run.code == 0, run.err
    md = (run.folder / "compare_cameras.md").read_text()
    assert "same touches: yes" in md
    assert "| camera repeatability: median (mm) |" in md and md.count("| yes |") == 2
    assert (run.folder / "compare_cameras.png").stat().st_size > 20_000
    errors = {}
    for camera in ("zivid-one-plus-m", "kinect360"):
        assert len(_csv(run.folder / camera / "camera_repeatability.csv")) == 15 * 7 * 6 // 2
        rows = _csv(run.folder / camera / "calibration_error.csv")
        assert len(rows) == 15
        errors[camera] = np.mean([float(r["error_mm"]) for r in rows])
    assert errors["zivid-one-plus-m"] < errors["kinect360"]


def test_study_cli(tmp_path, capsys):
    assert main(["study", "robot-repeatability", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "robot repeatability: 675 distances" in out and "mean 0.00" in out
    entries = assert_manifest_lists_every_file(tmp_path, command="cubecal study robot-repeatability")  # what it wrote, with its sha256
    assert set(entries) == {"robot_repeatability.csv", "robot_repeatability.png"}
    assert main(["study", "robot-repeatability", "--repetitions", "1", "--out", str(tmp_path / "x")]) == 2
    assert "at least 2" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


@pytest.mark.slow  # reads `cubecal study all`, run once per session
@pytest.mark.xdist_group(STUDY_ALL_GROUP)
def test_study_all_runs_every_study_for_both_cameras():
    """``cubecal study all``: the comparison, then each camera's error budget at the default counts."""
    run = study_run("all")
    assert run.code == 0, run.err
    assert run.out.count("error budget,") == 2 and "fusion_drift" in run.out
    assert f"default counts: {ALL_DEFAULTS}" in run.out
    for camera in ("zivid-one-plus-m", "kinect360"):
        rows = _csv(run.folder / camera / "error_budget.csv")
        assert len(rows) == (8 if camera == "kinect360" else 7) * ALL_DEFAULTS["budget_trials"]
        assert {int(r["trial"]) for r in rows} == set(range(1, ALL_DEFAULTS["budget_trials"] + 1))


def test_study_all_quick_runs_the_same_studies_at_the_quick_counts(tmp_path, monkeypatch):
    """``--quick`` hands ALL_QUICK's counts to the same studies (what they compute is checked above at the default counts)."""
    import sim.studies.budget as budget_module
    import sim.studies.compare as compare_module

    calls = []
    monkeypatch.setattr(compare_module, "compare_cameras", lambda **kw: calls.append(("compare", kw)) or {"stub": True})
    monkeypatch.setattr(budget_module, "error_budget", lambda camera, **kw: calls.append((camera, kw)) or {"budget": None})
    import sim.cli.study as study_cli

    monkeypatch.setattr(study_cli, "print_compare", lambda res, out: None)
    monkeypatch.setattr(study_cli, "print_budget", lambda b, out: None)
    for quick, counts in ((True, ALL_QUICK), (False, ALL_DEFAULTS)):
        calls.clear()
        assert main(["study", "all", *(["--quick"] if quick else []), "--out", str(tmp_path / str(quick))]) == 0
        assert [c[0] for c in calls] == ["compare", "zivid-one-plus-m", "kinect360"]
        compare = calls[0][1]
        assert (compare["seed"], compare["captures"], compare["repetitions"], compare["scan"].frames) == (0, counts["captures"], counts["repetitions"], counts["frames"])
        for _, kw in calls[1:]:
            assert (kw["trials"], kw["seed"], kw["scan"].frames) == (counts["budget_trials"], 0, counts["frames"])
    assert ALL_QUICK["captures"] < ALL_DEFAULTS["captures"] and ALL_QUICK["frames"] < ALL_DEFAULTS["frames"]