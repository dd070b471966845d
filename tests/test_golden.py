"""Golden numbers: the README's headline figures, pinned under the lock on this kind of machine.

The figures come from the project's own commands (``cubecal demo``, ``cubecal calibrate`` and
``cubecal verify`` on the example set), run here exactly as the README runs them. They are compared
with ``tests/golden.json``. The docs' results tables of these figures are rendered from ``tests/golden.json`` at build
time (``docs/_ext/results_table.py``); here each is rendered as the site build renders it, and its cells are compared
with the golden values, rounded as the table shows them. A change that moves the numbers on purpose runs
``pytest tests/test_golden.py --update-golden`` (and ``-m slow`` for the slow ones) and updates the
README in the same commit; anything else that moves them fails here the day it happens.

Same seed, same locked versions (``requirements.lock``) and the same CPU kernels give the same bits.
The kernels matter: OpenBLAS, numpy, Open3D's ray caster and numba pick SIMD code for the processor they
run on, and their last bits differ between kernels (``OPENBLAS_CORETYPE=Sandybridge`` instead of this
machine's Haswell kernels moves the example's vertices by 1e-16 m). One flipped depth count can then change
which RANSAC hypotheses win, and a figure moves by 0.1-10 %. So the golden file records, per case, the
kernels it was made with: on the same kernels a figure must repeat to 1e-6, on others to the four
significant figures the README shows (``OTHER_KERNELS_REL_TOL``), and the test says which.
"""

from __future__ import annotations

import csv
import json
import math
import platform
import re
from pathlib import Path

import numpy as np
import pytest

from sim.cli import main

from _docs import page, rendered
from _twin_cache import KINECT_CAPTURES_GROUP, NOISE_FREE_KINECT_DEMO, STUDY_ALL_GROUP, ZIVID_CAPTURES_GROUP, demo_run, study_run

ROOT = Path(__file__).resolve().parents[1]
GOLDEN_PATH = Path(__file__).with_name("golden.json")
EXAMPLES = ROOT / "assets" / "examples"
#: Relative tolerance of a deterministic figure. The path is deterministic, so the bits repeat; 1e-6 leaves room
#: only for printing and parsing, while any change of a random draw, a RANSAC hypothesis or a kernel moves these
#: figures by 1e-4 or more (a seed's neighbour, or other kernels, move them by 0.1 % to 10 %).
REL_TOL = 1e-6
#: On a processor whose kernels differ from those a case was made with (``kernels_by_case``), a figure is held to the
#: four significant figures the README shows, not to its bits: a flipped RANSAC hypothesis (0.1-10 %) still fails.
#: (On an AMD EPYC with numpy's X86_V4 the demo with the paper's estimator repeated the X86_V3 machine's figures bit for bit.)
OTHER_KERNELS_REL_TOL = 2e-4
#: Noise-free figures are round-off (1e-5 deg, 1e-4 mm); their bits follow the order of floating-point operations,
#: not the method, so they are pinned to an absolute tolerance: half the last digit the README shows.
NOISE_FREE_ABS_TOL = {"rotation_error_deg": 5e-6, "translation_error_mm": 5e-5}

DEMO_KEYS = ("rotation_error_deg", "translation_error_mm", "target_mapping_error_max_mm", "work_volume_mapping_error_rms_mm",
             "vertex_rms_mm", "vertex_max_mm", "vertex_detection_error_rms_mm", "cloud_points", "unseen_pose_mapping_error_rms_mm")
#: The forearm figures of a several-capture demo (report.json keys; the mount's error under mount_from_camera_error).
CAPTURES_KEYS = ("rotation_error_deg", "translation_error_mm", "work_volume_mapping_error_rms_mm", "unseen_pose_mapping_error_rms_mm")
CAPTURES_DEMO = 4
PREDICTED_KEYS = ("predicted_error_at_working_distance_mm", "predicted_error_bound95_at_working_distance_mm",
                  "predicted_error_from_residuals_alone_mm")


