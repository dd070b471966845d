"""Finding the table when a wall fills more of the view than the table does (``calib.detect.find_background``).

A camera tilted up sees the wall behind the table as the cloud's dominant plane. Taking the dominant plane for the
table (the default, ``table_candidates=1``) keeps only what stands in front of the wall, which leaves nothing of the
piece. With ``table_candidates=3`` (``--table-candidates 3``) a plane with nothing of the target's size on it is passed
over and the next plane is tried. The expectation is independent: the same cloud without the wall, and the synthetic
capture's truth.
"""

from __future__ import annotations

import numpy as np
import pytest

import calib
from calib import apply_transform, invert_transform, rotation_angle_rad
from sim.cli import main

from _refusal import assert_refusal  # noqa: E402
from _synthetic import SEED, synthetic_capture, synthetic_target_from_camera  # noqa: E402

GRID_M = 4e-3  # the table's and the wall's point spacing
TRY_THREE = calib.PlaneDetectionOptions(table_candidates=3)


def _grid(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    u, v = np.meshgrid(a, b, indexing="ij")
    return np.column_stack([u.ravel(), v.ravel()])


def _scene(target: calib.Target, *, wall: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(touched_base, cloud_camera, base_from_camera): the synthetic piece on a table, and a wall 0.7 m behind the piece
    with more points than the table."""
    touched, piece_camera, truth = synthetic_capture(target, np.random.default_rng(SEED))
    lo, hi = target.bounds_m()
    xy = _grid(np.arange(lo[0] - 0.3, hi[0] + 0.3, GRID_M), np.arange(lo[1] - 0.3, hi[1] + 0.3, GRID_M))
    under = np.zeros(len(xy), bool)  # the table under the piece is hidden
    for cube in target.cubes:
        c = np.asarray(cube.min_corner_m)
        if abs(c[2] - lo[2]) < 1e-12:
            under |= np.all((xy >= c[:2]) & (xy <= c[:2] + cube.edge_m), axis=1)
    background = [np.column_stack([xy[~under], np.full((~under).sum(), lo[2])])]
    if wall:
        yz = _grid(np.arange(lo[1] - 1.0, hi[1] + 1.0, GRID_M), np.arange(lo[2], lo[2] + 1.2, GRID_M))
        background.append(np.column_stack([np.full(len(yz), lo[0] - 0.7), yz]))
    camera_from_target = invert_transform(synthetic_target_from_camera(target))
    return touched, np.concatenate([piece_camera, apply_transform(camera_from_target, np.concatenate(background))]), truth


@pytest.fixture(scope="module")
def target() -> calib.Target:
    return calib.load_target()


def test_a_wall_larger_than_the_table_is_passed_over(target: calib.Target) -> None:
    """With the wall, the table and the piece found are the ones found without it, and the wall, the dominant plane (more
    voxels than the table), is reported as a plane passed over. (The faces themselves are drawn from other random
    numbers, so the next test checks them through the calibration.)"""
    _, cloud, _ = _scene(target, wall=True)
    _, no_wall, _ = _scene(target, wall=False)
    size = target.size_m()
    found, info = calib.detect_planes(cloud, target_size_m=size, rng=np.random.default_rng(0), options=TRY_THREE)
    _, info_alone = calib.detect_planes(no_wall, target_size_m=size, rng=np.random.default_rng(0), options=TRY_THREE)
    assert info["table"] is not None and "planes_not_the_table" in info and "planes_not_the_table" not in info_alone
    (passed,) = info["planes_not_the_table"]
    assert passed["inliers"] > info["table"]["inliers"]  # the wall's voxels outnumber the table's
    np.testing.assert_allclose(info["table"]["normal"], info_alone["table"]["normal"], atol=1e-9)
    assert abs(info["table"]["offset_m"] - info_alone["table"]["offset_m"]) < 1e-9
    # The same piece stands on the same table; its cluster may gain or lose a few voxels at the table's edge, where the
    # band kept above the table follows the noise estimate, which samples other voxels with the wall in the cloud.
    assert abs(info["cluster_points"] - info_alone["cluster_points"]) < 0.01 * info_alone["cluster_points"]
    assert len(found) >= 9


def test_the_wall_scene_calibrates_to_the_truth(target: calib.Target) -> None:
    """The whole calibration through the wall scene: exact planes, exact transform (1 um, 1e-6 rad)."""
    touched, cloud, truth = _scene(target, wall=True)
    cal = calib.calibrate(touched, cloud, target=target, rng=np.random.default_rng(0), detection=TRY_THREE)
    assert len(cal.vertex_ids) == 15
    assert rotation_angle_rad(cal.base_from_camera[:3, :3] @ truth[:3, :3].T) < 1e-6
    assert np.linalg.norm(cal.base_from_camera[:3, 3] - truth[:3, 3]) < 1e-6


def test_by_default_the_wall_is_taken_for_the_table(target: calib.Target) -> None:
    """The default keeps the dominant plane, so the wall scene is refused, with the option that helps named."""
    _, cloud, _ = _scene(target, wall=True)
    with pytest.raises(calib.PlaneDetectionError, match=r"nothing of the target's size stands on the table(.|\n)*--table-candidates 3"):
        calib.detect_planes(cloud, target_size_m=target.size_m(), rng=np.random.default_rng(0))


def test_without_a_wall_more_candidates_change_nothing(target: calib.Target) -> None:
    """Where the dominant plane has the piece on it, the next planes are never tried: the same planes, bit for bit."""
    _, cloud, _ = _scene(target, wall=False)
    one, info_one = calib.detect_planes(cloud, target_size_m=target.size_m(), rng=np.random.default_rng(0))
    three, info_three = calib.detect_planes(cloud, target_size_m=target.size_m(), rng=np.random.default_rng(0), options=TRY_THREE)
    assert info_one == info_three and len(one) == len(three)
    for a, b in zip(one, three):
        assert np.array_equal(a.normal, b.normal) and a.offset_m == b.offset_m and np.array_equal(a.inliers, b.inliers)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_table_candidates_must_be_a_whole_number_of_at_least_one(bad) -> None:
    with pytest.raises(calib.InputError, match="table_candidates must be a whole number of at least 1"):
        calib.PlaneDetectionOptions(table_candidates=bad)


def test_calibrate_cli_takes_table_candidates(target: calib.Target, tmp_path, capsys) -> None:
    """``cubecal calibrate``: refused by default with the hint and no file written; calibrated with ``--table-candidates 3``."""
    touched, cloud, truth = _scene(target, wall=True)
    calib.write_points(tmp_path / "points.txt", touched)
    calib.write_cloud(tmp_path / "cloud.ply", cloud)
    common = ["calibrate", "--points", str(tmp_path / "points.txt"), "--cloud", str(tmp_path / "cloud.ply")]
    assert main(common + ["--out", str(tmp_path / "refused.txt")]) == 2
    err = assert_refusal(capsys.readouterr().err)
    assert "--table-candidates 3" in err and not (tmp_path / "refused.txt").exists()
    assert main(common + ["--out", str(tmp_path / "m.txt"), "--table-candidates", "0"]) == 2
    assert "--table-candidates must be at least 1" in capsys.readouterr().err
    assert main(common + ["--out", str(tmp_path / "m.txt"), "--table-candidates", "3"]) in (0, 1)
    estimate = calib.read_matrix(tmp_path / "m.txt")
    assert rotation_angle_rad(estimate[:3, :3] @ truth[:3, :3].T) < 1e-6
    assert np.linalg.norm(estimate[:3, 3] - truth[:3, 3]) < 1e-6
