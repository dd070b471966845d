"""The rough edges a new user hit (issue 11, item 8), one test per behaviour.

Help texts, option names, the README's command lines, messages that lead with what is required,
``demo --spawn`` without a display, progress that advances with the work, the depth-scale hint,
the headers ``transform`` writes, no negative zeros, the target figure's labels, and the sweep's summary.
"""

from __future__ import annotations

import argparse
import io
import json
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

import calib
from sim.cli import main
from sim.cli.commands import build_parser

from _cli import commands

from _docs import page  # noqa: E402
from _refusal import assert_refusal  # noqa: E402
from _synthetic import SEED, synthetic_capture  # noqa: E402
from _manifest import assert_manifest_lists_every_file  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "assets" / "examples"
EXIT_BAD_INPUT = 2
# Points files keep 6 decimals in mm: 5e-7 mm; a round trip through two transforms adds rounding of the same order.
ATOL_POINTS_ROUND_TRIP_M = 2e-9
#: Options only calibrate uses: they feed the predicted uncertainty of a new transform, which verify does not estimate.
CALIBRATE_ONLY = ("--working-distance-mm", "--camera-rotation-sigma-deg", "--camera-translation-sigma-mm", "--camera-scale-sigma-ppm",
                  "--out", "--format", "--strict-order", "--max-excluded", "--outlier-mm", "--parent-frame", "--child-frame")


def _help(capsys, *argv: str) -> str:
    with pytest.raises(SystemExit) as exc_info:
        main([*argv, "--help"])
    assert exc_info.value.code == 0
    return capsys.readouterr().out


def _options(parser: argparse.ArgumentParser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings}


def _one_error_line(err: str, command: str) -> str:
    """The refusal on ``err`` (tests/_refusal.py): its cause line, then its hint lines."""
    return assert_refusal(err, prog=f"cubecal {command}")


# ----------------------------------------------------------------- 1-3: help and option names


def test_verify_help_lists_only_what_verify_uses(capsys) -> None:
    verify = _help(capsys, "verify")
    calibrate = _help(capsys, "calibrate")
    for option in CALIBRATE_ONLY:
        assert option not in verify, f"verify --help lists {option}, which only calibrate uses"
        assert option in calibrate
    for option in ("--matrix", "--points", "--cloud", "--cloud-units", "--vertex-ids", "--ok-rms-mm", "--poor-max-mm", "--report", "--force"):
        assert option in verify


def test_every_option_of_every_command_has_help() -> None:
    missing = []
    for path, parser in commands(build_parser()):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                missing += [f"{' '.join(path)} {c.dest}" for c in action._choices_actions if not c.help]
            elif not isinstance(action, argparse._HelpAction) and not action.help:
                missing.append(f"{' '.join(path)} {'/'.join(action.option_strings) or action.dest}")
    assert not missing, "options without help: " + "; ".join(missing)


def test_the_cloud_unit_option_has_one_name_everywhere(capsys) -> None:
    for command in ("calibrate", "verify", "transform"):
        text = _help(capsys, command)
        assert "--cloud-units" in text
        assert not re.search(r"--units\b", text), f"{command} --help still shows --units"


@pytest.fixture
def matrix_file(tmp_path: Path) -> Path:
    base_from_camera = calib.transform_from_rt(calib.matrix_from_rpy([0.1, -0.2, 0.3]), [0.5, -0.1, 0.4])
    calib.write_matrix(tmp_path / "m.txt", base_from_camera)
    return tmp_path / "m.txt"


def test_transform_keeps_units_as_a_deprecated_alias_of_cloud_units(tmp_path: Path, matrix_file: Path, capfd) -> None:
    cloud = tmp_path / "cloud.npy"
    np.save(cloud, np.random.default_rng(0).uniform(-100, 100, (2000, 3)) + [0, 0, 900])  # mm
    assert main(["transform", "--matrix", str(matrix_file), "--cloud-units", "mm", str(cloud), str(tmp_path / "new.npy")]) == 0
    assert "deprecated" not in capfd.readouterr().err
    assert main(["transform", "--matrix", str(matrix_file), "--units", "mm", str(cloud), str(tmp_path / "old.npy")]) == 0
    err = capfd.readouterr().err
    assert re.search(r"--units is deprecated; use --cloud-units", err)
    np.testing.assert_array_equal(np.load(tmp_path / "old.npy"), np.load(tmp_path / "new.npy"))