def machine_kernels() -> dict:
    """What picks the bits besides the versions: the BLAS kernels and numpy's SIMD level on this processor."""
    from threadpoolctl import threadpool_info

    from numpy._core._multiarray_umath import __cpu_features__

    blas = sorted({f"{i.get('internal_api')} {i.get('architecture')}" for i in threadpool_info() if i.get("user_api") == "blas"})
    levels = sorted(k for k, on in __cpu_features__.items() if on and k.startswith("X86_V"))
    return {"blas": blas, "numpy_simd": levels[-1] if levels else "none", "python": platform.python_version()}


class Golden:
    """The golden file, read once; with ``--update-golden`` the computed values replace the stored ones."""

    def __init__(self, update: bool) -> None:
        self.update = update
        self.data = json.loads(GOLDEN_PATH.read_text()) if GOLDEN_PATH.exists() else {}

    def kernels_of(self, case: str) -> dict | None:
        """The kernels ``case`` was made with: its own entry, else the file's (cases made before they were recorded per case)."""
        return self.data.get("kernels_by_case", {}).get(case, self.data.get("machine_kernels"))

    def compare(self, case: str, values: dict, *, abs_tol: dict | None = None) -> None:
        here = machine_kernels()
        if self.update:
            import fcntl

            # Read again and write under a lock: xdist workers each update their own cases, none may drop another's.
            with open(GOLDEN_PATH.with_suffix(".json.lock"), "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)
                self.data = json.loads(GOLDEN_PATH.read_text()) if GOLDEN_PATH.exists() else {}
                self.data[case] = values
                self.data.setdefault("kernels_by_case", {})[case] = here
                tmp = GOLDEN_PATH.with_suffix(".json.tmp")
                tmp.write_text(json.dumps(self.data, indent=2, sort_keys=True) + "\n")
                tmp.replace(GOLDEN_PATH)
            return
        assert case in self.data, f"no golden values for {case!r}: run pytest tests/test_golden.py --update-golden"
        expected = self.data[case]
        assert set(values) == set(expected), (case, sorted(values), sorted(expected))
        made = self.kernels_of(case)
        rel_tol = REL_TOL if made == here else OTHER_KERNELS_REL_TOL
        if made != here:
            print(f"\n[golden] {case}: made with kernels {made}, this machine has {here}; compared to {OTHER_KERNELS_REL_TOL:g} relative "
                  "(the README's four significant figures) instead of bit for bit")
        for key, value in values.items():
            tol = (abs_tol or {}).get(key)
            if tol is not None:
                assert abs(value - expected[key]) <= tol, f"{case}.{key}: {value!r} against the golden {expected[key]!r} (abs {tol})"
            else:
                assert math.isclose(value, expected[key], rel_tol=rel_tol, abs_tol=0.0), (
                    f"{case}.{key}: {value!r} against the golden {expected[key]!r} (relative {rel_tol:g}; kernels made {made}, here {here})")


@pytest.fixture(scope="module")
def golden(request) -> Golden:
    return Golden(request.config.getoption("--update-golden"))


def _demo(tmp_path: Path, *args: str, record: bool = False) -> dict:
    """``cubecal demo ARGS``'s report.json: one run per session for the same arguments, shared with the other tests
    that read the same demo (``tests/_twin_cache.py``); its recording only with ``record`` (no figure depends on it)."""
    run = demo_run(*args, record=record)
    assert run.code == 0, run.err
    return run.report


def _demo_figures(report: dict) -> dict:
    figures = {k: report[k] for k in DEMO_KEYS}
    figures["mount_rotation_deg"] = report["mount_from_camera_error"]["rotation_deg"]
    figures.update({k: report["calibration"]["uncertainty"][k] for k in PREDICTED_KEYS})
    return figures


@pytest.mark.parametrize("camera", ["zivid-one-plus-m", "kinect360"])
def test_demo_prints_the_golden_numbers(tmp_path: Path, golden: Golden, camera: str) -> None:
    golden.compare(f"demo {camera}", _demo_figures(_demo(tmp_path, "--camera", camera)))


@pytest.mark.parametrize("camera", ["zivid-one-plus-m", "kinect360"])
def test_the_papers_estimator_demo_is_golden(tmp_path: Path, golden: Golden, camera: str) -> None:
    """``cubecal demo --estimator intersect``: the run the paper's studies make (``cubecal study calibration-error``)."""
    golden.compare(f"demo --estimator intersect {camera}", _demo_figures(_demo(tmp_path, "--camera", camera, "--estimator", "intersect")))


@pytest.mark.parametrize("camera", ["zivid-one-plus-m", "kinect360"])
def test_noise_free_demo_recovers_the_truth_as_golden(tmp_path: Path, golden: Golden, camera: str) -> None:
    # The Kinect's is the teaching demo's run (the recording's point count moves no figure).
    report = _demo(tmp_path, *NOISE_FREE_KINECT_DEMO, record=True) if camera == "kinect360" else _demo(tmp_path, "--camera", camera, "--no-noise")
    golden.compare(f"demo --no-noise {camera}", {k: report[k] for k in NOISE_FREE_ABS_TOL}, abs_tol=NOISE_FREE_ABS_TOL)


def _readme_calibrate_args() -> list[str]:
    """The README's calibrate command on the example set, as its arguments (the code block under 'Calibrating a real cell')."""
    text = (ROOT / "README.md").read_text()
    m = re.search(r"\.venv/bin/cubecal calibrate (.*?)\n\.venv/bin/cubecal verify", text, re.S)
    assert m, "the README's calibrate example was not found"
    return m.group(1).replace("\\\n", " ").split()


def test_example_calibration_is_golden(tmp_path: Path, golden: Golden, monkeypatch) -> None:
    monkeypatch.chdir(ROOT)
    args = _readme_calibrate_args()
    for flag, name in (("--out", "base_from_camera.txt"), ("--report", "report.json")):
        args[args.index(flag) + 1] = str(tmp_path / name)
    assert main(["calibrate", *args]) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    figures = {"vertex_rms_mm": report["vertex_rms_mm"], "vertex_max_mm": report["vertex_max_mm"]}
    figures.update({k: report["uncertainty"][k] for k in PREDICTED_KEYS})
    assert main(["verify", "--matrix", str(tmp_path / "base_from_camera.txt"), "--points", "assets/examples/points.txt",
                 "--cloud", "assets/examples/depth.png", "--report", str(tmp_path / "verify.json")]) == 0
    verify = json.loads((tmp_path / "verify.json").read_text())
    figures.update({"verify_distance_rms_mm": verify["distance_rms_mm"], "verify_distance_max_mm": verify["distance_max_mm"]})
    golden.compare("example calibration", figures)


# ----------------------------------------------------------------------------- the README agrees with the golden file

#: The README's demo table: row label -> report key.
README_DEMO_ROWS = {
    "rotation error of `base_from_camera`": "rotation_error_deg",
    "camera origin position error": "translation_error_mm",
    "mapping error at the target's vertices, max": "target_mapping_error_max_mm",
    "mapping error over the work volume, RMS": "work_volume_mapping_error_rms_mm",
    "vertex residual RMS (touched vs camera, after fit)": "vertex_rms_mm",
    "vertex detection error RMS (camera vs truth)": "vertex_detection_error_rms_mm",
}


def _shown(cell: str) -> tuple[float, int]:
    """A README table cell such as ``0.29°`` or ``1.06 mm``: its value and how many decimals it shows."""
    m = re.match(r"\s*([0-9]+)(?:\.([0-9]+))?", cell)
    assert m, cell
    return float(m.group(0)), len(m.group(2) or "")


def _agrees(shown: str, value: float) -> bool:
    number, decimals = _shown(shown)
    return abs(number - value) <= 0.5 * 10.0**-decimals + 1e-12


def test_readme_demo_table_is_the_golden_numbers(golden: Golden) -> None:
    if golden.update:
        pytest.skip("updating the golden file")
    text = rendered("tutorial")  # the README's demo table, moved to the docs' tutorial (rendered from golden.json)
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0] in README_DEMO_ROWS:
            rows[cells[0]] = cells[1:]
    assert set(rows) == set(README_DEMO_ROWS), sorted(rows)
    for label, (zivid, kinect) in rows.items():
        key = README_DEMO_ROWS[label]
        for camera, shown in (("zivid-one-plus-m", zivid), ("kinect360", kinect)):
            value = golden.data[f"demo {camera}"][key]
            assert _agrees(shown, value), f"README demo table, {label!r}, {camera}: shows {shown}, the golden value is {value:.6g}"
    paper = _readme_rows(text, 3)["the same over the work volume with `--estimator intersect` (the paper's)"]
    for shown, camera in zip(paper, ("zivid-one-plus-m", "kinect360")):
        assert _agrees(shown, golden.data[f"demo --estimator intersect {camera}"]["work_volume_mapping_error_rms_mm"]), (camera, shown)


