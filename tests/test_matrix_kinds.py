"""Every matrix file says what it holds, and every command that reads one refuses the wrong kind (issue 26, item 2).

The calibrations run once per module on the example set (``assets/examples``: points, a Zivid cloud in mm, the
capture joints in FANUC degrees, the LR Mate): the README's two flows, without joints and on the forearm.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import calib
from sim.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "assets" / "examples"
POINTS, CLOUD, JOINTS = EXAMPLES / "points.txt", EXAMPLES / "cloud_mm.ply", EXAMPLES / "joints.txt"
EXIT_BAD_INPUT = 2
# A matrix file holds 12 significant digits: 5e-13 on a rotation entry, 5e-9 mm on a translation up to 10 m.
ATOL_FILE_ROTATION = 1e-12
ATOL_FILE_M = 1e-11
# The exports hold metres to 12 decimals and the quaternion or rpy to 15: against the matrix file (12 digits in mm).
ATOL_EXPORT_M = 1e-9
ATOL_EXPORT_ROTATION = 1e-9


def run(capfd, *args) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out, err = capfd.readouterr()
    return code, out, err


def _rigid(seed: int, translation_scale_m: float = 1.5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    m = np.eye(4)
    m[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    m[:3, 3] = rng.uniform(-translation_scale_m, translation_scale_m, 3)
    return m


@pytest.fixture(scope="module")
def cells(tmp_path_factory) -> dict[str, Path]:
    """The README's two flows: ``plain/`` without joints, ``arm/`` on the forearm (both with --format json,yaml,urdf)."""
    root = tmp_path_factory.mktemp("kinds")
    plain, arm = root / "plain", root / "arm"
    plain.mkdir()
    arm.mkdir()
    assert main(["calibrate", "--points", str(POINTS), "--cloud", str(CLOUD), "--out", str(plain / "base_from_camera.txt"),
                 "--report", str(plain / "report.json"), "--format", "json,yaml,urdf"]) == 0
    assert main(["calibrate", "--points", str(POINTS), "--cloud", str(CLOUD), "--robot", "lrmate200id", "--joints", str(JOINTS),
                 "--out", str(arm / "base_from_camera.txt"), "--mount-out", str(arm / "mount_from_camera.txt"), "--format", "json,yaml,urdf"]) == 0
    return {"plain": plain, "arm": arm, "root": root}


# ----------------------------------------------------------------- the header, written and read back


@pytest.mark.parametrize(("kind", "frames", "expected_frames"), [
    ("base_from_camera", {}, "camera_optical (x right, y down, z forward) -> base"),
    ("mount_from_camera", {"target_frame": "link_3"}, "camera_optical (x right, y down, z forward) -> link_3"),
    ("camera_from_target", {}, "target -> camera_optical (x right, y down, z forward)"),
])
def test_every_kind_reads_back_bit_for_bit_at_the_files_precision(tmp_path: Path, kind: str, frames: dict, expected_frames: str) -> None:
    written = _rigid(sum(map(ord, kind)))
    path = tmp_path / f"{kind}.txt"
    calib.write_matrix(path, written, kind=kind, **frames, program="cubecal test", entries=[("valid at", "nowhere")], comment="a comment")
    numbers_mm = np.loadtxt(path)  # numpy's own parser: the file's numbers, translation in mm
    expected = numbers_mm.copy()
    expected[:3, 3] *= 1e-3
    mf = calib.load_matrix(path, kind=kind, option="--x")
    assert np.array_equal(mf.matrix, expected)  # bit for bit what the file holds
    np.testing.assert_allclose(mf.matrix[:3, :3], written[:3, :3], rtol=0, atol=ATOL_FILE_ROTATION)
    np.testing.assert_allclose(mf.matrix[:3, 3], written[:3, 3], rtol=0, atol=ATOL_FILE_M)
    assert (mf.kind, mf.kind_how, mf.frames, mf.units) == (kind, "kind line", expected_frames, "mm")
    assert re.fullmatch(r"cubecal test \S+", mf.written_by)
    assert mf.entry("valid at") == "nowhere" and "a comment" in mf.header
    lines = path.read_text().splitlines()
    assert lines[0].startswith(f"# {kind}: maps ") and "translation in mm" in lines[1]
    assert f"# kind: {kind}" in lines and "# units: translation mm, rotation unitless" in lines


