"""The three plane detectors (``PlaneDetectionOptions.detector``, ``cubecal calibrate --planes``): each recovers the truth
from a noise-free capture, gives the same planes for the same seed, and calibrates the README's example set."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import calib
from calib import rotation_angle_rad
from sim.cli import main

from _synthetic import SEED, synthetic_capture  # noqa: E402
from _twin_cache import demo_run, twin_run  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "assets" / "examples"


def _detect(detector: str) -> calib.PlaneDetectionOptions:
    return calib.PlaneDetectionOptions(detector=detector)


@pytest.mark.parametrize("detector", calib.DETECTORS)
def test_noise_free_synthetic_capture_gives_the_truth(detector: str) -> None:
    """Exact planes give exact vertices: rounding and refits only (1 um, 1e-6 rad)."""
    target = calib.load_target()
    touched, cloud, truth = synthetic_capture(target, np.random.default_rng(SEED))
    cal = calib.calibrate(touched, cloud, target=target, rng=np.random.default_rng(0), detection=_detect(detector))
    assert len(cal.vertex_ids) == 15
    assert rotation_angle_rad(cal.base_from_camera[:3, :3] @ truth[:3, :3].T) < 1e-6
    assert np.linalg.norm(cal.base_from_camera[:3, 3] - truth[:3, 3]) < 1e-6


@pytest.fixture(scope="module")
def noise_free_twin():
    """The noise-free Zivid cell of seed 3 (tests/test_twin.py's run, shared: tests/_twin_cache.py)."""
    from sim.twin.run import TwinConfig

    result = twin_run(TwinConfig(camera="zivid-one-plus-m", seed=3, noise=False))
    return result.cell, result.simulated


@pytest.mark.parametrize("detector", calib.DETECTORS)
def test_noise_free_twin_capture_gives_the_truth(noise_free_twin, detector: str) -> None:
    """The twin's ray-cast cloud, table and occlusions included, with no sensor or robot error: every face the camera
    sees is found, and the vertices are the true ones to what the ray caster's float32 depth allows (a few um)."""
    cell, sim_cell = noise_free_twin
    located = calib.locate_vertices(sim_cell.capture.cloud_camera, target=cell.target, rng=np.random.default_rng(0), detection=_detect(detector))
    found = {cell.target.face_names[f] for f, face in enumerate(located.faces) if face is not None and not face.derived_from}
    reference = calib.locate_vertices(sim_cell.capture.cloud_camera, target=cell.target, rng=np.random.default_rng(0), detection=_detect("ransac"))
    seen = {cell.target.face_names[f] for f, face in enumerate(reference.faces) if face is not None and not face.derived_from}
    assert found == seen and len(seen) >= 9
    ok = np.all(np.isfinite(located.vertices_camera), axis=1)
    assert ok.all()
    error = np.linalg.norm(located.vertices_camera - sim_cell.vertices_camera_true, axis=1)
    assert error.max() < 20e-6, error.max()


@pytest.mark.parametrize("detector", calib.DETECTORS)
def test_the_same_seed_gives_the_same_planes(detector: str) -> None:
    """On a noisy twin capture (Kinect, fused), where which hypotheses win matters most."""
    cloud = _kinect_cloud()
    target = calib.load_target()
    a = calib.locate_vertices(cloud, target=target, rng=np.random.default_rng(5), detection=_detect(detector))
    b = calib.locate_vertices(cloud, target=target, rng=np.random.default_rng(5), detection=_detect(detector))
    assert len(a.planes) == len(b.planes) >= 3
    for p, q in zip(a.planes, b.planes):
        assert np.array_equal(p.normal, q.normal) and p.offset_m == q.offset_m and np.array_equal(p.inliers, q.inliers)
    assert np.array_equal(a.vertices_camera, b.vertices_camera, equal_nan=True)


_KINECT: dict = {}


def _kinect_cloud() -> np.ndarray:
    if "cloud" not in _KINECT:
        from sim.twin.run import TwinConfig, simulate_cell

        _, sim_cell = simulate_cell(TwinConfig(camera="kinect360", seed=2, unseen_poses=0))
        _KINECT["cloud"] = sim_cell.capture.cloud_camera
    return _KINECT["cloud"]


@pytest.mark.parametrize("detector", ["hough", "patches"])
def test_calibrate_planes_on_the_example_set(tmp_path: Path, capfd, detector: str) -> None:
    """``cubecal calibrate --planes`` on the README's example: verdict ok, every vertex, and the same calibration as
    RANSAC's to a tenth of the predicted error at the working point (the detectors find the same faces; each face is
    refitted on all of its points, so they differ only in which edge points each face keeps). Both lie as far from
    ``truth.json``'s camera pose as each other."""
    def run(planes: str) -> tuple[np.ndarray, dict]:
        out, report = tmp_path / f"{planes}.txt", tmp_path / f"{planes}.json"
        code = main(["calibrate", "--points", str(EXAMPLES / "points.txt"), "--cloud", str(EXAMPLES / "cloud_mm.ply"), "--out", str(out),
                     "--report", str(report), "--camera-model", "zivid-one-plus-m", "--planes", planes])
        assert code == 0, capfd.readouterr().err
        return calib.read_matrix(out), json.loads(report.read_text())

    estimate, doc = run(detector)
    reference, _ = run("ransac")
    assert len(doc["vertices"]) == 15 and doc["verdict"] == "ok"
    truth = np.array(json.loads((EXAMPLES / "truth.json").read_text())["base_from_camera"], float)
    truth[:3, 3] *= 1e-3  # truth.json states the translation in mm
    work = np.array([[0.0, 0.0, doc["uncertainty"]["working_distance_mm"] * 1e-3]])

    def at_work(m: np.ndarray) -> np.ndarray:
        return calib.apply_transform(m, work)[0]

    gap_mm = np.linalg.norm(at_work(estimate) - at_work(reference)) * 1e3
    assert gap_mm <= 0.1 * doc["uncertainty"]["predicted_error_at_working_distance_mm"], gap_mm
    errors = [np.linalg.norm(at_work(m) - at_work(truth)) * 1e3 for m in (estimate, reference)]
    assert abs(errors[0] - errors[1]) <= gap_mm + 1e-9


def test_an_unknown_detector_is_refused_in_one_line(tmp_path: Path, capfd) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["calibrate", "--points", str(EXAMPLES / "points.txt"), "--cloud", str(EXAMPLES / "cloud_mm.ply"), "--out", str(tmp_path / "m.txt"),
              "--planes", "lsd"])
    assert exit_info.value.code == 2
    assert "--planes" in capfd.readouterr().err
    with pytest.raises(ValueError, match="detector must be one of ransac, hough, patches"):
        calib.PlaneDetectionOptions(detector="lsd")