def test_readme_example_figures_are_the_golden_numbers(golden: Golden) -> None:
    if golden.update:
        pytest.skip("updating the golden file")
    text = page("howto/real-cell")  # the example's figures, under the README's commands there
    g = golden.data["example calibration"]
    m = re.search(r"residual RMS ([0-9.]+) mm, max ([0-9.]+) mm; a predicted error of ([0-9.]+) mm RMS \(95 % within ([0-9.]+) mm\).*?"
                  r"residuals alone show ([0-9.]+) mm\. The verification against the depth PNG printed a distance RMS of ([0-9.]+) mm \(max ([0-9.]+) mm\)", text, re.S)
    assert m, "the README's example figures were not found"
    keys = ("vertex_rms_mm", "vertex_max_mm", *PREDICTED_KEYS, "verify_distance_rms_mm", "verify_distance_max_mm")
    for shown, key in zip(m.groups(), keys):
        assert _agrees(shown, g[key]), f"README example: {key} shows {shown}, the golden value is {g[key]:.6g}"
    rows = _readme_rows(rendered("tutorial"), 3)  # the noise-free demo's table, rendered from golden.json
    for label, key in (("rotation error, no noise", "rotation_error_deg"), ("camera origin error, no noise", "translation_error_mm")):
        for shown, camera in zip(rows[label], ("zivid-one-plus-m", "kinect360")):
            value = golden.data[f"demo --no-noise {camera}"][key]
            assert _agrees(shown, value) and value < (1e-3 if key == "rotation_error_deg" else 1e-2), (label, camera, shown, value)
    assert np.isfinite(list(g.values())).all()