# ----------------------------------------------------------------- 4: the README's Commands section


def _readme_commands_section() -> str:
    """The README's Commands section, moved to the docs' "Commands at a glance"."""
    return page("reference/commands")


def test_readme_commands_name_only_options_that_exist_and_type_no_option_list() -> None:
    parsers = dict(commands(build_parser()))
    section = _readme_commands_section()
    for line in section.splitlines():
        for match in re.finditer(r"`cubecal ([a-z-]+(?: [a-z][a-z-]*)?)((?: [^`]*)?)`", line):
            words, rest = match.group(1).split(), match.group(2)
            path = ("cubecal", *words) if ("cubecal", *words) in parsers else ("cubecal", words[0])
            options = _options(parsers[path])
            for option in re.findall(r"--[a-z][a-z0-9-]*", rest):
                assert option in options, f"README: `cubecal {' '.join(path[1:])}` has no option {option}"
    # Every command's usage line is generated from the parser (tests/test_docs.py checks that none is missing), and
    # none is typed beside it, where it would drift.
    assert "```{commands-overview}" in section
    assert not re.search(r"`cubecal [a-z][a-z -]* \[-", section), "a hand-typed option list on the commands page"


# ----------------------------------------------------------------- 5: the row count leads with what is required


@pytest.fixture(scope="module")
def synthetic():
    return synthetic_capture(calib.load_target(), np.random.default_rng(SEED))


def test_too_few_rows_says_nine_to_fifteen_named_vertices_first(tmp_path: Path, synthetic, capfd) -> None:
    touched_base, cloud_camera, _ = synthetic
    points = tmp_path / "points8.txt"
    calib.write_points(points, touched_base[:8])
    np.save(tmp_path / "cloud.npy", cloud_camera)
    code = main(["calibrate", "--points", str(points), "--cloud", str(tmp_path / "cloud.npy"), "--out", str(tmp_path / "m.txt")])
    out, err = capfd.readouterr()
    assert code == EXIT_BAD_INPUT and out == ""
    line = _one_error_line(err, "calibrate")
    assert re.search(r"points8\.txt has 8 rows; a calibration takes 9 to 15 touched vertices .*named by --vertex-ids or an index column", line), line
    assert "needs 15" not in line
    assert not (tmp_path / "m.txt").exists()


def test_fourteen_unnamed_rows_say_the_range_before_the_fifteen(tmp_path: Path, synthetic, capfd) -> None:
    touched_base, cloud_camera, _ = synthetic
    points = tmp_path / "points14.txt"
    calib.write_points(points, touched_base[:14])
    np.save(tmp_path / "cloud.npy", cloud_camera)
    assert main(["calibrate", "--points", str(points), "--cloud", str(tmp_path / "cloud.npy"), "--out", str(tmp_path / "m.txt")]) == EXIT_BAD_INPUT
    line = _one_error_line(capfd.readouterr().err, "calibrate")
    assert line.index("9 to 15") < line.index("--vertex-ids") < line.index("needs 15"), line


# ----------------------------------------------------------------- 6: demo --spawn without a display


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the display check is Linux's (DISPLAY / WAYLAND_DISPLAY)")
def test_demo_spawn_without_a_display_says_how_to_view_the_recording(tmp_path: Path, no_display, capfd) -> None:
    out_dir = tmp_path / "demo"
    assert main(["demo", "--no-noise", "--spawn", "--out", str(out_dir)]) == 0
    out, err = capfd.readouterr()
    assert "rotation of base_from_camera" in out
    warnings = [line for line in err.splitlines() if "--spawn" in line]
    assert len(warnings) == 1, err
    assert "no display" in warnings[0] and f"rerun {out_dir / 'recording.rrd'}" in warnings[0]
    assert (out_dir / "recording.rrd").exists()
    # Every file the demo wrote is in its folder's manifest with its sha256 (tests/test_no_user_file_touched.py: the refusals).
    entries = assert_manifest_lists_every_file(out_dir, command="cubecal demo")
    assert set(entries) == {"points.txt", "cloud.ply", "captures.csv", "base_from_camera.txt", "mount_from_camera.txt", "report.json", "recording.rrd", "summary.png"}