def test_the_mount_matrix_names_its_links_and_read_mount_matrix_refuses_a_camera_pose(tmp_path: Path) -> None:
    mount = _rigid(1, 0.2)
    calib.write_mount_matrix(tmp_path / "m.txt", mount, mount_link="forearm_link", camera_link="cam_optical", robot="ur5")
    mf = calib.load_matrix(tmp_path / "m.txt")
    assert (mf.kind, mf.frames) == ("mount_from_camera", "cam_optical (x right, y down, z forward) -> forearm_link")
    assert (mf.entry("mount_link"), mf.entry("camera_link"), mf.entry("robot")) == ("forearm_link", "cam_optical", "ur5")
    matrix, link = calib.read_mount_matrix(tmp_path / "m.txt")
    assert link == "forearm_link" and np.array_equal(matrix, mf.matrix)
    calib.write_matrix(tmp_path / "b.txt", mount)
    with pytest.raises(calib.InputError, match=r"b\.txt holds base_from_camera, but mount_from_camera was expected; give it to --matrix \(verify, transform\)"):
        calib.read_mount_matrix(tmp_path / "b.txt")


def test_units_lines_and_the_first_line_of_older_files(tmp_path: Path) -> None:
    body = "1 0 0 0.1\n0 1 0 0.2\n0 0 1 0.3\n0 0 0 1\n"
    (tmp_path / "m.txt").write_text("# units: m\n" + body)
    (tmp_path / "t.txt").write_text("# units: translation m, rotation unitless\n" + body)
    for name in ("m.txt", "t.txt"):
        mf = calib.load_matrix(tmp_path / name)
        assert mf.units == "m" and mf.kind is None and mf.kind_how == "not stated"
        np.testing.assert_allclose(mf.matrix[:3, 3], [0.1, 0.2, 0.3], rtol=0, atol=ATOL_FILE_M)
    # A cubecal file from before kind lines: its first line names the kind.
    (tmp_path / "old.txt").write_text("# mount_from_camera: maps camera optical-frame coordinates to the mount link's\n# mount_link: link_3\n" + body)
    mf = calib.load_matrix(tmp_path / "old.txt")
    assert (mf.kind, mf.kind_how, mf.entry("mount_link")) == ("mount_from_camera", "first line", "link_3")
    with pytest.raises(calib.InputError, match="holds mount_from_camera, but --matrix takes base_from_camera"):
        calib.load_matrix(tmp_path / "old.txt", kind="base_from_camera", option="--matrix")
    (tmp_path / "cm.txt").write_text("# units: cm\n" + body)
    with pytest.raises(calib.InputError, match=r"cm\.txt, line 1: unknown units 'cm'"):
        calib.read_matrix(tmp_path / "cm.txt")
    (tmp_path / "two.txt").write_text("# kind: base_from_camera\n# kind: mount_from_camera\n" + body)
    with pytest.raises(calib.InputError, match="line 2: a second kind line"):
        calib.read_matrix(tmp_path / "two.txt")


def test_the_inverse_kind_is_named_as_the_inverse(tmp_path: Path) -> None:
    (tmp_path / "inv.txt").write_text("# kind: camera_from_base\n1 0 0 1\n0 1 0 2\n0 0 1 3\n0 0 0 1\n")
    with pytest.raises(calib.InputError, match=r"holds camera_from_base, the inverse of the base_from_camera that --matrix takes; "
                                               r"invert it first \(calib\.invert_transform\); transform --inverse"):
        calib.load_matrix(tmp_path / "inv.txt", kind="base_from_camera", option="--matrix")
    assert calib.read_matrix(tmp_path / "inv.txt")[0, 3] == pytest.approx(1e-3)  # without an expected kind, any kind is read


