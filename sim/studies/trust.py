"""Does the calibrator's error bar hold? Randomised twin trials, every factor drawn per trial, the calibrator told none of them.

Each trial draws, from its own seed (``SeedSequence((seed, trial))``):

- the camera (Zivid ONE+ M or Kinect 360) and the robot (the LR Mate or a zoo arm that can hold that camera's view);
- the camera's true noise scale, uniform in 0.5-3 times its datasheet (every random and correlated sigma);
- the touch sigma, uniform in 0-0.3 mm per axis;
- 9-15 touched vertices (which ones drawn too);
- the view: the robot's default, or half the time a distance 0.95-1.15 times it (1.0-1.2 for the Kinect, whose range starts at 0.8 m)
  and an elevation within 8 degrees of it;
- the arm's absolute accuracy (its kinematic errors) on or off;
- 1-4 captures.

The calibrator gets what a cell gives it and the camera's datasheet (``--camera-model``), never the drawn values.
A trial is one sweep trial (:func:`sim.sweeps.run_trial`): the same executors (in process, a process pool, Dask), and
the study resumes from ``DIR/trust.jsonl`` like a sweep. It writes ``trust.csv`` (one row per trial), ``summary.json``
(coverage of the 95 % bound overall and per factor level, ``ok`` verdicts beyond 3 predicted sigma, the verdict
against the true error), a reliability diagram and the coverage against the noise scale.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from calib import DEFAULT_ESTIMATOR, DEFAULT_STACKED_FIT, InputError

from ..sweeps.trial import ARM_ACCURACY_WHAT_IF_MM

__all__ = ["TRUST_CAMERAS", "TRUST_LEVELS", "draw_trial", "run_trust", "summarise_trust", "print_trust"]

#: The cameras drawn from, and the robots that can hold each one's view (the UR3 cannot hold the Kinect's: README, Robot zoo).
TRUST_CAMERAS = {"zivid-one-plus-m": ("lrmate200id", "ur3", "ur5", "ur10"), "kinect360": ("lrmate200id", "ur5", "ur10")}
#: Nominal levels of the reliability diagram.
TRUST_LEVELS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99)
#: How factor levels are grouped for the per-level coverage: continuous factors in bins (lower edges).
BINS = {"noise_scale": (0.5, 1.0, 1.5, 2.0, 2.5), "touch_sigma_mm": (0.0, 0.1, 0.2)}
#: True error classes of the confusion table, by the verdict's RMS limits (mm): ok up to 0.5, poor up to 2.
TRUE_CLASSES = ((0.5, "<= 0.5 mm"), (2.0, "0.5-2 mm"), (float("inf"), "> 2 mm"))


#: Most redraws of one trial whose cell the twin cannot set up, before the study stops with an error (the draws are then wrong).
MAX_REDRAWS = 25
#: The drawn scale drift's range, times the camera's stated trueness (cameras whose datasheet states one).
SCALE_DRIFT_RANGE = 1.5


def draw_trial(seed: int, trial: int, *, cameras: tuple[str, ...] = tuple(TRUST_CAMERAS), estimator: str = DEFAULT_ESTIMATOR,
               target: str | None = None, target_vertices: int = 15, stacked_fit: str = DEFAULT_STACKED_FIT, redraw: int = 0) -> dict:
    """The JSON-ready spec of trial ``trial``: its factors drawn from ``SeedSequence((seed, trial))``, as :func:`sim.sweeps.run_trial` takes it.

    Parameters
    ----------
    seed : int
        The study's seed.
    trial : int
        The trial's number (0-based); the draws of trial t do not depend on how many trials run.
    cameras : tuple of str
        The cameras drawn from (keys of :data:`TRUST_CAMERAS`).
    estimator : str
        The calibrator's vertex estimator (``calib.ESTIMATORS``); not drawn, so that two studies of one seed and two
        estimators run the same trials.
    target : str, optional
        A target description file (default: the three-cube target), placed for each robot's default view.
    target_vertices : int
        The target's vertex count (15 on the three cubes): each trial uses between min(9, count) and all of them,
        numbered 1 to count. With 15, the draws are those of a study without ``target``.
    stacked_fit : str
        Several captures' fit (``calib.STACKED_FITS``); not drawn either, so that two studies of one seed and two fits
        run the same trials (a one-capture trial is the same trial under both).
    redraw : int
        The how-manyth draw of trial t (0 first): a cell the twin cannot set up is drawn again from
        ``SeedSequence((seed, trial, redraw))``.

    Returns
    -------
    dict
        ``{"cell": {factor: value}, "trial": t, "seed": s, "vertex_ids": [...] or None}``; lengths in mm and angles in degrees.
    """
    from ..sweeps.sweep import FACTORS
    from ..twin.views import robot_defaults

    import calib

    rng = np.random.default_rng(np.random.SeedSequence((seed, trial) if redraw == 0 else (seed, trial, redraw)))
    camera = str(cameras[int(rng.integers(len(cameras)))])
    robots = TRUST_CAMERAS[camera]
    robot = str(robots[int(rng.integers(len(robots)))])
    noise_scale = float(np.round(rng.uniform(0.5, 3.0), 4))
    touch = float(np.round(rng.uniform(0.0, 0.3), 4))
    n_vertices = int(rng.integers(min(9, target_vertices), target_vertices + 1))
    varied_view = bool(rng.random() < 0.5)
    distance_factor, elevation_shift = float(rng.uniform(0.0, 1.0)), float(rng.uniform(-8.0, 8.0))
    distance_factor = (1.0 + 0.2 * distance_factor) if camera == "kinect360" else (0.95 + 0.2 * distance_factor)
    absolute = int(rng.random() < 0.5)
    captures = int(rng.integers(1, 5))
    trial_seed = int(rng.integers(2**31))
    ids = (sorted(int(i) for i in rng.choice(np.arange(1, target_vertices + 1), size=n_vertices, replace=False))
           if n_vertices < target_vertices else None)
    # Drawn after the factors above, so that they stay those of the same seed before these two were drawn.
    trueness = calib.camera_model(camera).scale_trueness
    drift = rng.uniform(-SCALE_DRIFT_RANGE, SCALE_DRIFT_RANGE) * trueness * 1e6 if trueness is not None else 0.0
    scale_ppm = float(np.round(drift, 1)) if rng.random() < 0.5 else 0.0
    cell = {name: default for name, (_, default) in FACTORS.items()}
    cell.update(estimator=estimator, stacked_fit=stacked_fit, camera=camera, robot=robot, noise_scale=noise_scale, touch_sigma_mm=touch, vertices=n_vertices,
                absolute_accuracy=absolute, arm="uncalibrated" if absolute else "calibrated", captures=captures, scale_error_ppm=scale_ppm)
    if target is not None:
        cell["target"] = target
    if varied_view:
        view = robot_defaults(robot).view
        cell.update(distance_mm=float(np.round(view.distance_m * distance_factor * 1e3, 1)), elevation_deg=float(np.round(view.elevation_deg + elevation_shift, 2)))
    return {"cell": cell, "trial": trial, "seed": trial_seed, "vertex_ids": ids, "view": "varied" if varied_view else "default", "redraw": redraw,
            "draw": {"seed": seed, "cameras": list(cameras), "estimator": estimator, "target": target, "target_vertices": target_vertices,
                     "stacked_fit": stacked_fit}}


def run_trust_trial(spec: dict) -> dict:
    """Run a trust trial (:func:`sim.sweeps.run_trial`), drawing its cell again while the twin cannot set it up.

    A view out of the arm's reach, a colliding capture pose, a target the tool cannot touch or a scan that cannot be fused
    (``status`` ``"setup: ..."``) is the twin's failure, not the calibrator's: the trial is drawn again
    (:func:`draw_trial` with ``redraw`` 1, 2, ...). The row records ``redraws`` and the set-up failures it met
    (``setup_failures``); a calibrator's refusal is kept as the trial's result.

    Raises
    ------
    RuntimeError
        ``MAX_REDRAWS`` draws in a row could not be set up: the study draws cells the twin cannot build.
    """
    from ..sweeps.trial import run_trial

    failures = []
    current = spec
    for redraw in range(MAX_REDRAWS + 1):
        if redraw:
            current = draw_trial(spec["draw"]["seed"], spec["trial"], redraw=redraw, **{k: v for k, v in spec["draw"].items() if k != "seed"} | {"cameras": tuple(spec["draw"]["cameras"])})
        row = run_trial({k: v for k, v in current.items() if k not in ("draw", "view", "redraw")})
        if not str(row["status"]).startswith("setup:"):
            row.update(redraws=redraw, setup_failures=failures, view=current["view"], first_seed=spec["seed"])
            return row
        failures.append(f"{row['camera']} on {row['robot']}: {row['status'][len('setup: '):]}")
    raise RuntimeError(f"trust trial {spec['trial']}: {MAX_REDRAWS + 1} draws could not be set up; the last: {failures[-1]}")


def _key(trial: int, seed: int) -> str:
    return json.dumps({"trial": trial, "seed": seed})


def run_trust(out: Path, *, trials: int, seed: int = 0, workers: int = 1, executor: str = "process", scheduler: str | None = None,
              cameras: tuple[str, ...] = tuple(TRUST_CAMERAS), estimator: str = DEFAULT_ESTIMATOR, target_path: str | Path | None = None,
              stacked_fit: str = DEFAULT_STACKED_FIT, progress: bool = True) -> dict:
    """Run (or resume) ``trials`` trust trials into ``out`` and summarise them.

    Parameters
    ----------
    out : Path
        The study's folder: ``trust.jsonl`` (appended trial by trial), ``trust.json`` (seed, cameras), ``trust.csv``,
        ``summary.json``, ``reliability.png``, ``coverage_noise.png``.
    trials : int
        Trials to have; those already in ``out`` are kept (trial t's draws depend only on the seed and t).
    seed : int
        The study's seed; a folder holding another seed's trials is refused.
    workers, executor, scheduler
        As for :func:`sim.sweeps.run_sweep`.
    cameras : tuple of str
        The cameras drawn from.
    estimator : str
        The calibrator's vertex estimator, the same in every trial.
    stacked_fit : str
        The fit of a trial's several captures (``calib.STACKED_FITS``), the same in every trial.
    target_path : str or Path, optional
        A target description file (default: the three-cube target); a folder's trials keep the target they began with.
    progress : bool
        Show a progress bar.

    Returns
    -------
    dict
        The summary (``summary.json``'s content).

    Raises
    ------
    ValueError
        ``out`` holds a study with another seed, other cameras, another estimator, fit or target, or a bad trial count.
    """
    from calib import write_json

    from ..sweeps.sweep import executor_map

    import calib

    if trials < 1:
        raise InputError(f"--trials must be at least 1, got {trials}")
    if estimator not in calib.ESTIMATORS:
        raise InputError(f"estimator {estimator!r}: expected one of {', '.join(calib.ESTIMATORS)}")
    if stacked_fit not in calib.STACKED_FITS:
        raise InputError(f"stacked fit {stacked_fit!r}: expected one of {', '.join(calib.STACKED_FITS)}")
    target = None if target_path is None else str(target_path)
    n_target = calib.load_target(target).n_vertices  # a missing or malformed file: its InputError, before anything is written
    out.mkdir(parents=True, exist_ok=True)
    meta_path, rows_path = out / "trust.json", out / "trust.jsonl"
    meta = {"seed": seed, "cameras": list(cameras), "estimator": estimator, "format": 2}  # 2: set-up failures redrawn, the arm and scale drawn
    if target is not None:  # (no key for the three cubes, so that the folders of earlier studies resume)
        meta["target"] = target
    if stacked_fit != "kabsch":  # (likewise: no key for the Kabsch fit)
        meta["stacked_fit"] = stacked_fit
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        old.setdefault("estimator", "intersect")  # studies written before the estimator was an option
        if old != meta:
            raise InputError(f"{out} holds a trust study with seed {old.get('seed')}, cameras {old.get('cameras')}, estimator "
                             f"{old.get('estimator')}, stacked fit {old.get('stacked_fit', 'kabsch')} and target {old.get('target', 'the three cubes')}; "
                             "use another --out")
    write_json(meta_path, meta)
    specs = [draw_trial(seed, t, cameras=cameras, estimator=estimator, target=target, target_vertices=n_target, stacked_fit=stacked_fit)
             for t in range(trials)]
    done: dict[str, dict] = {}
    if rows_path.exists():
        for line in rows_path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut by an interruption: that trial runs again
            done[row["_key"]] = row
    todo = [s for s in specs if _key(s["trial"], s["seed"]) not in done]
    if progress:
        print(f"[cubecal] trust: {trials} trials, {trials - len(todo)} already done, {len(todo)} to run", file=sys.stderr)
    from tqdm import tqdm

    bar = tqdm(total=trials, initial=trials - len(todo), unit="trial", disable=not progress, file=sys.stderr, smoothing=0.1)
    for row in executor_map(todo, workers=workers, executor=executor, scheduler=scheduler, fn=run_trust_trial):
        row["_key"] = _key(row["trial"], row["first_seed"])
        calib.append_output(rows_path, json.dumps(row) + "\n")  # flushed to disk, and recorded in the folder's manifest
        done[row["_key"]] = row
        bar.update(1)
    bar.close()
    rows = [{k: v for k, v in done[_key(s["trial"], s["seed"])].items() if k != "_key"} for s in specs]
    _write_csv(out / "trust.csv", rows)
    summary = summarise_trust(rows)
    summary.update(seed=seed, cameras=list(cameras), estimator=estimator)
    if stacked_fit != "kabsch":  # (a Kabsch study's summary is the one written before the fit was an option)
        summary["stacked_fit"] = stacked_fit
    write_json(out / "summary.json", summary)
    _plot(out, rows, summary)
    return summary


#: The columns of trust.csv, in order: the drawn factors, the truth, the calibrator's prediction and the verdict.
CSV_COLUMNS = ("trial", "seed", "camera", "robot", "noise_scale", "touch_sigma_mm", "vertices", "vertex_ids", "view", "distance_mm", "elevation_deg",
               "absolute_accuracy", "arm", "scale_error_ppm", "captures", "scan_frames", "scan_noise_scale", "redraws", "status", "robot_accuracy_stated_mm", "predicted_bound95_without_arm_mm",
               "dominant_term", "scale_measured_ppm", "scale_sigma_ppm", "error_at_working_point_mm", "work_volume_rms_mm", "work_volume_max_mm",
               "predicted_sigma_mm", "predicted_bound95_mm", *(f"predicted_bound{int(round(q * 100))}_mm" for q in TRUST_LEVELS if q != 0.95),
               "within_bound95", "predicted_bound95_arm_mm", "within_bound95_arm", "verdict", "residual_rms_mm", "prior_inflation", "cloud_noise_over_datasheet", "captures_used", "wall_s")


def _write_csv(path: Path, rows: list[dict]) -> None:
    from .common import write_csv

    write_csv(path, list(CSV_COLUMNS), [tuple(r.get(c) for c in CSV_COLUMNS) for r in rows])


def _bound(row: dict, level: float) -> float:
    name = "predicted_bound95_mm" if level == 0.95 else f"predicted_bound{int(round(level * 100))}_mm"
    return float(row.get(name, np.nan))


def _level_of(name: str, value) -> str:
    if name in BINS:
        edges = BINS[name]
        lo = max(e for e in edges if value >= e - 1e-12)
        i = edges.index(lo)
        hi = edges[i + 1] if i + 1 < len(edges) else (3.0 if name == "noise_scale" else 0.3)
        return f"{lo:g}-{hi:g}"
    return str(value)


FACTOR_NAMES = ("camera", "robot", "noise_scale", "touch_sigma_mm", "vertices", "view", "absolute_accuracy", "captures", "scale_drift")
#: The factors whose every level the goals hold to 90 % coverage (issue 29: each camera, each robot, the arm calibrated or
#: not, the noise scale); the others' levels are reported beside them.
GOAL_FACTORS = ("camera", "robot", "absolute_accuracy", "noise_scale")


def _scale_drift_level(row: dict) -> str:
    """A row's drawn scale drift: none, within its camera's stated trueness, or beyond it."""
    import calib

    ppm = float(row.get("scale_error_ppm") or 0.0)
    if ppm == 0.0:
        return "none"
    trueness = calib.camera_model(row["camera"]).scale_trueness
    return "within trueness" if trueness is not None and abs(ppm) <= trueness * 1e6 else "beyond trueness"


def _wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial share k/n (95 %)."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(centre - half), float(centre + half)


def _quantiles(values: list[float]) -> dict:
    v = np.asarray(values, float)
    if not len(v):
        return {"n": 0, "median": None, "p10": None, "p90": None}
    p10, p50, p90 = np.percentile(v, [10, 50, 90])
    return {"n": int(len(v)), "median": float(p50), "p10": float(p10), "p90": float(p90)}


def summarise_trust(rows: list[dict]) -> dict:
    """Coverage overall and per factor level, ``ok`` verdicts beyond 3 predicted sigma, the confusion table and the reliability.

    Parameters
    ----------
    rows : list of dict
        The trials' rows (:func:`sim.sweeps.run_trial` plus ``view``).

    Returns
    -------
    dict
        ``trials``, ``refused`` (with their reasons counted), ``calibrated``, ``coverage_95`` (share of calibrated trials
        whose true error at the working point lies within the predicted 95 % bound) with its Wilson 95 % interval,
        ``coverage_by_factor`` (factor -> level -> {n, coverage, interval}), ``ok_beyond_3sigma`` (and the trials),
        ``confusion`` (verdict -> true error class -> count), ``reliability`` (nominal level -> observed share),
        ``ratio_median`` (true error over predicted sigma).
    """
    ok = [r for r in rows if r["status"] == "ok"]
    refused = [r for r in rows if r["status"] != "ok"]
    inside = [bool(r["within_bound95"]) for r in ok]

    def per_level(chosen: list[dict], key: str = "within_bound95") -> dict:
        out: dict = {}
        for name in FACTOR_NAMES:
            groups: dict[str, list[bool]] = {}
            for r in chosen:
                level = _scale_drift_level(r) if name == "scale_drift" else _level_of(name, r[name])
                groups.setdefault(level, []).append(bool(r[key]))
            out[name] = {lev: {"n": len(v), "coverage": float(np.mean(v)), "interval": _wilson(int(sum(v)), len(v))} for lev, v in sorted(groups.items())}
        return out

    by_factor = per_level(ok)
    accurate = [r for r in ok if not r["absolute_accuracy"]]
    beyond = [r for r in ok if r["verdict"] == "ok" and r["error_at_working_point_mm"] > 3.0 * r["predicted_sigma_mm"]]
    confusion = {v: {label: 0 for _, label in TRUE_CLASSES} for v in ("ok", "poor", "fail")}
    for r in ok:
        label = next(lab for edge, lab in TRUE_CLASSES if r["error_at_working_point_mm"] <= edge)
        confusion[r["verdict"]][label] += 1
    reliability = {f"{q:.2f}": float(np.mean([r["error_at_working_point_mm"] <= _bound(r, q) for r in ok])) if ok else None for q in TRUST_LEVELS}
    reasons: dict[str, int] = {}
    for r in refused:
        reasons[r["status"][:120]] = reasons.get(r["status"][:120], 0) + 1
    arm = {lev: {"n": len(v), "coverage": float(np.mean(v))} for lev, v in
           ((lev, [bool(r["within_bound95_arm"]) for r in ok if str(r["absolute_accuracy"]) == lev]) for lev in ("0", "1")) if v}
    worst = min(((name, lev, d) for name, levels in by_factor.items() for lev, d in levels.items()), key=lambda x: x[2]["coverage"], default=None)
    redrawn = [r for r in rows if r.get("redraws")]
    setup_kinds: dict[str, int] = {}
    for r in rows:
        for why in r.get("setup_failures") or []:
            kind = ("view out of reach" if "out of reach" in why or "unreachable" in why else "view collides" if "collides" in why
                    else "touch: no IK solution" if "no IK solution" in why else "touch: collision" if "comes within" in why
                    else "scan not fused" if "KinectFusion" in why or "track" in why
                    else "too few capture or unseen poses" if " poses and " in why else "capture pose" if "capture pose" in why else "other")
            setup_kinds[kind] = setup_kinds.get(kind, 0) + 1
    without_arm = [r for r in ok if r.get("predicted_bound95_without_arm_mm") is not None and np.isfinite(r["predicted_bound95_without_arm_mm"])]

    def sharpness(chosen: list[dict]) -> dict:
        if not chosen:
            return {"n": 0}
        bound = float(np.median([r["predicted_bound95_mm"] for r in chosen]))
        p95 = float(np.percentile([r["error_at_working_point_mm"] for r in chosen], 95))
        return {"n": len(chosen), "bound95_median_mm": bound, "true_error_p95_mm": p95, "ratio": bound / p95 if p95 > 0 else None}

    scans = [r for r in rows if r.get("scan_frames") is not None]  # fused scans (rows written before scan_frames have none)
    grown = [r for r in scans if r["scan_frames"] > r["frames"]]
    goals_met = (bool(ok) and 0.93 <= float(np.mean(inside)) <= 0.97 and len(beyond) == 0
                 and all(d["coverage"] >= 0.90 for name in GOAL_FACTORS for d in by_factor[name].values())
                 and len(refused) < 0.02 * max(len(rows), 1))
    return {
        "setup_redraws": {"trials_redrawn": len(redrawn), "redraws": int(sum(r.get("redraws") or 0 for r in rows)), "by_kind": setup_kinds,
                          "what": "cells the twin could not set up (a view out of reach, a colliding pose, a target the tool cannot touch, a scan not "
                                  "fused), drawn again; never counted as the calibrator's refusals"},
        "calibrator_refusal_share": len(refused) / len(rows) if rows else None,
        "sharpness": {"all": sharpness(ok), **{c: sharpness([r for r in ok if r["camera"] == c]) for c in sorted({r["camera"] for r in ok})},
                      "what": "the predicted 95 % bound's median against the true error's 95th percentile: a bound that covers by being huge has a ratio well above 1"},
        "coverage_95_without_arm": float(np.mean([r["error_at_working_point_mm"] <= r["predicted_bound95_without_arm_mm"] for r in without_arm])) if without_arm else None,
        "goals_met": goals_met,
        "scans": {"fused": len(scans), "grown": len(grown), "refused": sum(r["status"] != "ok" for r in scans),
                  "refused_grown": sum(r["status"] != "ok" for r in grown),
                  "what": "trials with KinectFusion scans: those whose longest scan grew past its frames (its first frame noisier than noisy_above), "
                          "and the calibrator's refusals among both"},
        "trials": len(rows), "calibrated": len(ok), "refused": len(refused), "refusal_reasons": reasons,
        "coverage_95": float(np.mean(inside)) if ok else None, "coverage_95_interval": _wilson(int(sum(inside)), len(inside)),
        "coverage_by_factor": by_factor,
        "calibrated_arm": {"calibrated": len(accurate), "coverage_95": float(np.mean([r["within_bound95"] for r in accurate])) if accurate else None,
                           "coverage_95_interval": _wilson(int(sum(r["within_bound95"] for r in accurate)), len(accurate)),
                           "coverage_by_factor": per_level(accurate),
                           "ok_beyond_3sigma": sum(1 for r in beyond if not r["absolute_accuracy"]),
                           "what": "the trials whose arm had no absolute-accuracy error, which is what the calibrator assumes unless told (--robot-accuracy-mm)"},
        "lowest_level": None if worst is None else {"factor": worst[0], "level": worst[1], **worst[2]},
        "coverage_95_if_arm_stated": float(np.mean([bool(r["within_bound95_arm"]) for r in ok])) if ok else None,
        "if_arm_stated": {"coverage_95_interval": _wilson(int(sum(r["within_bound95_arm"] for r in ok)), len(ok)),
                          "coverage_by_factor": per_level(ok, "within_bound95_arm"),
                          "ok_beyond_3sigma": sum(1 for r in ok if r["verdict"] == "ok" and r["error_at_working_point_mm"]
                                                  > 3.0 * np.sqrt(r["predicted_sigma_mm"] ** 2 + 3.0 * ARM_ACCURACY_WHAT_IF_MM**2)),
                          "what": "the same trials, had the user stated an uncalibrated arm's absolute accuracy (--robot-accuracy-mm) in every one"},
        "coverage_95_if_arm_stated_by_absolute_accuracy": arm,
        "arm_accuracy_what_if_mm": ARM_ACCURACY_WHAT_IF_MM,
        "ok_beyond_3sigma": len(beyond), "ok_beyond_3sigma_trials": [r["trial"] for r in beyond],
        "confusion": confusion, "confusion_rows": "the calibrator's verdict", "confusion_columns": "the true error at the working point",
        "reliability": reliability,
        "noise_seen_over_true_scale": {c: _quantiles([r["cloud_noise_over_datasheet"] / r["noise_scale"] for r in ok if r["camera"] == c
                                                      and r.get("cloud_noise_over_datasheet") is not None]) for c in sorted({r["camera"] for r in ok})},
        "ratio_median": float(np.median([r["error_at_working_point_mm"] / r["predicted_sigma_mm"] for r in ok])) if ok else None,
        "errors_by_camera": {c: {"n": len(mine), "error_at_working_point_rms_mm": float(np.sqrt(np.mean([r["error_at_working_point_mm"] ** 2 for r in mine]))),
                                 "work_volume_rms_median_mm": float(np.median([r["work_volume_rms_mm"] for r in mine]))}
                             for c in sorted({r["camera"] for r in ok}) for mine in [[r for r in ok if r["camera"] == c]]},
        "goals": {"coverage_95": [0.93, 0.97], "coverage_95_every_level_at_least": 0.90, "levels_of": list(GOAL_FACTORS), "ok_beyond_3sigma": 0,
                  "calibrator_refusal_share_below": 0.02},
    }


def print_trust(s: dict, out: Path | None = None) -> None:
    """The summary's headline figures on stdout."""
    lo, hi = s["coverage_95_interval"]
    print(f"trust: {s['trials']} trials, {s['calibrated']} calibrated, {s['refused']} refused")
    if s["coverage_95"] is not None:
        print(f"  true error within the predicted 95 % bound: {100 * s['coverage_95']:.1f} % (95 % interval {100 * lo:.1f}-{100 * hi:.1f} %); "
              f"goal 93-97 %")
        print(f"  'ok' verdicts beyond 3 predicted sigma: {s['ok_beyond_3sigma']} (goal 0); median true / predicted sigma {s['ratio_median']:.2f}")
        if s.get("setup_redraws") is not None:
            r = s["setup_redraws"]
            print(f"  set-up redraws: {r['redraws']} in {r['trials_redrawn']} trials ({', '.join(f'{k} {n}' for k, n in r['by_kind'].items()) or 'none'}); "
                  f"calibrator refusals {s['refused']} ({100 * s['calibrator_refusal_share']:.1f} %, goal < 2 %)")
            for c, d in s["sharpness"].items():
                if c != "what" and d["n"]:
                    print(f"  sharpness, {c}: bound95 median {d['bound95_median_mm']:.3f} mm, true error p95 {d['true_error_p95_mm']:.3f} mm (ratio {d['ratio']:.2f})")
            if s.get("coverage_95_without_arm") is not None:
                print(f"  coverage had the arm's accuracy been left out of the bound: {100 * s['coverage_95_without_arm']:.1f} %")
            if s.get("scans", {}).get("fused"):
                g = s["scans"]
                print(f"  fused scans: {g['grown']} of {g['fused']} trials grew past their frames (first frame noisy); refused {g['refused_grown']} of "
                      f"those, {g['refused']} of all {g['fused']}")
            print(f"  goals met: {'yes' if s['goals_met'] else 'no'}")
        for c, q in s["noise_seen_over_true_scale"].items():
            if q["n"]:
                print(f"  {c}: the cloud's noise over the datasheet's, divided by the true noise scale: median {q['median']:.3f} [10-90 % {q['p10']:.3f}-{q['p90']:.3f}] (n={q['n']})")
        for c, e in s["errors_by_camera"].items():
            print(f"  {c}: true error at the working point RMS {e['error_at_working_point_rms_mm']:.4f} mm, work-volume RMS median "
                  f"{e['work_volume_rms_median_mm']:.4f} mm (n={e['n']})")
        print("  reliability (nominal -> observed): " + ", ".join(f"{k} -> {v:.3f}" for k, v in s["reliability"].items()))
        print("  coverage per factor level (goal >= 90 % each):")
        for name, levels in s["coverage_by_factor"].items():
            print(f"    {name:<18} " + "  ".join(f"{lev}: {100 * d['coverage']:.0f} % (n={d['n']})" for lev, d in levels.items()))
        c = s["calibrated_arm"]
        if c["coverage_95"] is not None:
            print(f"  the {c['calibrated']} trials whose arm was accurate (what the calibrator assumes unless told): {100 * c['coverage_95']:.1f} % "
                  f"(95 % interval {100 * c['coverage_95_interval'][0]:.1f}-{100 * c['coverage_95_interval'][1]:.1f} %), 'ok' beyond 3 sigma {c['ok_beyond_3sigma']}; per level:")
            for name, levels in c["coverage_by_factor"].items():
                if name != "absolute_accuracy":
                    print(f"    {name:<18} " + "  ".join(f"{lev}: {100 * d['coverage']:.0f} % (n={d['n']})" for lev, d in levels.items()))
        arm = s["coverage_95_if_arm_stated_by_absolute_accuracy"]
        print(f"  what if the user had stated an uncalibrated arm (--robot-accuracy-mm {s['arm_accuracy_what_if_mm']}): "
              f"{100 * s['coverage_95_if_arm_stated']:.1f} % overall; " + ", ".join(f"absolute_accuracy {k}: {100 * v['coverage']:.0f} %" for k, v in arm.items()))
        a = s["if_arm_stated"]
        print(f"    its 95 % interval {100 * a['coverage_95_interval'][0]:.1f}-{100 * a['coverage_95_interval'][1]:.1f} %, 'ok' beyond 3 sigma {a['ok_beyond_3sigma']}; per level:")
        for name, levels in a["coverage_by_factor"].items():
            print(f"    {name:<18} " + "  ".join(f"{lev}: {100 * d['coverage']:.0f} % (n={d['n']})" for lev, d in levels.items()))
        w = s["lowest_level"]
        print(f"  lowest: {w['factor']} = {w['level']}, {100 * w['coverage']:.1f} % of {w['n']}")
        print("  verdict vs true error at the working point: " + "; ".join(f"{v}: " + ", ".join(f"{c} {n}" for c, n in row.items()) for v, row in s["confusion"].items()))
    for why, n in s["refusal_reasons"].items():
        print(f"  refused x{n}: {why}")
    if out is not None:
        print(f"  wrote {out / 'trust.csv'}, {out / 'summary.json'}, {out / 'reliability.png'} and {out / 'coverage_noise.png'}")


def replot_trust(out: Path) -> None:
    """Redraw ``reliability.png`` and ``coverage_noise.png`` in ``out`` from its ``trust.csv`` and ``summary.json``, writing nothing else.

    Raises
    ------
    calib.InputError
        ``out`` lacks ``trust.csv`` or ``summary.json``.
    """
    from .common import read_csv, replot_folder

    def draw() -> None:
        numbers = ("noise_scale", "error_at_working_point_mm", "predicted_bound95_mm", *(f"predicted_bound{int(round(q * 100))}_mm" for q in TRUST_LEVELS if q != 0.95))
        rows = read_csv(out / "trust.csv", numbers=numbers, flags=("within_bound95",))
        _plot(out, rows, json.loads((out / "summary.json").read_text()))

    replot_folder(out, command="cubecal study trust", needs=("trust.csv", "summary.json"), draw=draw)


#: The cameras of the trust figures, each with its marker; None is every trial together.
_PLOT_GROUPS = (("zivid-one-plus-m", "o"), ("kinect360", "s"), (None, "D"))


def _plot(out: Path, rows: list[dict], summary: dict) -> None:
    from .common import legend_outside, plt as pyplot, save_figure

    plt = pyplot()
    ok = [r for r in rows if r["status"] == "ok"]
    fig, ax = plt.subplots(figsize=(7.4, 4.6))
    levels = np.array(TRUST_LEVELS)
    for camera, marker in _PLOT_GROUPS:
        mine = [r for r in ok if camera is None or r["camera"] == camera]
        if not mine:
            continue
        shares = np.array([np.mean([r["error_at_working_point_mm"] <= _bound(r, q) for r in mine]) for q in levels])
        ci = np.array([_wilson(int(round(s * len(mine))), len(mine)) for s in shares])
        ax.errorbar(levels, shares, yerr=[np.maximum(shares - ci[:, 0], 0), np.maximum(ci[:, 1] - shares, 0)], marker=marker, capsize=3,
                    label=f"{camera or 'every trial'} (n={len(mine)})", lw=1.5 if camera is None else 1, alpha=1 if camera is None else 0.7)
    ax.plot([0.45, 1.0], [0.45, 1.0], "k--", lw=0.8, label="ideal (share = level)")
    ax.set_xlabel("nominal level of the predicted error bound")
    ax.set_ylabel("share of trials whose true error\nat the working point lies within the bound")
    ax.set_title(f"reliability of the error bar ({summary['calibrated']} calibrated trials; bars: 95 % intervals)", fontsize=10)
    ax.grid(alpha=0.3)
    legend_outside(ax)
    save_figure(fig, out / "reliability.png", dpi=110, format="png")

    fig, ax = plt.subplots(figsize=(7.8, 4.2))
    edges = list(BINS["noise_scale"]) + [3.0]
    centres = [(a + b) / 2 for a, b in zip(edges[:-1], edges[1:])]
    lowest = 0.5
    for camera, marker in _PLOT_GROUPS:
        mine = [r for r in ok if camera is None or r["camera"] == camera]
        cov, lo, hi, xs = [], [], [], []
        for a, b, c in zip(edges[:-1], edges[1:], centres):
            v = [bool(r["within_bound95"]) for r in mine if a <= r["noise_scale"] < b + (1e-9 if b == 3.0 else 0)]
            if v:
                k = int(sum(v))
                w = _wilson(k, len(v))
                cov.append(k / len(v)), lo.append(max(k / len(v) - w[0], 0.0)), hi.append(max(w[1] - k / len(v), 0.0)), xs.append(c)
        if xs:
            ax.errorbar(xs, cov, yerr=[lo, hi], marker=marker, capsize=3, label=camera or "every trial", alpha=1 if camera is None else 0.7)
            lowest = min(lowest, min(c - d for c, d in zip(cov, lo)))
    ax.axhspan(0.93, 0.97, color="green", alpha=0.12, label="goal 93-97 %")
    ax.axhline(0.95, color="k", lw=0.8, ls="--", label="95 %")
    ax.set_xticks(centres, [f"{a:g}-{b:g}" for a, b in zip(edges[:-1], edges[1:])])
    ax.set_xlabel("the camera's true noise, times its datasheet's (the calibrator is not told)")
    ax.set_ylabel("share of trials within\nthe predicted 95 % bound")
    ax.set_ylim(lowest - 0.03, 1.02)  # every point and interval in view
    ax.grid(alpha=0.3)
    legend_outside(ax)
    ax.set_title("coverage of the 95 % bound against the camera's noise (bars: 95 % intervals)", fontsize=10)
    save_figure(fig, out / "coverage_noise.png", dpi=110, format="png")


def compare_trust(a: Path, b: Path) -> dict:
    """Two trust studies of the same seed (two estimators, say) compared trial by trial, from their ``trust.csv``.

    Parameters
    ----------
    a, b : Path
        The studies' folders.

    Returns
    -------
    dict
        ``common`` (trials in both), ``both_calibrated``, ``only_a`` / ``only_b`` (calibrated by one of them), and per
        camera the paired figures over the trials both calibrated (:func:`_paired`), also per number of captures ``a``
        used (``by_captures_used``: ``"1"`` and ``"2+"``).
    """
    import csv

    def rows(folder: Path) -> dict[int, dict]:
        path = folder / "trust.csv"
        if not path.exists():
            raise InputError(f"{path}: not found; expected a folder written by cubecal study trust")
        with open(path, newline="") as fh:
            return {int(r["trial"]): r for r in csv.DictReader(fh)}

    ra, rb = rows(a), rows(b)
    common = sorted(set(ra) & set(rb))
    if any(ra[t]["seed"] != rb[t]["seed"] for t in common):
        raise InputError(f"{a} and {b} hold different trials (their seeds differ): compare studies of the same --seed")
    both = [t for t in common if ra[t]["status"] == "ok" and rb[t]["status"] == "ok"]
    out: dict = {"common": len(common), "both_calibrated": len(both), "only_a": sum(1 for t in common if ra[t]["status"] == "ok" and rb[t]["status"] != "ok"),
                 "only_b": sum(1 for t in common if rb[t]["status"] == "ok" and ra[t]["status"] != "ok"), "cameras": {}}
    for camera in sorted({ra[t]["camera"] for t in both}):
        mine = [t for t in both if ra[t]["camera"] == camera]
        out["cameras"][camera] = _paired(ra, rb, mine)
        # By the captures A's calibration used: a one-capture trial is the same for two stacked fits, so their
        # difference is all in the others.
        groups = {"1": [t for t in mine if int(ra[t]["captures_used"]) == 1], "2+": [t for t in mine if int(ra[t]["captures_used"]) >= 2]}
        out["cameras"][camera]["by_captures_used"] = {g: _paired(ra, rb, ts) for g, ts in groups.items() if ts}
    return out


def _paired(ra: dict[int, dict], rb: dict[int, dict], trials: list[int]) -> dict:
    """The paired figures of ``trials`` (calibrated in both studies): each study's error RMS at the working point, median
    work-volume RMS, 95 % bound's coverage (over all and over the trials whose arm was accurate, as the calibrator
    assumes) and median predicted sigma, and the shares of trials where B's true error is the smaller and the same."""
    def col(r: dict, key: str) -> np.ndarray:
        return np.array([float(r[t][key]) for t in trials])

    accurate = [t for t in trials if int(ra[t]["absolute_accuracy"]) == 0]

    def figures(r: dict) -> dict:
        e = col(r, "error_at_working_point_mm")
        return {"error_rms_mm": float(np.sqrt(np.mean(e**2))), "work_volume_median_mm": float(np.median(col(r, "work_volume_rms_mm"))),
                "coverage_95": float(np.mean([r[t]["within_bound95"] == "True" for t in trials])),
                "coverage_95_accurate_arm": float(np.mean([r[t]["within_bound95"] == "True" for t in accurate])) if accurate else float("nan"),
                "predicted_sigma_median_mm": float(np.median(col(r, "predicted_sigma_mm")))}

    ea, eb = col(ra, "error_at_working_point_mm"), col(rb, "error_at_working_point_mm")
    return {"n": len(trials), "n_accurate_arm": len(accurate), "a": figures(ra), "b": figures(rb),
            "b_smaller_share": float(np.mean(eb < ea)), "b_same_share": float(np.mean(eb == ea))}


def print_trust_comparison(c: dict, a: Path, b: Path) -> None:
    """The comparison on stdout."""
    print(f"trust studies compared trial by trial: A = {a}, B = {b}")
    print(f"  {c['common']} trials in both, {c['both_calibrated']} calibrated by both, {c['only_a']} by A alone, {c['only_b']} by B alone")
    for camera, d in c["cameras"].items():
        print(f"  {camera} ({d['n']} trials): {_paired_line(d)}")
        for group, g in d.get("by_captures_used", {}).items():
            print(f"    {group} capture{'' if group == '1' else 's'} used ({g['n']} trials): {_paired_line(g)}")


def _paired_line(d: dict) -> str:
    def accurate(x: dict) -> str:
        return "-" if not d["n_accurate_arm"] else f"{100 * x['coverage_95_accurate_arm']:.1f} %"

    return (f"true error at the working point RMS A {d['a']['error_rms_mm']:.4f} mm, B {d['b']['error_rms_mm']:.4f} mm; "
            f"work-volume RMS median A {d['a']['work_volume_median_mm']:.4f} mm, B {d['b']['work_volume_median_mm']:.4f} mm; "
            f"within the 95 % bound A {100 * d['a']['coverage_95']:.1f} %, B {100 * d['b']['coverage_95']:.1f} % "
            f"(the {d['n_accurate_arm']} with an accurate arm: A {accurate(d['a'])}, B {accurate(d['b'])}); "
            f"B's error the smaller in {100 * d['b_smaller_share']:.0f} %, the same in {100 * d['b_same_share']:.0f} %")