# ----------------------------------------------------------------- 7: progress as the work happens


class _Bar:
    def __init__(self, log: list, total: int):
        self.log, self.total, self.n = log, total, 0

    def update(self, k: int = 1) -> None:
        self.n += k
        self.log.append(("update", self.n))

    def close(self) -> None:
        self.log.append(("close", self.n))


def test_robot_study_progress_advances_with_each_touch_before_the_replays(monkeypatch) -> None:
    import sim.cell.robot_errors as robot_errors
    import sim.studies.paper as studies

    log: list = []
    monkeypatch.setattr(studies, "_progress_bar", lambda total, desc, unit="capture": _Bar(log, total))
    replay = robot_errors.replay_taught_points

    def logged_replay(*args, **kwargs):
        log.append(("replay", None))
        return replay(*args, **kwargs)

    monkeypatch.setattr(robot_errors, "replay_taught_points", logged_replay)
    studies.robot_repeatability(repetitions=2, seed=0)
    n = calib.load_target().n_vertices
    assert log == [("update", k) for k in range(1, n + 1)] + [("replay", None), ("close", n)]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_scan_progress_is_per_frame_on_a_terminal_and_one_line_per_stage_elsewhere() -> None:
    from sim.twin.capture import ScanProgress

    said: list[str] = []
    quiet = ScanProgress(said.append, stream=io.StringIO())
    for stage in ("render", "fuse"):
        for i in range(1, 25):
            quiet(stage, i, 24)
    assert said == ["rendering 24 frames", "fusing 24 frames"]

    terminal = _Terminal()
    bars = ScanProgress(said.append, stream=terminal)
    counts = []
    for stage in ("render", "fuse"):
        for i in range(1, 25):
            bars(stage, i, 24)
            counts.append((stage, None if bars.bar is None else (bars.bar.desc, bars.bar.n, bars.bar.total)))
    assert said == ["rendering 24 frames", "fusing 24 frames"]  # nothing more: the bars show it
    assert counts == [(s, (f"{w} 24 frames", i, 24) if i < 24 else None) for s, w in (("render", "rendering"), ("fuse", "fusing")) for i in range(1, 25)]
    assert "rendering 24 frames" in terminal.getvalue() and "fusing 24 frames" in terminal.getvalue()


def test_a_kinect_scan_reports_every_frame_of_both_stages() -> None:
    from sim.sensors.camera import get_profile
    from sim.twin.capture import ScanOptions, capture
    from sim.cell.scene import Scene
    from sim.twin.views import default_cell

    robot, placement, q = default_cell("lrmate200id")
    events = []
    with Scene(robot, calib.load_target(), placement) as scene:
        capture(scene, get_profile("kinect360"), q, rng=np.random.default_rng(0), scan=ScanOptions(frames=3),
                progress=lambda stage, i, n: events.append((stage, i, n)))
    assert events == [("render", 1, 3), ("render", 2, 3), ("render", 3, 3), ("fuse", 1, 3), ("fuse", 2, 3), ("fuse", 3, 3)]


# ----------------------------------------------------------------- 8: a depth PNG 10 times off


