"""``--replot``: a study's (and a sweep's) figures redrawn from the data committed beside them, on a copy of each
``assets/`` folder: the PNGs are rewritten, every data file is byte for byte what it was (sha256 before and after),
and a folder without the data is refused with exit 2 and one line, writing nothing."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "assets"

#: (the study command, the assets folder, the figures it redraws)
STUDIES = (("trust", "trust", ("reliability.png", "coverage_noise.png")),
           ("trust", "trust_seed0", ("reliability.png", "coverage_noise.png")),
           ("trust", "trust_gls", ("reliability.png", "coverage_noise.png")),
           ("trust", "trust_intersect", ("reliability.png", "coverage_noise.png")),
           ("trust", "trust_gls_seed29", ("reliability.png", "coverage_noise.png")),
           ("trust", "trust_12frames", ("reliability.png", "coverage_noise.png")),
           ("trust", "trust_grown", ("reliability.png", "coverage_noise.png")),
           ("trust", "trust_model", ("reliability.png", "coverage_noise.png")),
           ("efficiency", "efficiency", ("efficiency.png",)),
           ("plane-detection", "plane_detection", ("plane_detection.png",)),
           ("target-design", "target_design", ("target_design.png",)),
           ("peers", "peers", ("peers.png",)),
           ("drift", "drift", ("drift.png",)))


def _hashes(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


def _cubecal(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sim.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"})


def _main(argv: list[str]) -> int:
    from sim.cli import main

    return main(argv)


@pytest.mark.parametrize("study, folder, figures", STUDIES, ids=[f for _, f, _ in STUDIES])
def test_replot_rewrites_only_the_figures(tmp_path, study, folder, figures, capsys):
    out = tmp_path / folder
    shutil.copytree(ASSETS / folder, out)
    for name in figures:  # a stale figure: replot must write a real one over it
        (out / name).write_bytes(b"stale")
    before = _hashes(out)
    assert _main(["study", study, "--replot", "--out", str(out)]) == 0
    after = _hashes(out)
    assert set(after) == set(before), "replot added or removed a file"
    changed = {n for n in before if before[n] != after[n]}
    assert changed == set(figures)
    for name in figures:  # the committed figure is what its data draws today, byte for byte (matplotlib is locked)
        assert (out / name).read_bytes() == (ASSETS / folder / name).read_bytes(), f"assets/{folder}/{name} is not what its data draws"


def test_replot_of_a_sweep_rewrites_only_its_figures(tmp_path):
    from sim.sweeps.sweep import SweepSpec, check_levels

    out = tmp_path / "wall"
    out.mkdir()
    shutil.copy(ASSETS / "sweeps" / "wall_kinect_trials.parquet", out / "trials.parquet")
    # The sweep of docs/results/captures.md ("Past the wall"), whose trials these are.
    levels = {"camera": ["kinect360"], "captures": ["2", "4"], "absolute_accuracy": ["0", "1"], "table_candidates": ["1", "3"], "estimator": ["intersect"]}
    (out / "sweep.json").write_text(json.dumps({"spec": SweepSpec(levels=check_levels(levels), trials=10, seed=0).as_dict(), "format": 1}))
    before = _hashes(out)
    assert _main(["sweep", "--replot", "--out", str(out)]) == 0
    after = _hashes(out)
    assert {n: h for n, h in after.items() if n in before} == before  # the data, byte for byte
    assert set(after) - set(before) == {"sweep_captures.png", "sweep_absolute_accuracy.png", "sweep_table_candidates.png"}


@pytest.mark.parametrize("command, expect", [(("study", "trust"), "holds no trust.csv or summary.json"),
                                             (("study", "efficiency"), "holds no efficiency.csv"),
                                             (("study", "peers"), "holds no peers.csv or summary.json"),
                                             (("sweep",), "holds no trials.parquet or trials.csv")])
def test_replot_refuses_a_folder_without_the_data(tmp_path, command, expect):
    (tmp_path / "notes.txt").write_text("not a study\n")
    before = _hashes(tmp_path)
    r = _cubecal(*command, "--replot", "--out", str(tmp_path))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and expect in lines[0] and "Traceback" not in r.stderr
    assert _hashes(tmp_path) == before
