"""The calibrator-only install: calibrate, verify, transform and target run without the twin's dependencies,
and a twin command says in one line which extra to install.

The twin's modules are blocked in a child interpreter (``sys.modules[name] = None`` makes every import of
them fail, as on a machine where they are not installed). ``.ci/wheel`` checks the same on real installs of
the wheel, with and without the extra, outside the checkout.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim.cli.commands import CALIBRATOR_COMMANDS, TWIN_MODULES

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "assets" / "examples"
#: The example's camera origin must lie within this many times the calibrator's own predicted RMS error of it (3-D) from
#: its truth. That prediction here comes from the residuals alone, blind to the camera's per-capture errors, so it is
#: short: the error was 0.72 mm against a predicted 0.40 mm. 4x leaves room for that and still fails a wrong calibration.
ORIGIN_SIGMAS = 4.0

_RUNNER = """
import sys
for name in {modules!r}:
    sys.modules[name] = None
from sim.cli import main
code = main({argv!r})
leaked = sorted(m for m in {modules!r} if sys.modules.get(m) is not None)
assert not leaked, leaked
sys.exit(code)
"""


def _run_without_the_twin(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    code = _RUNNER.format(modules=sorted(TWIN_MODULES), argv=argv)
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=600)


def test_the_calibrator_commands_run_without_the_twin(tmp_path: Path) -> None:
    assert set(CALIBRATOR_COMMANDS) == {"calibrate", "verify", "transform", "camera-pose", "target"}
    points, cloud = str(EXAMPLES / "points.txt"), str(EXAMPLES / "cloud_mm.ply")
    cal = _run_without_the_twin(["calibrate", "--points", points, "--cloud", cloud, "--out", "m.txt", "--report", "r.json", "--format", "json,yaml,urdf"], tmp_path)
    assert cal.returncode == 0, cal.stderr
    truth = np.array(json.loads((EXAMPLES / "truth.json").read_text())["base_from_camera"])
    sigma_mm = json.loads((tmp_path / "r.json").read_text())["uncertainty"]["translation_sigma_mm"]
    assert np.linalg.norm(np.loadtxt(tmp_path / "m.txt")[:3, 3] - truth[:3, 3]) < ORIGIN_SIGMAS * sigma_mm
    ver = _run_without_the_twin(["verify", "--matrix", "m.txt", "--points", points, "--cloud", str(EXAMPLES / "depth.png")], tmp_path)
    assert ver.returncode == 0, ver.stderr
    tra = _run_without_the_twin(["transform", "--matrix", "m.txt", points, "points_camera.txt", "--inverse"], tmp_path)
    assert tra.returncode == 0, tra.stderr
    # The forearm calibration: the LR Mate's URDF and kinematics need nothing of the twin.
    joints = str(EXAMPLES / "joints.txt")
    mnt = _run_without_the_twin(["calibrate", "--points", points, "--cloud", cloud, "--robot", "lrmate200id", "--joints", joints, "--out", "m2.txt",
                                 "--mount-out", "mount.txt", "--format", "urdf"], tmp_path)
    assert mnt.returncode == 0, mnt.stderr
    true_mount = np.array(json.loads((EXAMPLES / "truth.json").read_text())["mount_from_camera"])
    assert np.linalg.norm(np.loadtxt(tmp_path / "mount.txt")[:3, 3] - true_mount[:3, 3]) < ORIGIN_SIGMAS * sigma_mm
    pose = _run_without_the_twin(["camera-pose", "--mount", "mount.txt", "--robot", "lrmate200id", "--joints", joints, "--out", "pose.txt"], tmp_path)
    assert pose.returncode == 0, pose.stderr
    np.testing.assert_allclose(np.loadtxt(tmp_path / "pose.txt"), np.loadtxt(tmp_path / "m2.txt"), atol=1e-6)  # at the capture joints: the calibration itself
    zoo = _run_without_the_twin(["camera-pose", "--mount", "mount.txt", "--robot", "ur5", "--joints", joints], tmp_path)
    assert zoo.returncode == 2 and "cubecal[twin]" in zoo.stderr and len(zoo.stderr.strip().splitlines()) == 1
    tgt = _run_without_the_twin(["target"], tmp_path)
    assert tgt.returncode == 0, tgt.stderr
    assert "15" in tgt.stdout


@pytest.mark.parametrize("argv", [["demo", "--out", "demo"], ["capture", "--camera", "zivid-one-plus-m", "--out", "c.ply"], ["robots"],
                                  ["study", "robot-repeatability", "--out", "study"], ["sweep", "--trials", "1", "--out", "sweep"], ["bench"],
                                  ["make-examples", "--out", "ex"]])
def test_a_twin_command_without_the_twin_names_the_extra(tmp_path: Path, argv: list[str]) -> None:
    run = _run_without_the_twin(argv, tmp_path)
    assert run.returncode == 2, (run.returncode, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'cubecal[twin]'" in lines[0] and "pybullet" in lines[0], run.stderr
    assert "Traceback" not in run.stderr
    assert list(tmp_path.iterdir()) == [], "a refused command wrote something"
