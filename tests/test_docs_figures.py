"""Every figure the README and the docs site show can be drawn again from committed data (issue 27, "Regenerate the
committed figures"): a sweep's figure has its trials committed beside it (``cubecal sweep --replot`` redraws it from them),
a study's figure is one that ``cubecal study STUDY --replot`` redraws from its folder (``tests/test_replot.py`` runs each),
and the rest are made by a command from committed inputs. A figure of a run whose trials were not kept cannot be shown."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from test_replot import STUDIES

ROOT = Path(__file__).resolve().parents[1]
#: A Markdown image: ![alt](path.png); the alt text may hold parentheses, the path may not.
IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+\.png)\)")
#: Figures a command draws from committed inputs, and the test that runs it.
MADE_BY_A_COMMAND = {
    "assets/demo/summary.png": "cubecal demo (tests/test_teaching.py checks its three panels)",
    "assets/target.png": "cubecal target --figure (tests/test_cli_polish.py)",
}


def shown_figures() -> dict[str, list[str]]:
    """Repository path of every PNG the README and the docs' pages show -> the pages that show it."""
    shown: dict[str, list[str]] = {}
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        if "_build" in page.parts:
            continue
        for target in IMAGE.findall(page.read_text()):
            path = (page.parent / target).resolve().relative_to(ROOT).as_posix()
            shown.setdefault(path, []).append(page.relative_to(ROOT).as_posix())
    return shown


def redrawable_from(path: str) -> str | None:
    """How the figure at ``path`` is drawn again from committed data, or None."""
    if path in MADE_BY_A_COMMAND:
        return MADE_BY_A_COMMAND[path]
    figure = ROOT / path
    if figure.parent == ROOT / "assets" / "sweeps":
        trials = [p for p in figure.parent.glob("*_trials.parquet") if figure.stem.startswith(p.name[: -len("_trials.parquet")])]
        return f"cubecal sweep --replot from {trials[0].name}" if trials else None
    for study, folder, figures in STUDIES:
        if figure.parent == ROOT / "assets" / folder and figure.name in figures:
            return f"cubecal study {study} --replot"
    return None


def test_the_docs_show_figures():
    shown = shown_figures()
    assert "assets/demo/summary.png" in shown and len(shown) >= 10, shown
    for path in shown:
        assert (ROOT / path).is_file(), f"{path}, shown by {shown[path]}, is not in the repository"


def test_every_figure_shown_can_be_drawn_again_from_committed_data():
    missing = {path: pages for path, pages in shown_figures().items() if redrawable_from(path) is None}
    assert not missing, f"figures shown whose data is not committed (no trials, no --replot): {missing}"


def test_a_figure_without_its_trials_is_caught(tmp_path):
    """The rule itself: a sweep figure whose trials are not committed is not redrawable; one with them is."""
    assert redrawable_from("assets/sweeps/captures_defaults.png").endswith("captures_defaults_trials.parquet")
    assert redrawable_from("assets/sweeps/no_such_sweep.png") is None
    assert redrawable_from("assets/trust/reliability.png") == "cubecal study trust --replot"
    assert redrawable_from("assets/trust/summary.png") is None