# ----------------------------------------------------------------------------- the studies and the zoo (slow: pytest -m slow)

ZOO = ("ur3", "ur5", "ur10")
#: The paper's bands of the camera-repeatability histogram (mm), as the study uses them.
PAPER_BANDS_MM = {"zivid-one-plus-m": (0.1, 0.2), "kinect360": (1.8, 2.0)}
#: The error budget's sources in the README's rows.
BUDGET_ROWS = {"touch (σ 0.05 mm)": "touch", "robot repeatability": "repeatability", "absolute accuracy (uncalibrated arm)": "absolute_accuracy",
               "TCP error (0.2 mm)": "tcp", "camera random noise": "camera_random", "camera correlated error": "camera_correlated",
               "fusion drift": "fusion_drift", "all together": "all"}


def _csv_rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _column(rows: list[dict], column: str, **where: str) -> np.ndarray:
    return np.array([float(r[column]) for r in rows if all(r[k] == v for k, v in where.items())])


def study_figures(out: Path) -> dict:
    """The headline figures of ``cubecal study all``, recomputed from the CSV files it wrote (as the study prints them)."""
    figures = {"robot_mean_mm": float(_column(_csv_rows(out / "robot_repeatability.csv"), "distance_mm").mean())}
    for camera, (lo, hi) in PAPER_BANDS_MM.items():
        d = _column(_csv_rows(out / camera / "camera_repeatability.csv"), "distance_mm")
        e = _column(_csv_rows(out / camera / "calibration_error.csv"), "error_mm")
        figures.update({f"{camera} repeatability median_mm": float(np.median(d)), f"{camera} repeatability p10_mm": float(np.percentile(d, 10)),
                        f"{camera} repeatability p90_mm": float(np.percentile(d, 90)), f"{camera} repeatability band_share": float(np.mean((d >= lo) & (d <= hi))),
                        f"{camera} calibration error mean_mm": float(e.mean()), f"{camera} calibration error max_mm": float(e.max())})
        budget = _csv_rows(out / camera / "error_budget.csv")
        sources = list(dict.fromkeys(r["source"] for r in budget))
        rms = {s: float(np.sqrt(np.mean(_column(budget, "mapped_rms_mm", source=s) ** 2))) for s in sources}
        figures.update({f"{camera} budget {s}_mm": v for s, v in rms.items()})
        figures[f"{camera} budget quadrature_mm"] = float(np.sqrt(sum(v**2 for s, v in rms.items() if s != "all")))
    return figures