@pytest.mark.parametrize(
    ("depth_scale", "unit", "expected"),
    [
        pytest.param(1e-3, "metres per count", r"median depth is 9\.78 m .*depth_scale should be 0\.0001 \(metres per count, 10 times smaller\)", id="10x-large"),
        pytest.param(1e-5, "metres per count", r"median depth is 0\.0978 m .*depth_scale should be 0\.0001 \(metres per count, 10 times larger\)", id="10x-small"),
        pytest.param(1000, None, r"depth_scale 1000 \(counts per metre\).*depth_scale should be 10000 \(counts per metre, 10 times larger\)", id="open3d-convention"),
    ],
)
def test_a_depth_png_whose_scale_is_off_gets_a_hint_naming_the_right_scale(tmp_path: Path, depth_scale, unit, expected, capfd) -> None:
    shutil.copy(EXAMPLES / "depth.png", tmp_path / "depth.png")
    intrinsics = json.loads((EXAMPLES / "depth.json").read_text())  # 1e-4 metres per count
    intrinsics["depth_scale"] = depth_scale
    if unit is None:
        intrinsics.pop("depth_scale_unit")
    (tmp_path / "depth.json").write_text(json.dumps(intrinsics))
    before = sorted(p.name for p in tmp_path.iterdir())
    code = main(["calibrate", "--points", str(EXAMPLES / "points.txt"), "--cloud", str(tmp_path / "depth.png"), "--out", str(tmp_path / "m.txt")])
    out, err = capfd.readouterr()
    assert code == EXIT_BAD_INPUT
    line = _one_error_line(err, "calibrate")
    assert "depth.png" in line and re.search(expected, line), line
    assert sorted(p.name for p in tmp_path.iterdir()) == before


# ----------------------------------------------------------------- 9: the headers transform writes


def test_transform_headers_name_the_frames_in_both_directions(tmp_path: Path, matrix_file: Path, capfd) -> None:
    points_camera = np.random.default_rng(1).uniform(-0.1, 0.1, (15, 3)) + [0, 0, 0.9]
    calib.write_points(tmp_path / "camera.txt", points_camera)
    assert main(["transform", "--matrix", str(matrix_file), str(tmp_path / "camera.txt"), str(tmp_path / "base.txt")]) == 0
    assert main(["transform", "--matrix", str(matrix_file), "--inverse", str(tmp_path / "base.txt"), str(tmp_path / "back.txt")]) == 0
    capfd.readouterr()
    forward = (tmp_path / "base.txt").read_text().splitlines()[0]
    inverse = (tmp_path / "back.txt").read_text().splitlines()[0]
    assert forward.startswith("# points in the robot base frame, mapped from the camera optical frame"), forward
    assert inverse.startswith("# points in the camera optical frame (x right, y down, z forward), mapped from the robot base frame"), inverse
    assert "robot camera" not in inverse and "touched" not in forward + inverse
    np.testing.assert_allclose(calib.read_points(tmp_path / "back.txt"), points_camera, atol=ATOL_POINTS_ROUND_TRIP_M)


# ----------------------------------------------------------------- 10: no negative zeros


def test_the_target_table_has_no_negative_zeros(capsys) -> None:
    assert main(["target"]) == 0
    out = capsys.readouterr().out
    assert not re.search(r"-0\.0+(?![0-9])", out), out
    assert "     2    30.00     0.00   135.00  C_x, back_y, C_top" in out


# ----------------------------------------------------------------- 11: the target figure's labels


