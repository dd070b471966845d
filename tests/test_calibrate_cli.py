"""``cubecal calibrate``, ``verify`` and ``transform`` on files: exit codes, report, output formats, repairs, refusals.

The inputs are the noise-free synthetic capture of ``_synthetic`` written as real-format files.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
from _synthetic import SEED, synthetic_capture

import calib
from _refusal import assert_refusal
from sim.cli import main

ATOL_M = 1e-6
ATOL_ROTATION = 1e-6
ATOL_FORMAT_M = 1e-9
REPORT_KEYS = {"verdict", "verdict_reasons", "thresholds_mm", "base_from_camera", "vertex_rms_mm", "vertex_max_mm", "vertices", "correspondence",
               "excluded", "lost_vertices", "uncertainty", "faces", "outlier_threshold_mm", "cloud_units", "cloud_units_how", "vertices_used"}


@pytest.fixture(scope="module")
def arrays():
    return synthetic_capture(calib.load_target(), np.random.default_rng(SEED))


@pytest.fixture
def cell(tmp_path: Path, arrays):
    touched, cloud, truth = arrays
    calib.write_points(tmp_path / "points.txt", touched)
    np.save(tmp_path / "cloud.npy", cloud)
    return tmp_path, touched, cloud, truth


def run(capfd, *args) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out, err = capfd.readouterr()
    return code, out, err


def write_points_lines(path: Path, rows: list[str], header: str = "# units: mm\n") -> Path:
    path.write_text(header + "".join(r + "\n" for r in rows))
    return path


def _assert_matrix(path: Path, truth: np.ndarray) -> None:
    m = calib.read_matrix(path)
    np.testing.assert_allclose(m[:3, :3], truth[:3, :3], atol=ATOL_ROTATION)
    np.testing.assert_allclose(m[:3, 3], truth[:3, 3], atol=ATOL_M)


def test_ok_run_writes_matrix_report_and_every_format(cell, capfd) -> None:
    folder, _, _, truth = cell
    out, report = folder / "base_from_camera.txt", folder / "report.json"
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "points.txt", "--cloud", folder / "cloud.npy", "--out", out,
                            "--report", report, "--format", "json,yaml,urdf")
    assert code == 0, err
    assert "verdict: ok" in stdout and re.search(r"vertex\s+row\s+residual_mm", stdout) and "uncertainty" in stdout
    _assert_matrix(out, truth)
    rep = json.loads(report.read_text())
    assert REPORT_KEYS <= set(rep)
    assert rep["verdict"] == "ok" and rep["vertices_used"] == 15 and rep["cloud_units"] == "m" and rep["cloud_units_how"].startswith("detected")
    assert all({"id", "row", "residual_mm", "loo_residual_mm", "condition", "derived_faces"} <= set(v) for v in rep["vertices"])
    assert all(f["inliers"] > 0 for f in rep["faces"] if not f["derived_from"])
    u = rep["uncertainty"]
    assert {"rotation_sigma_deg", "translation_sigma_mm", "predicted_error_at_working_distance_mm", "rotation_covariance_rad2", "translation_covariance_mm2"} <= set(u)
    for reader, suffix in ((calib.read_transform_json, ".json"), (calib.read_easy_handeye_yaml, ".yaml")):
        m = reader(out.with_suffix(suffix))
        np.testing.assert_allclose(m[:3, :3], truth[:3, :3], atol=ATOL_ROTATION)
        np.testing.assert_allclose(m[:3, 3], truth[:3, 3], atol=ATOL_M)
    assert '<origin xyz="' in out.with_suffix(".urdf").read_text()


def test_poor_verdict_writes_the_matrix_with_a_warning_and_exits_1(cell, capfd) -> None:
    folder, touched, _, _ = cell
    noisy = touched + np.random.default_rng(1).standard_normal(touched.shape) * 0.4e-3
    calib.write_points(folder / "noisy.txt", noisy)
    out = folder / "m.txt"
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "noisy.txt", "--cloud", folder / "cloud.npy", "--out", out)
    assert code == 1, err
    assert "verdict: poor" in stdout and "warning: verdict poor" in err
    assert out.exists()


def test_fail_verdict_writes_nothing_and_exits_2(cell, capfd) -> None:
    folder, touched, _, _ = cell
    noisy = touched + np.random.default_rng(1).standard_normal(touched.shape) * 0.4e-3
    calib.write_points(folder / "noisy.txt", noisy)
    before = set(os.listdir(folder))
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "noisy.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt",
                            "--report", folder / "r.json", "--ok-rms-mm", "0.2", "--poor-rms-mm", "0.3")
    assert code == 2
    assert "verdict: fail" in stdout
    assert assert_refusal(err) and "verdict fail" in err
    assert set(os.listdir(folder)) == before


def test_shuffled_points_are_reordered_and_reported_or_refused_with_strict_order(cell, capfd) -> None:
    folder, touched, _, truth = cell
    order = np.random.default_rng(3).permutation(15)
    calib.write_points(folder / "shuffled.txt", touched[order])
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "shuffled.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt", "--report", folder / "r.json")
    assert code == 0, err
    assert "rows reassigned from geometry" in stdout and "not in the declared order" in err
    rep = json.loads((folder / "r.json").read_text())
    assert rep["correspondence"]["found_vertex_of_row"] == (order + 1).tolist()
    _assert_matrix(folder / "m.txt", truth)
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "shuffled.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m2.txt", "--strict-order")
    assert code == 2 and "out of order" in err and not (folder / "m2.txt").exists()


def test_bad_touch_is_named_by_vertex_in_the_warning_and_report(cell, capfd) -> None:
    folder, touched, _, truth = cell
    wrong = touched.copy()
    wrong[6] += [2e-3, -1.5e-3, 1e-3]
    calib.write_points(folder / "slipped.txt", wrong)
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "slipped.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt", "--report", folder / "r.json")
    assert code == 0, err
    assert "touch of vertex 7 (row 7" in err and "excluded: vertex 7" in stdout
    rep = json.loads((folder / "r.json").read_text())
    assert [e["vertex"] for e in rep["excluded"]] == [7] and rep["vertices_used"] == 14
    _assert_matrix(folder / "m.txt", truth)


def test_subset_with_vertex_ids_and_with_an_index_column(cell, capfd) -> None:
    folder, touched, _, truth = cell
    ids = [1, 2, 4, 5, 7, 8, 10, 13, 14, 15]
    calib.write_points(folder / "subset.txt", touched[np.array(ids) - 1])
    code, _, err = run(capfd, "calibrate", "--points", folder / "subset.txt", "--cloud", folder / "cloud.npy", "--out", folder / "a.txt", "--vertex-ids", ",".join(map(str, ids)))
    assert code == 0, err
    _assert_matrix(folder / "a.txt", truth)
    rows = [f"{i}, {x:.6f}, {y:.6f}, {z:.6f}" for i, (x, y, z) in zip(ids, touched[np.array(ids) - 1] * 1e3)]
    write_points_lines(folder / "indexed.csv", rows, header="id,x,y,z\n")
    code, _, err = run(capfd, "calibrate", "--points", folder / "indexed.csv", "--cloud", folder / "cloud.npy", "--out", folder / "b.txt")
    assert code == 0, err
    _assert_matrix(folder / "b.txt", truth)


def test_cloud_in_mm_is_detected_and_the_override_is_obeyed(cell, capfd) -> None:
    folder, _, cloud, truth = cell
    np.save(folder / "cloud_mm.npy", cloud * 1e3)
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "points.txt", "--cloud", folder / "cloud_mm.npy", "--out", folder / "m.txt")
    assert code == 0, err
    assert re.search(r"units mm \(detected", stdout)
    _assert_matrix(folder / "m.txt", truth)
    code, _, err = run(capfd, "calibrate", "--points", folder / "points.txt", "--cloud", folder / "cloud_mm.npy", "--out", folder / "m2.txt", "--cloud-units", "m")
    assert code == 2 and not (folder / "m2.txt").exists()
    assert "the cloud looks like mm" in err and "--cloud-units m was given" in err and assert_refusal(err)


def test_points_file_in_metres_without_header_is_named(cell, capfd) -> None:
    folder, touched, _, _ = cell
    write_points_lines(folder / "metres.txt", [f"{x:.9f} {y:.9f} {z:.9f}" for x, y, z in touched], header="")
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "metres.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt")
    assert code == 2 and stdout == ""
    assert "metres.txt" in err and "# units: m" in err and assert_refusal(err)


def test_roi_crops_and_an_empty_roi_is_refused(cell, capfd) -> None:
    folder, _, cloud, truth = cell
    lo, hi = cloud.min(axis=0) - 0.01, cloud.max(axis=0) + 0.01
    roi = ",".join(f"{v:.4f}" for v in (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "points.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt", f"--roi={roi}")
    assert code == 0, err
    assert "inside the ROI" in stdout
    code, _, err = run(capfd, "calibrate", "--points", folder / "points.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m2.txt", "--roi", "5,6,5,6,5,6")
    assert code == 2 and "no point" in err
    code, _, err = run(capfd, "calibrate", "--points", folder / "points.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m2.txt", "--roi", "1,0,0,1,0,1")
    assert code == 2 and "x0 < x1" in err


def test_unknown_format_and_clashing_outputs_are_refused_before_work(cell, capfd) -> None:
    folder = cell[0]
    code, _, err = run(capfd, "calibrate", "--points", folder / "points.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt", "--format", "json,toml")
    assert code == 2 and "unknown format 'toml'" in err
    code, _, err = run(capfd, "calibrate", "--points", folder / "points.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.json", "--format", "json")
    assert code == 2 and "suffix" in err
    code, _, err = run(capfd, "calibrate", "--points", folder / "points.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt", "--format", "json", "--report", folder / "m.json")
    assert code == 2 and "the same file as another output" in err
    assert not (folder / "m.txt").exists()


def test_verify_reports_distances_and_catches_a_wrong_matrix(cell, capfd) -> None:
    folder, _, _, truth = cell
    calib.write_matrix(folder / "good.txt", truth)
    code, stdout, err = run(capfd, "verify", "--matrix", folder / "good.txt", "--points", folder / "points.txt", "--cloud", folder / "cloud.npy", "--report", folder / "v.json")
    assert code == 0, err
    rep = json.loads((folder / "v.json").read_text())
    assert rep["verdict"] == "ok" and rep["distance_max_mm"] < 1e-3 and len(rep["points"]) == 15
    shifted = truth.copy()
    shifted[:3, 3] += [1.5e-3, 0.0, 0.0]
    calib.write_matrix(folder / "bad.txt", shifted)
    code, stdout, err = run(capfd, "verify", "--matrix", folder / "bad.txt", "--points", folder / "points.txt", "--cloud", folder / "cloud.npy")
    assert code == 1 and "verdict poor" in stdout and re.search(r"distance RMS 1\.5000 mm", stdout)
    shifted[:3, 3] += [3.5e-3, 0.0, 0.0]
    calib.write_matrix(folder / "worse.txt", shifted)
    code, stdout, err = run(capfd, "verify", "--matrix", folder / "worse.txt", "--points", folder / "points.txt", "--cloud", folder / "cloud.npy")
    assert code == 2 and "verdict fail" in stdout and "disagree" in err


def test_transform_points_and_clouds_both_ways(cell, capfd) -> None:
    folder, touched, cloud, truth = cell
    calib.write_matrix(folder / "m.txt", truth)
    vertices_camera = calib.apply_transform(calib.invert_transform(truth), touched)
    calib.write_points(folder / "cam.txt", vertices_camera, frame="camera optical")
    code, stdout, err = run(capfd, "transform", "--matrix", folder / "m.txt", folder / "cam.txt", folder / "base.txt")
    assert code == 0, err
    np.testing.assert_allclose(calib.read_points(folder / "base.txt"), touched, atol=1e-9)
    code, _, err = run(capfd, "transform", "--matrix", folder / "m.txt", folder / "base.txt", folder / "back.txt", "--inverse")
    assert code == 0, err
    np.testing.assert_allclose(calib.read_points(folder / "back.txt"), vertices_camera, atol=1e-9)
    # A cloud in mm with colours and normals: the unit is kept, the normals turn, the colours stay.
    from calib import o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud[:2000] * 1e3))
    pcd.colors = o3d.utility.Vector3dVector(np.tile([0.2, 0.4, 0.6], (2000, 1)))
    pcd.normals = o3d.utility.Vector3dVector(np.tile([0.0, 0.0, -1.0], (2000, 1)))
    o3d.io.write_point_cloud(str(folder / "c_mm.ply"), pcd)
    code, _, err = run(capfd, "transform", "--matrix", folder / "m.txt", folder / "c_mm.ply", folder / "c_base.ply")
    assert code == 0, err
    moved = o3d.io.read_point_cloud(str(folder / "c_base.ply"))
    np.testing.assert_allclose(np.asarray(moved.points) * 1e-3, calib.apply_transform(truth, cloud[:2000]), atol=1e-9)
    np.testing.assert_allclose(np.asarray(moved.normals), np.tile(truth[:3, :3] @ [0.0, 0.0, -1.0], (2000, 1)), atol=1e-9)
    np.testing.assert_allclose(np.asarray(moved.colors), np.tile([0.2, 0.4, 0.6], (2000, 1)), atol=1e-2)
    code, _, err = run(capfd, "transform", "--matrix", folder / "m.txt", folder / "c_mm.ply", folder / "c_base.ply")
    assert code == 2 and "already exists" in err


@pytest.mark.parametrize(("content", "match"), [
    ("", "no data rows"),
    ("1 2 3\n4 5\n", "line 2"),
    ("1 2 3\nabc 1 2\n", "line 2: not a number"),
    ("1 2 3\nnan 1 2\n", "NaN or infinite"),
])
def test_bad_points_files_through_calibrate(cell, capfd, content, match) -> None:
    folder = cell[0]
    (folder / "bad.txt").write_text(content)
    before = set(os.listdir(folder))
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "bad.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt")
    assert code == 2 and stdout == ""
    assert assert_refusal(err) and "bad.txt" in err and re.search(match, err)
    assert set(os.listdir(folder)) == before


def test_duplicate_touched_points_are_refused(cell, capfd) -> None:
    folder, touched, _, _ = cell
    dup = touched.copy()
    dup[9] = dup[3]
    calib.write_points(folder / "dup.txt", dup)
    code, _, err = run(capfd, "calibrate", "--points", folder / "dup.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt")
    assert code == 2 and "dup.txt" in err and "same point" in err


def test_vertex_id_out_of_range_is_refused(cell, capfd) -> None:
    folder, touched, _, _ = cell
    calib.write_points(folder / "nine.txt", touched[:9])
    code, _, err = run(capfd, "calibrate", "--points", folder / "nine.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt", "--vertex-ids", "1-8,16")
    assert code == 2 and "vertex 16 is out of range" in err


def test_huge_cloud_is_refused_with_its_limit(cell, capfd) -> None:
    folder = cell[0]
    header = b"ply\nformat binary_little_endian 1.0\nelement vertex 900000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    (folder / "huge.ply").write_bytes(header + b"\0" * 1200)
    code, _, err = run(capfd, "calibrate", "--points", folder / "points.txt", "--cloud", folder / "huge.ply", "--out", folder / "m.txt")
    assert code == 2 and "huge.ply" in err and "limit" in err


def test_coplanar_touched_points_are_refused(cell, capfd) -> None:
    folder, touched, _, _ = cell
    flat = touched.copy()
    flat[:, 2] = touched[:, 2].mean()
    flat[:, 0] += np.arange(15) * 2e-3  # vertices above one another would be duplicates once flattened
    calib.write_points(folder / "flat.txt", flat)
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "flat.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt")
    assert code == 2 and stdout == "" and "flat.txt" in err and "lie in one plane" in err and assert_refusal(err)


def test_cloud_with_too_few_faces_is_refused(cell, capfd) -> None:
    # Only the cubes' tops: one face direction, which cannot fix the piece.
    folder, touched, cloud, truth = cell
    target = calib.load_target()
    base_from_target = calib.rigid_transform_kabsch(target.vertices_target, touched)
    pts = calib.apply_transform(calib.invert_transform(base_from_target) @ truth, cloud)
    tops = np.isin(np.round(pts[:, 2], 6), [0.06, 0.105, 0.135])
    np.save(folder / "tops.npy", cloud[tops])
    code, stdout, err = run(capfd, "calibrate", "--points", folder / "points.txt", "--cloud", folder / "tops.npy", "--out", folder / "m.txt")
    assert code == 2 and stdout == "" and "tops.npy" in err and re.search(r"found \d+ faces, needed 3", err)
    assert not (folder / "m.txt").exists()


def test_huge_points_file_is_refused_unread(cell, capfd) -> None:
    folder = cell[0]
    with open(folder / "big.txt", "w") as fh:
        fh.write("1.0 2.0 3.0\n" * 100_000)
    code, _, err = run(capfd, "calibrate", "--points", folder / "big.txt", "--cloud", folder / "cloud.npy", "--out", folder / "m.txt")
    assert code == 2 and "big.txt" in err and "limit 1 MiB" in err