@pytest.mark.slow
@pytest.mark.xdist_group(STUDY_ALL_GROUP)
def test_study_all_is_golden(golden: Golden) -> None:
    """``cubecal study all`` (default counts), run once for this and ``tests/test_studies.py``'s checks of it."""
    run = study_run("all")
    assert run.code == 0, run.err
    golden.compare("study all", study_figures(run.folder))


@pytest.mark.slow
@pytest.mark.parametrize("robot", ZOO)
def test_zoo_demo_is_golden(tmp_path: Path, golden: Golden, robot: str) -> None:
    report = _demo(tmp_path, "--robot", robot)
    golden.compare(f"demo --robot {robot}", {k: report[k] for k in ("rotation_error_deg", "translation_error_mm")})


def _captures_figures(report: dict) -> dict:
    figures = {k: report[k] for k in CAPTURES_KEYS}
    figures.update({"mount_rotation_deg": report["mount_from_camera_error"]["rotation_deg"], "mount_translation_mm": report["mount_from_camera_error"]["translation_mm"],
                    "captures_used": report["mounted_calibration"]["captures_used"],
                    "spread_sd_mm": report["mounted_calibration"]["spread"]["working_point_sd_mm"]})
    return figures


#: The fit that ``--stacked-fit auto`` (the default) is not, per camera: the other one, pinned too.
OTHER_FIT = {"zivid-one-plus-m": "gls", "kinect360": "kabsch"}


@pytest.mark.slow
@pytest.mark.parametrize("fit", ["default", "other"])
@pytest.mark.parametrize("camera", [pytest.param("zivid-one-plus-m", marks=pytest.mark.xdist_group(ZIVID_CAPTURES_GROUP)),  # with the forearm page's block
                                    pytest.param("kinect360", marks=pytest.mark.xdist_group(KINECT_CAPTURES_GROUP))])
def test_captures_demo_is_golden(tmp_path: Path, golden: Golden, camera: str, fit: str) -> None:
    """The 4-capture demo under the default fit and the other; the default fit uses every capture the twin's poses give."""
    extra = [] if fit == "default" else ["--stacked-fit", OTHER_FIT[camera]]
    case = f"demo --captures {CAPTURES_DEMO} {' '.join(extra) + ' ' if extra else ''}{camera}"
    report = _demo(tmp_path, "--camera", camera, "--captures", str(CAPTURES_DEMO), *extra)
    mounted = report["mounted_calibration"]
    assert mounted["stacked_fit"] == ({"zivid-one-plus-m": "kabsch", "kinect360": "gls"}[camera] if fit == "default" else OTHER_FIT[camera])
    assert mounted["captures_used"] == CAPTURES_DEMO, [c["reason"] for c in mounted["captures"] if not c["used"]]
    golden.compare(case, _captures_figures(report))


def _check_readme_table(golden: Golden, row_keys: dict[str, str], entries: tuple[str, ...]) -> None:
    """Each README table row named in ``row_keys`` shows, column by column, the golden figure of ``entries``' cases ("-"
    where a case has no such figure)."""
    if golden.update:
        pytest.skip("updating the golden file")
    rows = _readme_rows(rendered("results/captures"), len(entries) + 1)  # the forearm fits' tables, rendered from golden.json
    for label, key in row_keys.items():
        assert label in rows, label
        for shown, entry in zip(rows[label], entries, strict=True):
            value = golden.data[entry].get(key)
            if value is None:
                assert shown == "-", (label, entry, shown)
            elif key == "captures_used":
                assert shown == str(int(value)), (label, entry, shown)
            else:
                assert _agrees(shown, value), (label, entry, shown, value)


#: The README's forearm table (under "A camera on the forearm"): row label -> figure.
README_CAPTURES_ROWS = {"mapping error over the work volume at the first capture's pose, RMS": "work_volume_mapping_error_rms_mm",
                        "mapping error over the work volume from 5 unseen poses, RMS": "unseen_pose_mapping_error_rms_mm",
                        "rotation error of `mount_from_camera`": "mount_rotation_deg",
                        "spread of the captures' own estimates at the working point (sd)": "spread_sd_mm"}