def test_the_target_figure_labels_do_not_overlap_and_sit_nearest_their_vertex(tmp_path: Path, monkeypatch, capsys) -> None:
    import matplotlib.figure
    from mpl_toolkits.mplot3d import proj3d

    seen = {}
    savefig = matplotlib.figure.Figure.savefig

    def measuring_savefig(fig, *args, **kwargs):
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        ax = fig.axes[0]
        target = calib.load_target()
        p = target.vertices_target * 1e3
        x, y, _ = proj3d.proj_transform(p[:, 0], p[:, 1], p[:, 2], ax.get_proj())
        seen["vertices_px"] = ax.transData.transform(np.column_stack([x, y]))
        seen["labels"] = {t.get_text(): t.get_window_extent(renderer) for t in ax.texts if t.get_text().isdigit()}
        return savefig(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", measuring_savefig)
    assert main(["target", "--figure", str(tmp_path / "target.png")]) == 0
    assert (tmp_path / "target.png").stat().st_size > 10_000
    labels, vertices = seen["labels"], seen["vertices_px"]
    ids = [str(v) for v in calib.load_target().vertex_ids]
    assert sorted(labels, key=int) == ids
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            assert not labels[a].overlaps(labels[b]), f"labels {a} and {b} overlap"
        box = labels[a]
        centre = np.array([(box.x0 + box.x1) / 2, (box.y0 + box.y1) / 2])
        assert np.argmin(np.linalg.norm(vertices - centre, axis=1)) == i, f"label {a} sits nearer another vertex than its own"
        inside = [ids[j] for j, (vx, vy) in enumerate(vertices) if box.x0 <= vx <= box.x1 and box.y0 <= vy <= box.y1]
        assert not inside, f"label {a} covers vertex {inside}"


# ----------------------------------------------------------------- 12: the sweep's summary.md


def _fake_rows(spec, rng: np.random.Generator) -> list[dict]:
    """Rows as run_trial writes them, with made-up errors: the summary's format is under test, not the twin."""
    from sim.sweeps.sweep import build_trials
    from sim.sweeps.trial import trial_key

    rows = []
    for s in build_trials(spec):
        e = float(rng.uniform(0.1, 0.3))
        rows.append({**s["cell"], "trial": s["trial"], "seed": s["seed"], "vertex_ids": "all", "status": "ok", "rotation_error_deg": e / 10,
                     "translation_error_mm": e * 4, "work_volume_rms_mm": e, "work_volume_max_mm": 2 * e, "target_max_mm": e,
                     "error_at_working_point_mm": e, "residual_rms_mm": e, "residual_max_mm": e, "predicted_sigma_mm": e, "predicted_bound95_mm": 3 * e,
                     "predicted_rotation_sigma_deg": e / 10, "within_bound95": True, "verdict": "ok", "vertices_used": 15, "excluded": "", "wall_s": 1.0,
                     "_key": trial_key(s["cell"], s["trial"])})
    return rows


def _summary_md(tmp_path: Path, spec) -> str:
    from sim.sweeps.sweep import run_sweep

    out = tmp_path / f"sweep{spec.trials}"
    out.mkdir()
    with open(out / "trials.jsonl", "w") as fh:  # every trial done: run_sweep resumes, runs nothing, and summarises
        fh.writelines(json.dumps(r) + "\n" for r in _fake_rows(spec, np.random.default_rng(0)))
    run_sweep(spec, out, progress=False, csv=True)
    return (out / "summary.md").read_text()


def test_sweep_summary_lists_the_fixed_factors_and_caveats_a_band_from_two_trials(tmp_path: Path) -> None:
    from sim.sweeps.sweep import FACTORS, SweepSpec

    text = _summary_md(tmp_path, SweepSpec(levels={"touch_sigma_mm": [0.0, 0.1], "camera": ["kinect360"]}, trials=2, seed=3))
    assert "2 trials per cell, seed 3" in text
    assert "- camera: kinect360\n" in text  # given, with one level
    assert "- robot: lrmate200id (default)\n" in text
    assert "- distance_mm: as in the robot's default cell\n" in text
    fixed = re.findall(r"^- (\w+): ", text, flags=re.M)
    assert fixed == [f for f in FACTORS if f != "touch_sigma_mm"]
    rows = [line for line in text.splitlines() if line.startswith("| touch_sigma_mm=")]
    assert len(rows) == 2 and all(re.search(r"\(min-max \d\.\d{4}-\d\.\d{4}\)\\\*", r) for r in rows), rows
    assert "10-90 % band is not meaningful" in text


def test_sweep_summary_with_ten_trials_shows_the_band_without_a_caveat(tmp_path: Path) -> None:
    from sim.sweeps.sweep import SweepSpec

    text = _summary_md(tmp_path, SweepSpec(levels={"touch_sigma_mm": [0.0, 0.1]}, trials=10))
    rows = [line for line in text.splitlines() if line.startswith("| touch_sigma_mm=")]
    assert len(rows) == 2 and all(re.search(r"\| \d\.\d{4} \(\d\.\d{4}-\d\.\d{4}\) \|", r) for r in rows), rows
    assert "min-max" not in text and "not meaningful" not in text
    assert "- camera: zivid-one-plus-m (default)\n" in text
