"""Bad input to ``cubecal calibrate``: one line on stderr, exit code 2, no traceback, nothing written.

Every case runs ``sim.cli.main`` in-process; a few also run through a real
``python -m sim.cli`` subprocess, where a traceback or a C library's message
would show on the real stderr. The valid inputs are small synthetic files
(a noise-free cloud of the target's visible faces and its 15 touched
vertices), so no capture from the twin is needed. At the end, the file
formats themselves are round-tripped.

In-process runs use ``capfd`` rather than ``capsys``: it also sees what C code
(Open3D, RPly) writes straight to file descriptor 2, which ``capsys`` misses.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import calib
from calib import PlaneDetectionError, transform_from_rt
from sim.cli import main

from _refusal import assert_refusal  # noqa: E402
from _synthetic import SEED, synthetic_capture  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]
ERROR_PREFIX = "cubecal calibrate: error:"
EXIT_BAD_INPUT = 2

# The synthetic capture: noise-free, so the calibration is exact up to rounding and RANSAC refits.
ATOL_SYNTHETIC_M = 1e-6
ATOL_SYNTHETIC_ROTATION = 1e-6
# Matrix file: 12 significant digits ("% .12g"): 1e-12 relative on rotation entries and on mm.
ATOL_MATRIX_ROTATION = 1e-11
ATOL_MATRIX_TRANSLATION_M = 1e-11
# Points file: 6 decimals in the file's unit: 5e-7 mm = 5e-10 m in mm files, 5e-7 m in m files.
ATOL_POINTS_MM_FILE_M = 5e-10 + 1e-15
ATOL_POINTS_M_FILE_M = 5e-7 + 1e-15
ATOL_PARSE_M = 1e-15


# ----------------------------------------------------------------- synthetic capture


class Files:
    """Valid input files in one folder, and helpers to write bad ones beside them."""

    def __init__(self, folder: Path, touched_base: np.ndarray, cloud_camera: np.ndarray, base_from_camera: np.ndarray):
        self.folder = folder
        self.touched_base = touched_base
        self.cloud_camera = cloud_camera
        self.base_from_camera = base_from_camera
        self.points = folder / "points.txt"
        self.cloud = folder / "cloud.npy"
        calib.write_points(self.points, touched_base)
        np.save(self.cloud, cloud_camera)
        self.out = folder / "base_from_camera.txt"

    def good_lines(self) -> list[str]:
        return [f"{x:.6f} {y:.6f} {z:.6f}" for x, y, z in self.touched_base * 1e3]

    def text(self, name: str, text: str) -> Path:
        path = self.folder / name
        path.write_text(text)
        return path

    def binary(self, name: str, data: bytes) -> Path:
        path = self.folder / name
        path.write_bytes(data)
        return path

    def npy(self, name: str, array: np.ndarray) -> Path:
        path = self.folder / name
        np.save(path, array)
        return path


@pytest.fixture(scope="module")
def capture_arrays() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return synthetic_capture(calib.load_target(), np.random.default_rng(SEED))


@pytest.fixture
def files(tmp_path: Path, capture_arrays) -> Files:
    return Files(tmp_path, *capture_arrays)


def run_calibrate(capfd: pytest.CaptureFixture, *args: str | Path) -> tuple[int, str, str]:
    code = main(["calibrate", *map(str, args)])
    out, err = capfd.readouterr()
    return code, out, err


def assert_one_line_error(err: str, *, names: str | Path | None) -> str:
    """stderr is one refusal ``cubecal calibrate: error: <cause>`` (tests/_refusal.py) naming ``names`` in its cause; returns the message."""
    text = assert_refusal(err, prog=ERROR_PREFIX.removesuffix(": error:"))
    if names is not None:
        assert Path(names).name in text.splitlines()[0], f"the cause does not name {Path(names).name}: {text}"
    return text


def assert_nothing_written(folder: Path, before: set[str]) -> None:
    """No new file in ``folder``, not even a hidden temporary one left by an atomic write."""
    assert set(os.listdir(folder)) == before


# ----------------------------------------------------------------- the bad inputs

# Each case writes its bad file beside the valid ones and returns
# (points path, cloud path, offending path, pattern the message must contain).
Case = Callable[[Files], tuple[Path, Path, Path, str]]


def _missing_points(f: Files):
    path = f.folder / "no_such_points.txt"
    return path, f.cloud, path, "file not found"


def _missing_cloud(f: Files):
    path = f.folder / "no_such_cloud.ply"
    return f.points, path, path, "file not found"


def _points_14_rows(f: Files):
    path = f.text("points_14.txt", "\n".join(f.good_lines()[:14]) + "\n")
    return path, f.cloud, path, r"14 rows; a calibration takes 9 to 15 vertices, and fewer than 15 must be named by --vertex-ids"


def _points_16_rows(f: Files):
    path = f.text("points_16.txt", "\n".join(f.good_lines() + ["1 2 3"]) + "\n")
    return path, f.cloud, path, r"16 rows.*needs 15"


def _points_non_numeric(f: Files):
    lines = f.good_lines()
    lines[6] = "12.5 abc 40.0"
    path = f.text("points_text.txt", "# units: mm\n" + "\n".join(lines) + "\n")
    return path, f.cloud, path, r"line 8: not a number in '12\.5 abc 40\.0'"


def _points_two_columns(f: Files):
    lines = f.good_lines()
    lines[2] = "12.5 40.0"
    path = f.text("points_cols.txt", "\n".join(lines) + "\n")
    return path, f.cloud, path, r"line 3: 2 values, expected 3"


def _points_four_columns(f: Files):
    lines = f.good_lines()
    lines[14] += " 7.0"
    path = f.text("points_cols4.txt", "\n".join(lines) + "\n")
    return path, f.cloud, path, r"line 15: 4 values, expected 3"


def _points_nan(f: Files):
    lines = f.good_lines()
    lines[4] = "1.0 nan 3.0"
    path = f.text("points_nan.txt", "\n".join(lines) + "\n")
    return path, f.cloud, path, r"line 5: NaN or infinite value"


def _points_empty(f: Files):
    return (path := f.text("points_empty.txt", "")), f.cloud, path, r"no data rows \(empty file\?\)"


def _points_only_comments(f: Files):
    return (path := f.text("points_comments.txt", "# units: mm\n\n# nothing touched yet\n")), f.cloud, path, "no data rows"


def _points_unknown_unit(f: Files):
    path = f.text("points_cm.txt", "# units: cm\n" + "\n".join(f.good_lines()) + "\n")
    return path, f.cloud, path, r"line 1: unknown unit 'cm'; expected 'mm' or 'm'"


def _points_binary(f: Files):
    return (path := f.binary("points_binary.txt", bytes(range(256)) * 4)), f.cloud, path, "cannot be read as text"


def _points_folder(f: Files):
    (path := f.folder / "points_dir").mkdir()
    return path, f.cloud, path, "is a folder"


def _cloud_empty_ply(f: Files):
    return f.points, (path := f.binary("cloud_empty.ply", b"")), path, "empty file"


def _cloud_empty_npy(f: Files):
    return f.points, (path := f.binary("cloud_empty.npy", b"")), path, "empty file"


def _cloud_ply_zero_points(f: Files):
    header = "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    return f.points, (path := f.text("cloud_zero.ply", header)), path, r"no points could be read \(not a valid PLY cloud\?\)"


def _cloud_ply_garbage(f: Files):
    return f.points, (path := f.binary("cloud_garbage.ply", np.random.default_rng(0).bytes(512))), path, "not a PLY file"


def _cloud_xyz_garbage(f: Files):
    return f.points, (path := f.text("cloud_garbage.xyz", "hello world\nfoo bar baz\n")), path, "no points could be read"


def _cloud_npy_garbage(f: Files):
    return f.points, (path := f.binary("cloud_garbage.npy", np.random.default_rng(0).bytes(512))), path, "not a numeric numpy array file"


def _cloud_npy_two_columns(f: Files):
    return f.points, (path := f.npy("cloud_2col.npy", np.ones((2000, 2)))), path, r"array of shape \(2000, 2\), expected \(N, 3\)"


def _cloud_npy_all_nan(f: Files):
    return f.points, (path := f.npy("cloud_nan.npy", np.full((2000, 3), np.nan))), path, "every point is NaN, infinite or zero"


def _cloud_npy_strings(f: Files):
    return f.points, (path := f.npy("cloud_strings.npy", np.full((2000, 3), "a"))), path, "expected"


def _cloud_too_few_points(f: Files):
    return f.points, (path := f.npy("cloud_10.npy", f.cloud_camera[:10])), path, r"10 points.*at least 1000"


def _cloud_random_noise(f: Files):
    noise = np.random.default_rng(1).uniform(-0.5, 0.5, size=(3000, 3)) + [0.0, 0.0, 1.0]  # a 1 m box, 1 m ahead
    return f.points, (path := f.npy("cloud_noise.npy", noise)), path, r"found 0 faces, needed 3"


def _cloud_unknown_suffix(f: Files):
    return f.points, (path := f.text("cloud.txt", "0 0 1\n" * 2000)), path, r"unknown format '\.txt'; expected one of \.ply"


BAD_INPUTS: dict[str, Case] = {
    "missing-points": _missing_points,
    "missing-cloud": _missing_cloud,
    "points-14-rows": _points_14_rows,
    "points-16-rows": _points_16_rows,
    "points-non-numeric": _points_non_numeric,
    "points-two-columns": _points_two_columns,
    "points-four-columns": _points_four_columns,
    "points-nan": _points_nan,
    "points-empty": _points_empty,
    "points-only-comments": _points_only_comments,
    "points-unknown-unit": _points_unknown_unit,
    "points-binary": _points_binary,
    "points-folder": _points_folder,
    "cloud-empty-ply": _cloud_empty_ply,
    "cloud-empty-npy": _cloud_empty_npy,
    "cloud-ply-zero-points": _cloud_ply_zero_points,
    "cloud-ply-garbage": _cloud_ply_garbage,
    "cloud-xyz-garbage": _cloud_xyz_garbage,
    "cloud-npy-garbage": _cloud_npy_garbage,
    "cloud-npy-two-columns": _cloud_npy_two_columns,
    "cloud-npy-all-nan": _cloud_npy_all_nan,
    "cloud-npy-strings": _cloud_npy_strings,
    "cloud-too-few-points": _cloud_too_few_points,
    "cloud-random-noise": _cloud_random_noise,
    "cloud-unknown-suffix": _cloud_unknown_suffix,
}
@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_gives_one_line_naming_the_file_and_writes_nothing(case: str, files: Files, capfd) -> None:
    points, cloud, offending, pattern = BAD_INPUTS[case](files)
    before = set(os.listdir(files.folder))

    code, out, err = run_calibrate(capfd, "--points", points, "--cloud", cloud, "--out", files.out, "--report", files.folder / "report.json")

    assert code == EXIT_BAD_INPUT
    assert out == ""
    message = assert_one_line_error(err, names=offending)
    assert re.search(pattern, message), f"{pattern!r} not in {message!r}"
    assert not files.out.exists()
    assert_nothing_written(files.folder, before)


# Errors raised inside calibrate(), without --report: still one line, and nothing written.
@pytest.mark.parametrize("case", ["points-14-rows", "points-16-rows", "cloud-too-few-points", "cloud-random-noise"])
def test_bad_input_inside_calibrate_gives_one_line_and_writes_nothing(case: str, files: Files, capfd) -> None:
    points, cloud, _, pattern = BAD_INPUTS[case](files)
    before = set(os.listdir(files.folder))

    code, out, err = run_calibrate(capfd, "--points", points, "--cloud", cloud, "--out", files.out)

    assert code == EXIT_BAD_INPUT
    message = assert_one_line_error(err, names=None)
    assert re.search(pattern, message), f"{pattern!r} not in {message!r}"
    assert not files.out.exists()
    assert_nothing_written(files.folder, before)


def test_row_count_message_says_what_was_expected(files: Files, capfd) -> None:
    points, cloud, _, _ = _points_14_rows(files)
    code, _, err = run_calibrate(capfd, "--points", points, "--cloud", cloud, "--out", files.out)
    assert code == EXIT_BAD_INPUT
    assert re.search(r"points file \S+ has 14 rows", err) and "needs 15" in err


def test_cloud_without_the_target_is_a_plane_detection_error(files: Files) -> None:
    _, cloud, _, _ = _cloud_random_noise(files)
    target = calib.load_target()
    with pytest.raises(PlaneDetectionError, match="found 0 faces, needed 3") as exc_info:
        calib.calibrate(files.touched_base, calib.read_cloud(cloud), target=target, rng=np.random.default_rng(0))
    assert exc_info.value.found == 0 and exc_info.value.needed == 3


def test_target_sized_noise_blob_is_not_calibrated(files: Files, capfd) -> None:
    # Uniform noise filling a 12 cm box 0.6 m ahead: the size of the target, but no faces in it.
    blob = np.random.default_rng(0).uniform(-0.06, 0.06, size=(5000, 3)) + [0.0, 0.0, 0.6]
    cloud = files.npy("cloud_blob.npy", blob)
    before = set(os.listdir(files.folder))

    code, _, err = run_calibrate(capfd, "--points", files.points, "--cloud", cloud, "--out", files.out)

    assert code == EXIT_BAD_INPUT, f"exit {code}: a calibration from noise was accepted"
    assert_one_line_error(err, names=None)
    assert_nothing_written(files.folder, before)


# ----------------------------------------------------------------- the valid path and --out


def test_valid_synthetic_files_calibrate_to_the_truth(files: Files, capfd) -> None:
    # The baseline the bad cases are variations of: these files do calibrate.
    code, out, err = run_calibrate(capfd, "--points", files.points, "--cloud", files.cloud, "--out", files.out)
    assert code == 0, err
    assert "base_from_camera written to" in out
    base_from_camera = calib.read_matrix(files.out)
    np.testing.assert_allclose(base_from_camera[:3, :3], files.base_from_camera[:3, :3], atol=ATOL_SYNTHETIC_ROTATION)
    np.testing.assert_allclose(base_from_camera[:3, 3], files.base_from_camera[:3, 3], atol=ATOL_SYNTHETIC_M)


def test_out_in_missing_folder_is_refused(files: Files, capfd) -> None:
    out = files.folder / "no_such_folder" / "base_from_camera.txt"
    before = set(os.listdir(files.folder))

    code, _, err = run_calibrate(capfd, "--points", files.points, "--cloud", files.cloud, "--out", out)

    assert code == EXIT_BAD_INPUT
    message = assert_one_line_error(err, names=out)
    assert "folder" in message and "no_such_folder" in message and "does not exist" in message
    assert not out.parent.exists()
    assert_nothing_written(files.folder, before)


def test_out_in_missing_folder_leaves_no_report(files: Files, capfd) -> None:
    out = files.folder / "no_such_folder" / "base_from_camera.txt"
    report = files.folder / "report.json"

    code, _, _ = run_calibrate(capfd, "--points", files.points, "--cloud", files.cloud, "--out", out, "--report", report)

    assert code == EXIT_BAD_INPUT
    assert not report.exists()


def test_existing_out_is_refused_without_force_and_left_byte_identical(files: Files, capfd) -> None:
    content = b"# someone else's matrix\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n"
    files.out.write_bytes(content)
    before = set(os.listdir(files.folder))

    code, out, err = run_calibrate(capfd, "--points", files.points, "--cloud", files.cloud, "--out", files.out)

    assert code == EXIT_BAD_INPUT
    assert out == ""
    message = assert_one_line_error(err, names=files.out)
    assert "already exists; pass --force to replace it" in message
    assert files.out.read_bytes() == content
    assert_nothing_written(files.folder, before)


def test_existing_report_is_refused_without_force(files: Files, capfd) -> None:
    report = files.folder / "report.json"
    report.write_bytes(b'{"keep": "me"}\n')
    before = set(os.listdir(files.folder))

    code, _, err = run_calibrate(capfd, "--points", files.points, "--cloud", files.cloud, "--out", files.out, "--report", report)

    assert code == EXIT_BAD_INPUT
    assert "already exists" in assert_one_line_error(err, names=report)
    assert report.read_bytes() == b'{"keep": "me"}\n'
    assert not files.out.exists()
    assert_nothing_written(files.folder, before)


@pytest.mark.parametrize("case", ["points-nan", "cloud-too-few-points", "cloud-ply-zero-points"])
def test_existing_out_survives_a_failed_forced_run(case: str, files: Files, capfd) -> None:
    content = b"1 0 0 10\n0 1 0 20\n0 0 1 30\n0 0 0 1\n"
    files.out.write_bytes(content)
    points, cloud, _, _ = BAD_INPUTS[case](files)
    before = set(os.listdir(files.folder))

    code, _, err = run_calibrate(capfd, "--points", points, "--cloud", cloud, "--out", files.out, "--force")

    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, names=None)
    assert files.out.read_bytes() == content
    assert_nothing_written(files.folder, before)


# ----------------------------------------------------------------- through a real process


def run_subprocess(*args: str | Path, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))
    return subprocess.run([sys.executable, "-m", "sim.cli", *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("case", ["missing-points", "points-non-numeric", "cloud-ply-garbage"])
def test_bad_input_through_a_real_process_has_no_traceback(case: str, files: Files) -> None:
    points, cloud, offending, _ = BAD_INPUTS[case](files)
    before = set(os.listdir(files.folder))

    result = run_subprocess("calibrate", "--points", points, "--cloud", cloud, "--out", files.out, cwd=files.folder)

    assert result.returncode == EXIT_BAD_INPUT
    assert result.stdout == ""
    assert_one_line_error(result.stderr, names=offending)
    assert_nothing_written(files.folder, before)


def test_target_json_array_through_a_real_process_has_no_traceback(files: Files) -> None:
    target = files.text("target_list.json", "[1, 2, 3]\n")

    result = run_subprocess("calibrate", "--points", files.points, "--cloud", files.cloud, "--out", files.out, "--target", target, cwd=files.folder)

    assert "Traceback" not in result.stderr
    assert result.returncode == EXIT_BAD_INPUT
    assert_one_line_error(result.stderr, names=target)


def test_malformed_target_json_gives_one_line(files: Files, capfd) -> None:
    target = files.text("target_bad.json", '{"cubes": [')
    code, _, err = run_calibrate(capfd, "--points", files.points, "--cloud", files.cloud, "--out", files.out, "--target", target)
    assert code == EXIT_BAD_INPUT
    assert "cannot be read as JSON" in assert_one_line_error(err, names=target)
    assert not files.out.exists()


# ----------------------------------------------------------------- file formats round trip


def test_matrix_file_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(SEED)
    base_from_camera = transform_from_rt(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-1.5, 1.5, size=3))
    path = tmp_path / "base_from_camera.txt"

    calib.write_matrix(path, base_from_camera, comment="first line\nsecond line")

    text = path.read_text()
    assert "translation in mm" in text.splitlines()[1]
    assert "# first line\n# second line\n" in text
    in_file = np.loadtxt(path)  # the file is plain numpy text, translation in mm
    assert in_file.shape == (4, 4)
    np.testing.assert_allclose(in_file[:3, :3], base_from_camera[:3, :3], atol=ATOL_MATRIX_ROTATION)
    np.testing.assert_allclose(in_file[:3, 3], base_from_camera[:3, 3] * 1e3, atol=ATOL_MATRIX_TRANSLATION_M * 1e3)
    np.testing.assert_array_equal(in_file[3], [0.0, 0.0, 0.0, 1.0])
    read_back = calib.read_matrix(path)  # back in metres
    np.testing.assert_allclose(read_back[:3, :3], base_from_camera[:3, :3], atol=ATOL_MATRIX_ROTATION)
    np.testing.assert_allclose(read_back[:3, 3], base_from_camera[:3, 3], atol=ATOL_MATRIX_TRANSLATION_M)
    assert sorted(os.listdir(tmp_path)) == ["base_from_camera.txt"]  # no temporary file left


@pytest.mark.parametrize(
    ("text", "match"),
    [
        pytest.param("1 0 0 0\n0 1 0 0\n0 0 1 0\n", r"3 rows, expected 4 rows of 4 numbers", id="three-rows"),
        pytest.param("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n", r"last row is \[0\.0, 0\.0, 1\.0, 1\.0\], expected 0 0 0 1", id="last-row"),
        pytest.param("1 0 0 0\n0 1 0 0\n0 0 -1 0\n0 0 0 1\n", "not a rotation", id="reflection"),
        pytest.param("2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "not a rotation", id="scaled"),
    ],
)
def test_read_matrix_rejects_non_rigid_files(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "matrix.txt"
    path.write_text(text)
    with pytest.raises(calib.InputError, match=f"matrix file .*matrix.txt: .*{match}"):
        calib.read_matrix(path)


def test_points_file_round_trip_in_mm(tmp_path: Path) -> None:
    rng = np.random.default_rng(SEED)
    touched_base = rng.uniform(-1.0, 1.0, size=(15, 3))
    path = tmp_path / "points.txt"

    calib.write_points(path, touched_base, comment="operator: test")

    lines = path.read_text().splitlines()
    assert "# units: mm" in lines and "# operator: test" in lines
    np.testing.assert_allclose(np.loadtxt(path), touched_base * 1e3, atol=ATOL_POINTS_MM_FILE_M * 1e3)
    np.testing.assert_allclose(calib.read_points(path), touched_base, atol=ATOL_POINTS_MM_FILE_M)


def test_points_file_round_trip_in_m(tmp_path: Path) -> None:
    rng = np.random.default_rng(SEED + 1)
    touched_base = rng.uniform(-1.0, 1.0, size=(15, 3))
    path = tmp_path / "points_m.txt"

    calib.write_points(path, touched_base, units="m")

    assert "# units: m" in path.read_text().splitlines()
    np.testing.assert_allclose(calib.read_points(path), touched_base, atol=ATOL_POINTS_M_FILE_M)


@pytest.mark.parametrize(
    ("text", "expected_m"),
    [
        pytest.param("# units: m\n0.1 0.2 0.3\n-1 2.5e-1 0\n", [[0.1, 0.2, 0.3], [-1.0, 0.25, 0.0]], id="units-m"),
        pytest.param("#UNITS : M\n0.1 0.2 0.3\n", [[0.1, 0.2, 0.3]], id="units-header-case-and-spaces"),
        pytest.param("100, 200, 300\n-1.5,2,3e2\n", [[0.1, 0.2, 0.3], [-1.5e-3, 2e-3, 0.3]], id="commas-default-mm"),
        pytest.param("# touched today\n\n100 200 300   \n\t# a comment line\n  1\t2\t3\n", [[0.1, 0.2, 0.3], [1e-3, 2e-3, 3e-3]], id="comments-blank-lines-tabs"),
        pytest.param("100;200;300\r\n4 5 6\r\n", [[0.1, 0.2, 0.3], [4e-3, 5e-3, 6e-3]], id="semicolons-crlf"),
    ],
)
def test_read_points_accepts_the_documented_format(tmp_path: Path, text: str, expected_m: list[list[float]]) -> None:
    path = tmp_path / "points.txt"
    path.write_bytes(text.encode())
    np.testing.assert_allclose(calib.read_points(path), expected_m, atol=ATOL_PARSE_M)