def test_readme_captures_table_is_the_golden_numbers(golden: Golden) -> None:
    _check_readme_table(golden, README_CAPTURES_ROWS, ("demo zivid-one-plus-m", "demo kinect360", f"demo --captures {CAPTURES_DEMO} zivid-one-plus-m",
                                                       f"demo --captures {CAPTURES_DEMO} kinect360"))


#: The README's table of the two stacked fits ("Per-capture errors and the stacked fit"): row label -> figure.
README_GLS_ROWS = {"work-volume mapping error at the first pose, RMS": "work_volume_mapping_error_rms_mm",
                   "unseen-pose mapping error (5 poses), RMS": "unseen_pose_mapping_error_rms_mm",
                   "`mount_from_camera` rotation error": "mount_rotation_deg"}


def test_readme_gls_table_is_the_golden_numbers(golden: Golden) -> None:
    # Its columns: each camera's default fit (Kabsch for the Zivid, GLS for the Kinect), then the other fit.
    _check_readme_table(golden, README_GLS_ROWS, tuple(f"demo --captures {CAPTURES_DEMO} {c}" for c in ("zivid-one-plus-m", "--stacked-fit gls zivid-one-plus-m",
                                                                                                     "kinect360", "--stacked-fit kabsch kinect360")))


def _readme_rows(text: str, ncells: int) -> dict[str, list[str]]:
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and len(cells) == ncells:
            rows[cells[0]] = cells[1:]
    return rows


def test_readme_study_and_zoo_figures_are_the_golden_numbers(golden: Golden) -> None:
    if golden.update:
        pytest.skip("updating the golden file")
    text = rendered("results/repeatability", "results/calibration-error", "results/error-budget", "howto/robots")  # tables rendered from golden.json
    g = golden.data["study all"]
    rows5 = _readme_rows(text, 5)
    for label, camera in (("Zivid ONE+ M", "zivid-one-plus-m"), ("Kinect 360 (fused scans)", "kinect360")):
        median, band, share = rows5[label][:3]
        lo, hi = re.match(r"([0-9.]+)–([0-9.]+) mm", band).groups()
        for shown, key in ((median, "repeatability median_mm"), (lo, "repeatability p10_mm"), (hi, "repeatability p90_mm")):
            assert _agrees(shown, g[f"{camera} {key}"]), (label, key, shown, g[f"{camera} {key}"])
        assert _agrees(share, 100 * g[f"{camera} repeatability band_share"]), (label, share)
    rows3 = _readme_rows(text, 3)
    pairs = {"camera repeatability: median": "repeatability median_mm", "calibration error per point: mean": "calibration error mean_mm",
             "calibration error per point: max": "calibration error max_mm"}
    for label, key in pairs.items():
        for shown, camera in zip(rows3[label], PAPER_BANDS_MM):
            assert _agrees(shown, g[f"{camera} {key}"]), (label, camera, shown, g[f"{camera} {key}"])
    for label, key in (("true error: rotation", "rotation_error_deg"), ("true error: camera origin", "translation_error_mm"),
                       ("true error: work-volume mapping RMS", "work_volume_mapping_error_rms_mm")):
        for shown, camera in zip(rows3[label], PAPER_BANDS_MM):  # the calibration-error study is the demo's run with the paper's estimator
            assert _agrees(shown, golden.data[f"demo --estimator intersect {camera}"][key]), (label, camera, shown)
    for label, source in BUDGET_ROWS.items():
        for shown, camera in zip(rows3[label], PAPER_BANDS_MM):
            key = f"{camera} budget {source}_mm"
            if key not in g:
                assert shown == "(single shot)", (label, camera, shown)
                continue
            assert _agrees(shown, g[key]), (label, camera, shown, g[key])
            share = re.search(r"\(([0-9.]+) %\)", shown)
            if share:
                parts = sum(v**2 for k, v in g.items() if k.startswith(f"{camera} budget ") and not k.endswith(("all_mm", "quadrature_mm")))
                assert _agrees(share.group(1), 100 * g[key] ** 2 / parts), (label, camera, shown)
    for shown, camera in zip(rows3["parts in quadrature"], PAPER_BANDS_MM):
        assert _agrees(shown, g[f"{camera} budget quadrature_mm"]), (camera, shown)
    assert _agrees(re.search(r"It printed a mean of ([0-9.]+) mm", text).group(1), g["robot_mean_mm"])
    zoo = _readme_rows(text, 5)
    for robot in ZOO:
        rotation, origin = re.match(r"([0-9.]+)° / ([0-9.]+) mm", zoo[robot][3]).groups()
        z = golden.data[f"demo --robot {robot}"]
        assert _agrees(rotation, z["rotation_error_deg"]) and _agrees(origin, z["translation_error_mm"]), (robot, zoo[robot][3])
    rotation, origin = re.match(r"([0-9.]+)° / ([0-9.]+) mm", zoo["lrmate200id"][3]).groups()
    z = golden.data["demo zivid-one-plus-m"]
    assert _agrees(rotation, z["rotation_error_deg"]) and _agrees(origin, z["translation_error_mm"]), zoo["lrmate200id"]