#: Every committed sweep figure: (its trials' stem in assets/sweeps, the factor it is drawn against, the command on the docs
#: page that made it, without its --out). The command is parsed as ``cubecal sweep`` parses it into the sweep's spec.
SWEEP_FIGURES = {
    "camera_touch_camera.png": ("camera_touch", "camera", "sweep --camera zivid-one-plus-m,kinect360 --touch-sigma-mm 0,0.1,0.3 --estimator intersect --trials 20 --workers 2 --seed 1"),
    "camera_touch_sigma.png": ("camera_touch", "touch_sigma_mm", "sweep --camera zivid-one-plus-m,kinect360 --touch-sigma-mm 0,0.1,0.3 --estimator intersect --trials 20 --workers 2 --seed 1"),
    "captures_defaults.png": ("captures_defaults", "captures", "sweep --camera zivid-one-plus-m,kinect360 --captures 1,2,4,8 --trials 20 --seed 1 --workers 2"),
    "captures_kinect_zivid.png": ("captures_kinect_zivid", "captures", "sweep --camera zivid-one-plus-m,kinect360 --captures 1,2,4,8 --stacked-fit auto,kabsch,gls --trials 6 --seed 1 --workers 2"),
    "kinect_frames.png": ("kinect_frames", "frames", "sweep --camera kinect360 --frames 6,12,24,48 --trials 10 --workers 2 --seed 0"),
    "kinect_frames_noise.png": ("kinect_frames_noise", "frames", "sweep --camera kinect360 --noise-scale 2,2.75 --frames 12,24 --noisy-frames 0 --trials 20 --seed 5 --workers 2"),
    "kinect_noise_scale.png": ("kinect_noise", "noise_scale", "sweep --camera kinect360 --noise-scale 0.5,1,2,3 --estimator intersect --trials 5 --workers 2 --seed 0"),
    "detect_voxel.png": ("detect_voxel", "detect_voxel_mm", "sweep --detect-voxel-mm 0.5,1,2,4 --estimator intersect --trials 10 --seed 2"),
    "wall_kinect.png": ("wall_kinect", "table_candidates", "sweep --camera kinect360 --captures 2,4 --absolute-accuracy 0,1 --table-candidates 1,3 --estimator intersect --trials 10 --workers 2"),
    "wall_kinect_gls.png": ("wall_kinect_gls", "table_candidates", "sweep --camera kinect360 --captures 2,4 --absolute-accuracy 0,1 --table-candidates 1,3 --stacked-fit gls --estimator intersect --trials 10 --workers 2"),
}


def _docs_text() -> str:
    return "\n".join(p.read_text() for p in sorted((ROOT / "docs").rglob("*.md")) if "_build" not in p.parts)


def test_every_committed_sweep_figure_is_listed_with_the_command_the_docs_give():
    committed = {p.name for p in (ROOT / "assets" / "sweeps").glob("*.png")}
    assert committed == set(SWEEP_FIGURES), "a sweep figure is committed without its entry here, or listed but not committed"
    docs = _docs_text()
    for name, (stem, _, command) in SWEEP_FIGURES.items():
        assert (ROOT / "assets" / "sweeps" / f"{stem}_trials.parquet").is_file(), name
        assert f"cubecal {command}" in docs, f"{name}: no docs page gives `cubecal {command}`"


@pytest.mark.parametrize("name", sorted(SWEEP_FIGURES))
def test_a_committed_sweep_figure_is_what_its_trials_draw(tmp_path, name, request):
    """``cubecal sweep --replot`` on the committed trials and the documented command's spec draws the committed PNG, byte
    for byte (matplotlib and its fonts are locked). ``--update-golden`` writes the redrawn figure over it instead, after a
    change to the figures' style."""
    import shlex
    import shutil

    from sim.cli.commands import build_parser
    from sim.cli.sweep import sweep_spec_from_args
    from sim.sweeps.sweep import replot_sweep

    stem, factor, command = SWEEP_FIGURES[name]
    spec, _ = sweep_spec_from_args(build_parser().parse_args(shlex.split(command)))
    assert factor in spec.varied(), (name, spec.varied())
    shutil.copy(ROOT / "assets" / "sweeps" / f"{stem}_trials.parquet", tmp_path / "trials.parquet")
    (tmp_path / "sweep.json").write_text(json.dumps({"spec": spec.as_dict(), "format": 1}))
    assert f"sweep_{factor}.png" in replot_sweep(tmp_path)
    drawn = (tmp_path / f"sweep_{factor}.png").read_bytes()
    committed = ROOT / "assets" / "sweeps" / name
    if request.config.getoption("--update-golden"):
        committed.write_bytes(drawn)
    assert drawn == committed.read_bytes(), f"{name} is not what {stem}_trials.parquet draws with today's plotting code (--update-golden redraws it)"