def test_a_file_without_a_kind_line_is_read_as_the_kind_asked_for(tmp_path: Path) -> None:
    (tmp_path / "own.txt").write_text("1 0 0 100\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    for kind in ("base_from_camera", "mount_from_camera"):
        mf = calib.load_matrix(tmp_path / "own.txt", kind=kind, option="--matrix")
        assert mf.kind is None and not mf.kind_checked
        assert mf.kind_report(kind, "--matrix") == {"file": str(tmp_path / "own.txt"), "kind": kind, "checked": False,
                                                    "how": f"the file does not say its kind: read as the {kind} that --matrix takes, not checked"}


# ----------------------------------------------------------------- the exports


def test_a_forearm_calibration_writes_no_base_from_camera_file_holding_the_mount(cells) -> None:
    arm = cells["arm"]
    assert sorted(p.name for p in arm.iterdir() if p.name != calib.MANIFEST_NAME) == ["base_from_camera.txt", "mount_from_camera.json", "mount_from_camera.txt",
                                                      "mount_from_camera.urdf", "mount_from_camera.yaml"]
    mount_file = calib.load_matrix(arm / "mount_from_camera.txt", kind="mount_from_camera")
    base_file = calib.load_matrix(arm / "base_from_camera.txt", kind="base_from_camera")
    mount = mount_file.matrix
    assert mount_file.entry("mount_link") == "link_3" and re.fullmatch(r"cubecal calibrate \S+", mount_file.written_by)
    assert base_file.entry("valid at") == "the capture joints -9, -32, 0, 0, 10, 0 (fanuc, deg) of lrmate200id only"
    assert np.linalg.norm(mount[:3, 3] - base_file.matrix[:3, 3]) > 0.1  # the two differ: 0.1 m is far beyond any file's precision
    from_json = calib.read_transform_json(arm / "mount_from_camera.json", parent_frame="link_3", kind="mount_from_camera")
    from_yaml = calib.read_easy_handeye_yaml(arm / "mount_from_camera.yaml", parent_frame="link_3", kind="mount_from_camera")
    origin = ET.fromstring((arm / "mount_from_camera.urdf").read_text()).find("origin").attrib
    from_urdf = np.eye(4)
    from_urdf[:3, :3] = calib.matrix_from_rpy([float(v) for v in origin["rpy"].split()])
    from_urdf[:3, 3] = [float(v) for v in origin["xyz"].split()]
    for name, exported in (("json", from_json), ("yaml", from_yaml), ("urdf", from_urdf)):
        np.testing.assert_allclose(exported[:3, :3], mount[:3, :3], rtol=0, atol=ATOL_EXPORT_ROTATION, err_msg=name)
        np.testing.assert_allclose(exported[:3, 3], mount[:3, 3], rtol=0, atol=ATOL_EXPORT_M, err_msg=name)
    obj = json.loads((arm / "mount_from_camera.json").read_text())
    assert (obj["kind"], obj["frames"]) == ("mount_from_camera", "camera_optical (x right, y down, z forward) -> link_3")
    assert re.fullmatch(r"cubecal calibrate \S+", obj["written_by"]) and obj["units"]["translation"] == "m"
    for suffix in ("yaml", "urdf"):
        text = (arm / f"mount_from_camera.{suffix}").read_text()
        assert "kind: mount_from_camera" in text and "frames: camera_optical (x right, y down, z forward) -> link_3" in text
        assert re.search(r"written by: cubecal calibrate \S+", text) and "metres" in text


def test_the_exports_without_joints_hold_base_from_camera_and_say_so(cells) -> None:
    plain = cells["plain"]
    base = calib.read_matrix(plain / "base_from_camera.txt", kind="base_from_camera")
    obj = json.loads((plain / "base_from_camera.json").read_text())
    assert (obj["kind"], obj["frames"]) == ("base_from_camera", "camera_optical (x right, y down, z forward) -> base")
    assert "kind: base_from_camera" in (plain / "base_from_camera.yaml").read_text()
    assert "kind: base_from_camera" in (plain / "base_from_camera.urdf").read_text()
    np.testing.assert_allclose(calib.read_transform_json(plain / "base_from_camera.json", kind="base_from_camera"), base, rtol=0, atol=ATOL_EXPORT_M)
    assert calib.load_matrix(plain / "base_from_camera.txt").entry("valid at").startswith("the capture pose only")


def test_the_json_and_yaml_readers_refuse_the_wrong_kind(cells) -> None:
    arm, plain = cells["arm"], cells["plain"]
    with pytest.raises(calib.InputError, match=r"transform JSON .*mount_from_camera\.json holds mount_from_camera, but base_from_camera was expected$"):
        calib.read_transform_json(arm / "mount_from_camera.json", kind="base_from_camera")
    with pytest.raises(calib.InputError, match=r"easy_handeye YAML .*mount_from_camera\.yaml holds mount_from_camera, but base_from_camera was expected$"):
        calib.read_easy_handeye_yaml(arm / "mount_from_camera.yaml", kind="base_from_camera")
    with pytest.raises(calib.InputError, match=r"base_from_camera\.yaml holds base_from_camera, but mount_from_camera was expected$"):
        calib.read_easy_handeye_yaml(plain / "base_from_camera.yaml", kind="mount_from_camera")


def test_without_mount_out_the_exports_are_named_mount_from_camera_beside_out(cells, capfd) -> None:
    folder = cells["root"] / "no_mount_out"
    folder.mkdir()
    code, out, err = run(capfd, "calibrate", "--points", POINTS, "--cloud", CLOUD, "--robot", "lrmate200id", "--joints", JOINTS,
                         "--out", folder / "cell.txt", "--format", "json")
    assert code == 0, err
    assert sorted(p.name for p in folder.iterdir() if p.name != calib.MANIFEST_NAME) == ["cell.txt", "mount_from_camera.json"]
    assert f"mount_from_camera exported to {folder / 'mount_from_camera.json'}" in out
    np.testing.assert_array_equal(calib.read_transform_json(folder / "mount_from_camera.json", kind="mount_from_camera"),
                                  calib.read_transform_json(cells["arm"] / "mount_from_camera.json"))  # the same run: bit for bit
    code, _, err = run(capfd, "calibrate", "--points", POINTS, "--cloud", CLOUD, "--robot", "lrmate200id", "--joints", JOINTS,
                       "--out", folder / "again.txt", "--format", "json")
    assert code == EXIT_BAD_INPUT and "mount_from_camera.json already exists" in err and not (folder / "again.txt").exists()


@pytest.mark.parametrize(("args", "message"), [
    (["--out", "mount_from_camera.txt"], r"--out .*mount_from_camera\.txt: --out holds base_from_camera"),
    (["--out", "m.txt", "--mount-out", "base_from_camera.txt"], r"--mount-out .*base_from_camera\.txt: it holds mount_from_camera"),
    (["--out", "m.txt", "--mount-out", "mount.json", "--format", "json"], r"--mount-out .*mount\.json: its suffix is that of the --format json file"),
])
def test_output_names_that_would_mislead_are_refused(tmp_path: Path, capfd, args: list[str], message: str) -> None:
    args = [str(tmp_path / a) if a.endswith((".txt", ".json")) else a for a in args]
    code, _, err = run(capfd, "calibrate", "--points", POINTS, "--cloud", CLOUD, "--robot", "lrmate200id", "--joints", JOINTS, *args)
    assert code == EXIT_BAD_INPUT and re.search(message, err), err
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------- the commands refuse the wrong kind


def test_every_reading_command_refuses_the_wrong_kind(cells, capfd) -> None:
    arm = cells["arm"]
    base, mount = arm / "base_from_camera.txt", arm / "mount_from_camera.txt"
    before = {p.name: p.read_bytes() for p in arm.iterdir()}
    wants_matrix = rf"matrix file {re.escape(str(mount))} holds mount_from_camera, but --matrix takes base_from_camera; give it to --mount \(verify, camera-pose\)"
    wants_mount = rf"matrix file {re.escape(str(base))} holds base_from_camera, but --mount takes mount_from_camera; give it to --matrix \(verify, transform\)"
    cases = [
        (["verify", "--matrix", mount, "--points", POINTS, "--cloud", CLOUD, "--report", arm / "v.json"], wants_matrix),
        (["verify", "--mount", base, "--robot", "lrmate200id", "--joints", JOINTS, "--points", POINTS, "--cloud", CLOUD, "--report", arm / "v.json"], wants_mount),
        (["transform", "--matrix", mount, POINTS, arm / "points_base.txt"], wants_matrix),
        (["camera-pose", "--mount", base, "--robot", "lrmate200id", "--joints", JOINTS, "--out", arm / "pose.txt", "--report", arm / "pose.json"], wants_mount),
    ]
    for argv, wants in cases:
        code, _, err = run(capfd, *argv)
        assert code == EXIT_BAD_INPUT, (argv, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and re.fullmatch(rf"cubecal {argv[0]}: error: {wants}", lines[0]), (argv, err)
    assert {p.name: p.read_bytes() for p in arm.iterdir()} == before  # nothing written, nothing changed


def test_a_file_without_a_kind_line_is_used_and_reported_unchecked(cells, capfd) -> None:
    arm, folder = cells["arm"], cells["root"] / "own"
    folder.mkdir()
    for name in ("base_from_camera.txt", "mount_from_camera.txt"):  # the user's own: the numbers only
        (folder / name).write_text("".join(line + "\n" for line in (arm / name).read_text().splitlines() if not line.startswith("#")))
    code, out, err = run(capfd, "verify", "--matrix", folder / "base_from_camera.txt", "--points", POINTS, "--cloud", CLOUD, "--report", folder / "v.json")
    assert code == 0, err
    assert "does not say its kind (no '# kind:' line); read as the base_from_camera that --matrix takes, not checked" in err
    report = json.loads((folder / "v.json").read_text())
    assert report["matrix_kind"]["checked"] is False and report["matrix_kind"]["kind"] == "base_from_camera"
    code, out, err = run(capfd, "camera-pose", "--mount", folder / "mount_from_camera.txt", "--robot", "lrmate200id", "--joints", JOINTS,
                         "--out", folder / "pose.txt", "--report", folder / "pose.json")
    assert code == 0, err
    assert "read as the mount_from_camera that --mount takes, not checked" in err
    assert json.loads((folder / "pose.json").read_text())["mount_kind"]["checked"] is False
    pose = calib.load_matrix(folder / "pose.txt", kind="base_from_camera")  # camera-pose's own file says its kind
    assert re.fullmatch(r"cubecal camera-pose \S+", pose.written_by)
    assert pose.entry("valid at") == "the joints -9, -32, 0, 0, 10, 0 (fanuc, deg) of lrmate200id only"
    # At the capture joints, the camera pose is the calibration's own base_from_camera (both files at 12 digits).
    np.testing.assert_allclose(pose.matrix, calib.read_matrix(arm / "base_from_camera.txt"), rtol=0, atol=1e-6)
    code, _, err = run(capfd, "transform", "--matrix", folder / "base_from_camera.txt", POINTS, folder / "points_base.txt")
    assert code == 0 and "not checked" in err
    # The mount given as a camera pose: verify fails, and now says what the file may be.
    code, _, err = run(capfd, "verify", "--matrix", folder / "mount_from_camera.txt", "--points", POINTS, "--cloud", CLOUD)
    assert code == EXIT_BAD_INPUT
    assert re.search(r"error: the touches disagree with .*; .*mount_from_camera\.txt does not say its kind: if it holds mount_from_camera, give it to --mount", err)


def test_a_kindless_translation_under_a_millimetre_gets_a_units_warning(tmp_path: Path, capfd) -> None:
    (tmp_path / "metres.txt").write_text("1 0 0 0.1\n0 1 0 0.2\n0 0 1 0.3\n0 0 0 1\n")
    code, _, err = run(capfd, "transform", "--matrix", tmp_path / "metres.txt", POINTS, tmp_path / "p.txt")
    assert code == 0  # a warning only: no such rule may refuse a valid file
    assert "translation 0.3742 mm, read as mm (the default); if the file is in metres, add a line '# units: m'" in err
