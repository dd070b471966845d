"""Messages that lead with the cause, and command lines that read what the user meant (issue 26, item 5).

- every parser refuses abbreviations, so ``--cloud`` is never read as ``--cloud-units``;
- ``--joints -9,-32,...`` works without ``=``;
- each option's help states its real default, and no option points to one its command lacks;
- required arguments show as required in the usage;
- a target not found in a cloud whose unit or depth scale is in doubt says so first, without the wall's hint.
Every refusal's first line is checked against the 200-character rule by the autouse fixture in conftest.py.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np
import pytest

import calib
from sim.cli import main
from sim.cli.commands import build_parser

from _refusal import assert_refusal  # noqa: E402
from _synthetic import SEED, synthetic_capture  # noqa: E402


def _parsers() -> list[tuple[str, argparse.ArgumentParser]]:
    found = []

    def walk(parser: argparse.ArgumentParser, path: str) -> None:
        found.append((path, parser))
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, f"{path} {name}")

    walk(build_parser(), "cubecal")
    return found


PARSERS = _parsers()


def test_every_parser_refuses_abbreviations() -> None:
    abbreviating = [path for path, parser in PARSERS if parser.allow_abbrev]
    assert len(PARSERS) > 20 and not abbreviating, abbreviating


@pytest.mark.parametrize("argv", [
    ["transform", "--matrix", "m.txt", "in.ply", "out.ply", "--cloud", "mm"],  # transform has --cloud-units only
    ["calibrate", "--point", "p.txt", "--cloud", "c.ply", "--out", "m.txt"],  # --points abbreviated
    ["verify", "--matrix", "m.txt", "--points", "p.txt", "--cloud", "c.ply", "--cloud-unit", "m"],
])
def test_an_abbreviated_or_unknown_option_is_refused_not_guessed(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(argv)
    assert exit_.value.code == 2


@pytest.mark.parametrize("value", ["-9,-32,0,0,10,0", "-9.5, -32, 0, 0, 10, 0", "-1e-3,2,3,4,5,6", "-.5;1;2;3;4;5"])
def test_negative_joints_need_no_equals_sign(value: str) -> None:
    args = build_parser().parse_args(["camera-pose", "--mount", "m.txt", "--robot", "lrmate200id", "--joints", value])
    assert args.joints == value


def test_a_negative_roi_needs_no_equals_sign() -> None:
    args = build_parser().parse_args(["calibrate", "--points", "p.txt", "--cloud", "c.ply", "--out", "m.txt", "--roi", "-0.2,0.2,-0.2,0.2,0.5,1.5"])
    assert args.roi == "-0.2,0.2,-0.2,0.2,0.5,1.5"


def test_an_option_after_a_negative_value_is_still_an_option() -> None:
    args = build_parser().parse_args(["camera-pose", "--mount", "m.txt", "--robot", "lrmate200id", "--joints", "-9,-32,0,0,10,0", "--joint-units", "rad"])
    assert args.joints == "-9,-32,0,0,10,0" and args.joint_units == "rad"


def _default_texts(value) -> list[str]:
    if isinstance(value, (float, np.floating)):
        return [f"{value:g}", f"{value:.2g}", f"{value:.3g}", repr(float(value))]
    if isinstance(value, (list, tuple)):
        return [",".join(map(str, value))]
    return [str(value)]


def test_every_default_is_stated_in_its_help() -> None:
    """An option with a default says 'default' and the value (to the digits it shows); 'both' stands for the camera list."""
    wrong = []
    for path, parser in PARSERS:
        for action in parser._actions:
            if not action.option_strings or action.help in (None, argparse.SUPPRESS) or action.nargs == 0:
                continue
            if action.default is None or action.default is argparse.SUPPRESS:
                continue
            texts = _default_texts(action.default) + (["both"] if action.dest == "cameras" else [])
            if "default" not in action.help or not any(t in action.help for t in texts):
                wrong.append(f"{path} {action.option_strings[0]}: default {action.default!r}, help {action.help!r}")
    assert not wrong, "\n".join(wrong)


def test_the_estimator_default_is_the_calibrators() -> None:
    options = [(path, a) for path, parser in PARSERS for a in parser._actions if "--estimator" in a.option_strings]
    assert len(options) >= 5
    for path, action in options:
        if action.default is not None:
            assert action.default == calib.DEFAULT_ESTIMATOR == "model", path
            assert re.search(r"model \(default|\(default model", action.help), (path, action.help)


def test_no_option_needs_another_its_command_lacks() -> None:
    wrong = []
    for path, parser in PARSERS:
        options = {o for a in parser._actions for o in a.option_strings}
        for action in parser._actions:
            for named in re.findall(r"(?:with|needs|needs also|and) (--[a-z][a-z0-9-]*)", action.help or ""):
                if named not in options:
                    wrong.append(f"{path} {action.option_strings}: its help names {named}, which {path} lacks")
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("command, shown", [
    ("calibrate", ["--points POINTS", "(--captures CAPTURES | --cloud CLOUD)", "--out OUT"]),
    ("verify", ["(--matrix MATRIX | --mount MOUNT)", "--points POINTS", "--cloud CLOUD"]),
    ("camera-pose", ["--mount MOUNT", "--robot ROBOT", "--joints JOINTS"]),
])
def test_required_arguments_show_as_required(command: str, shown: list[str]) -> None:
    parser = dict(PARSERS)[f"cubecal {command}"]
    usage = " ".join(parser.format_usage().split())
    for text in shown:
        # required: written without the brackets of an optional argument
        assert text in usage and f"[{text}]" not in usage, (text, usage)


# ----------------------------------------------------------------- the likely cause first


@pytest.fixture(scope="module")
def synthetic_files(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("messages")
    touched_base, cloud_camera, _ = synthetic_capture(calib.load_target(), np.random.default_rng(SEED))
    calib.write_points(folder / "points.txt", touched_base)
    np.save(folder / "cloud_mm.npy", cloud_camera * 1e3)
    return folder


def test_a_wrong_cloud_unit_is_named_first_and_no_wall_is_suggested(synthetic_files: Path, capfd) -> None:
    folder = synthetic_files
    code = main(["calibrate", "--points", str(folder / "points.txt"), "--cloud", str(folder / "cloud_mm.npy"), "--out", str(folder / "m.txt"), "--cloud-units", "m"])
    text = assert_refusal(capfd.readouterr().err)
    cause = text.splitlines()[0]
    assert code == 2 and not (folder / "m.txt").exists()
    assert cause.index("--cloud-units m was given, but the cloud looks like mm") < cause.index("target's size"), cause
    assert "--table-candidates" not in text and "--cloud-units mm" in text


def test_a_wrong_depth_scale_is_named_first_and_no_wall_is_suggested(tmp_path: Path, capfd) -> None:
    examples = Path(__file__).resolve().parents[1] / "assets" / "examples"
    intrinsics = json.loads((examples / "depth.json").read_text())
    intrinsics["depth_scale"] *= 10  # metres per count: every depth read 10 times too far
    (tmp_path / "depth.json").write_text(json.dumps(intrinsics))
    code = main(["calibrate", "--points", str(examples / "points.txt"), "--cloud", str(examples / "depth.png"), "--intrinsics", str(tmp_path / "depth.json"),
                 "--out", str(tmp_path / "m.txt")])
    text = assert_refusal(capfd.readouterr().err)
    assert code == 2 and not (tmp_path / "m.txt").exists()
    assert "depth_scale looks wrong" in text.splitlines()[0] and "depth_scale should be 0.0001" in text, text
    assert "--table-candidates" not in text


def test_the_wall_hint_stays_where_no_unit_is_in_doubt() -> None:
    """With the unit beyond doubt, a refusal on the table's side keeps its hint, on a line of its own."""
    err = calib.PlaneDetectionError("nothing of the target's size stands on the table in the cloud", found=0, needed=3, hint="try --table-candidates 3")
    assert str(err).splitlines() == ["nothing of the target's size stands on the table in the cloud (found 0 faces, needed 3)", "try --table-candidates 3"]
    assert err.cause.startswith("nothing") and err.hint == "try --table-candidates 3"


def test_the_default_piece_is_called_the_three_cube_target() -> None:
    """The demo's figure and recording title the piece by its name."""
    assert calib.load_target().name.startswith("three-cube target")
