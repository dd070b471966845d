"""Generated target designs in the twin: five of them pass the cell checks, and the noise-free twin recovers the truth on
each; ``--target`` reaches the demo, the capture and the sweep."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import calib
from calib.target import design_target
from sim.cli import main

#: Five designs of different families (and the podium with a fourth cube); edges in mm.
DESIGNS = {"podium-4": ("podium", (60, 45, 30, 20)), "staircase-3": ("staircase", (60, 45, 30)), "l-3": ("l", (60, 45, 30)),
           "l-4": ("l", (60, 45, 30, 20)), "offset-stack-3": ("offset-stack", (60, 45, 30))}


@pytest.fixture(scope="module")
def design_files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("designs")
    out = {}
    for name, (family, edges) in DESIGNS.items():
        out[name] = folder / f"{name}.json"
        out[name].write_text(json.dumps(design_target(family, edges)))
    return out


@pytest.mark.parametrize("name", list(DESIGNS))
def test_a_generated_design_passes_the_cell_checks_and_the_noise_free_twin_recovers_the_truth(design_files, name: str) -> None:
    from sim.twin.design import check_design_in_cell
    from sim.twin.run import TwinConfig, run_twin

    path = design_files[name]
    check = check_design_in_cell(path, camera="zivid-one-plus-m")
    assert check.ok, check.as_dict()
    target = calib.load_target(path)
    assert check.vertices_located == target.n_vertices >= 6
    result = run_twin(TwinConfig(camera="zivid-one-plus-m", noise=False, target_path=str(path), unseen_poses=0))
    e = result.errors
    assert len(result.calibration.vertex_ids) == target.n_vertices
    assert e["rotation_error_deg"] < 1e-3 and e["translation_error_mm"] < 1e-2, e


def test_a_centred_tower_is_refused_as_symmetric(tmp_path: Path, capfd) -> None:
    """The centred tower looks the same turned by 90 degrees about z: the noise-free twin calibrated it 90 degrees off
    with residuals of 0.03 um (a run made while writing this check), so the design is refused before any trial."""
    from calib.target import symmetries

    doc = design_target("tower", (60, 45, 30))
    turns = symmetries(doc)
    assert any(np.array_equal(r, [[0, -1, 0], [1, 0, 0], [0, 0, 1]]) for r in turns)
    assert not symmetries(design_target("podium", (60, 45, 30)))  # a mirror symmetry (x <-> y) is harmless
    out = tmp_path / "tower.json"
    assert main(["target", "--design", "tower", "--out", str(out), "--camera", "zivid-one-plus-m"]) == 0
    assert "the piece looks the same turned" in capfd.readouterr().out
    assert json.loads(out.read_text())["validation"]["symmetries"]


def test_the_pyramid_of_five_cubes_is_reported_untouchable(tmp_path: Path) -> None:
    """A design the cell cannot use is a result naming why, not an error: the LR Mate's torch cannot reach under the
    pyramid's top cube from its transit pose (found when the designs were first checked)."""
    from sim.twin.design import check_design_in_cell

    path = tmp_path / "pyramid.json"
    path.write_text(json.dumps(design_target("pyramid", (60, 45, 30, 30, 20))))
    check = check_design_in_cell(path, camera="zivid-one-plus-m")
    assert not check.ok and not check.touchable and check.touch_problem.startswith("vertex ")


def test_target_design_cli_writes_a_checked_design(tmp_path: Path, capfd) -> None:
    out = tmp_path / "staircase.json"
    assert main(["target", "--design", "staircase", "--edges", "60,45,30", "--out", str(out), "--camera", "zivid-one-plus-m"]) == 0
    text = capfd.readouterr().out
    assert "zivid-one-plus-m on lrmate200id: ok" in text and "every check passed" in text
    doc = json.loads(out.read_text())
    assert calib.load_target(out).n_vertices == len(doc["vertices"]) == 11
    assert doc["validation"]["cells"][0]["ok"]
    # It refuses to replace the file, and a bad edge list is one line.
    assert main(["target", "--design", "staircase", "--out", str(out)]) == 2
    assert main(["target", "--design", "staircase", "--edges", "60,x", "--out", str(tmp_path / "b.json")]) == 2
    assert main(["target", "--design", "spiral", "--out", str(tmp_path / "c.json")]) == 2
    err = capfd.readouterr().err
    assert "already exists" in err or "exists" in err
    assert "--edges '60,x'" in err and "--design 'spiral'" in err
    assert not (tmp_path / "b.json").exists() and not (tmp_path / "c.json").exists()


def test_the_target_factor_of_a_sweep(tmp_path: Path, design_files) -> None:
    """Two targets as sweep levels: each trial calibrates its own target, every vertex of it."""
    from sim.sweeps.sweep import SweepSpec, check_levels, run_sweep

    levels = check_levels({"target": [str(design_files["staircase-3"]), str(design_files["podium-4"])], "touch_sigma_mm": [0.0], "noise_scale": [0.0]})
    rows = run_sweep(SweepSpec(levels=levels, trials=1, seed=3), tmp_path / "sweep", workers=1, csv=True)
    by_target = {r["target"]: r for r in rows}
    assert set(by_target) == {str(design_files["staircase-3"]), str(design_files["podium-4"])}
    assert by_target[str(design_files["staircase-3"])]["vertices_used"] == 11 and by_target[str(design_files["podium-4"])]["vertices_used"] == 21
    assert all(r["status"] == "ok" and r["work_volume_rms_mm"] < 0.05 for r in rows)