def peers_figures(out: Path) -> dict:
    """The unseen-pose error of every method that solved, per camera and pose count, from ``peers.csv`` (one trial each)."""
    rows = _csv_rows(out / "peers.csv")
    figures = {f"{r['camera']} {r['method']} {r['poses']} unseen_mm": float(r["unseen_pose_error_rms_mm"]) for r in rows if r["status"] == "ok"}
    figures["ok rows"] = float(sum(r["status"] == "ok" for r in rows))
    return figures


@pytest.mark.slow
def test_study_peers_quick_is_golden(tmp_path: Path, golden: Golden, capfd) -> None:
    """``cubecal study peers --quick``, the README's command: every method of issue 15 on both cameras, golden."""
    from sim.peers.handeye import METHODS
    from sim.studies.peers import CSV_COLUMNS, QUICK

    out = tmp_path / "peers"
    assert main(["study", "peers", "--quick", "--workers", "2", "--out", str(out)]) == 0
    rows = _csv_rows(out / "peers.csv")
    assert tuple(rows[0]) == CSV_COLUMNS
    assert {r["method"] for r in rows} == {"cubecal", "cubecal-gls"} | {f"{f}-{m}" for f in ("board", "cubes") for m in METHODS}
    assert len(rows) == 2 * (3 + 2 * 7 * len(QUICK["poses"]))  # per camera: cubecal 3 times (1 capture, 4 by Kabsch, 4 by GLS), 14 solver methods per pose count
    assert (out / "peers.png").stat().st_size > 10_000
    assert "board-daniilidis" in capfd.readouterr().out
    golden.compare("study peers --quick", peers_figures(out))


def test_readme_peers_table_is_the_golden_numbers(golden: Golden) -> None:
    """The README's table of ``cubecal study peers --quick`` shows the golden numbers (a failed or refused method: a dash)."""
    if golden.update:
        pytest.skip("updating the golden file")
    g = golden.data["study peers --quick"]
    text = rendered("results/peers")  # the quick table rendered from golden.json
    start = text.index("<!-- peers quick table -->")
    table = text[start:text.index("<!-- end peers quick table -->")]
    rows = _readme_rows(table, 5)
    from sim.peers.handeye import METHODS

    labels = ({"cubecal (15 touches)": ("cubecal", (1, 4)), "cubecal, GLS fit (15 touches)": ("cubecal-gls", (1, 4))}
              | {f"{f}-{m}": (f"{f}-{m}", (5, 10)) for f in ("board", "cubes") for m in METHODS})
    assert set(labels) <= set(rows), sorted(set(labels) - set(rows))
    for label, (method, poses) in labels.items():
        cells = rows[label]
        for k, camera in enumerate(("zivid-one-plus-m", "kinect360")):
            for j, n in enumerate(poses):
                shown, key = cells[2 * k + j], f"{camera} {method} {n} unseen_mm"
                if key in g:
                    assert _agrees(shown, g[key]), (label, camera, n, shown, g[key])
                else:
                    assert shown.startswith("–"), (label, camera, n, shown)