@pytest.fixture(scope="module", params=["zivid-one-plus-m", "kinect360"])
def demo_files(request) -> tuple[str, Path]:
    """The default demo's folder (read only), the run tests/test_golden.py pins (one run per session: tests/_twin_cache.py)."""
    run = demo_run("--camera", request.param)
    assert run.code == 0, run.err
    return request.param, run.folder


@pytest.mark.parametrize("detector", ["hough", "patches"])
def test_calibrate_planes_on_the_demo_files(demo_files, tmp_path: Path, capfd, detector: str) -> None:
    """``cubecal calibrate --planes`` on the demo's files: every vertex, and within a quarter of the predicted error of
    the demo's own (RANSAC) matrix at the working point, for the Zivid shot and the fused Kinect scan."""
    camera, folder = demo_files
    out, report = tmp_path / "m.txt", tmp_path / "r.json"
    code = main(["calibrate", "--points", str(folder / "points.txt"), "--cloud", str(folder / "cloud.ply"), "--out", str(out), "--report", str(report),
                 "--camera-model", camera, "--planes", detector])
    assert code in (0, 1), capfd.readouterr().err
    doc = json.loads(report.read_text())
    assert len(doc["vertices"]) == 15
    work = np.array([[0.0, 0.0, doc["uncertainty"]["working_distance_mm"] * 1e-3]])
    reference = calib.read_matrix(folder / "base_from_camera.txt")
    gap_mm = np.linalg.norm(calib.apply_transform(calib.read_matrix(out), work) - calib.apply_transform(reference, work)) * 1e3
    assert gap_mm <= 0.25 * doc["uncertainty"]["predicted_error_at_working_distance_mm"], (camera, detector, gap_mm)


def test_three_planes_one_per_direction_are_refused_as_ambiguous() -> None:
    """A Kinect scan at three times its noise where planar patches leave only three faces measured, one per direction:
    they fit several corners of the piece equally, and the labelling took one 173 mm from the true one; every vertex
    then follows consistently, so the touches fit (residual RMS 0.08 mm, verdict ok) and nothing downstream can see
    it. The calibrator refuses; RANSAC on the same cloud measures more faces and calibrates. The cloud is the one the
    trust study found this in: a 24-frame scan (the default before it became 12; the same seed's 12-frame scan is another
    cloud, which patches does not read as three such faces)."""
    from sim.twin.capture import ScanOptions
    from sim.twin.run import TwinConfig, simulate_cell

    cell, sim_cell = simulate_cell(TwinConfig(camera="kinect360", seed=3964924996, noise_scale=3.0, unseen_poses=0, scan=ScanOptions(frames=24)))
    cloud = sim_cell.capture.cloud_camera
    with pytest.raises(calib.PlaneDetectionError, match="fit several corners of the piece equally well"):
        calib.locate_vertices(cloud, target=cell.target, rng=np.random.default_rng(3964924996), detection=_detect("patches"))
    located = calib.locate_vertices(cloud, target=cell.target, rng=np.random.default_rng(3964924996), detection=_detect("ransac"))
    error = np.linalg.norm(located.vertices_camera - sim_cell.vertices_camera_true, axis=1)
    assert error.max() < 20e-3  # within the noise of a scan at three times the Kinect's datasheet, not a corner away


def test_a_model_fit_that_left_the_faces_is_refused() -> None:
    """The model estimator's vertices moved 10 mm away from the faces' own intersections (as a fit converged elsewhere
    would be): the touches fit the moved model as well as ever, and only the check against the intersections sees it."""
    target = calib.load_target()
    touched, cloud, _ = synthetic_capture(target, np.random.default_rng(SEED))
    located = calib.locate_vertices(cloud, target=target, rng=np.random.default_rng(0), detection=_detect("ransac"), estimator="model")
    calib.calibrate_located(touched, located, target=target)  # as found: accepted
    moved = dataclasses.replace(located, vertices_camera=located.vertices_camera + np.array([0.010, 0.0, 0.0]))
    with pytest.raises(calib.CalibrationError, match="the faces found disagree with the touches"):
        calib.calibrate_located(touched, moved, target=target)
