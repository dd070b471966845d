"""Accuracy sweeps: the product of factor levels forms cells, each run with N seeded twin trials.

- **Seeds.** Trial ``t`` of every cell runs with the same seed, drawn from ``SeedSequence((seed, t))``:
  common random numbers, so that two levels of a factor are compared on the same draws. A subset of
  touched vertices (``vertices`` below 15) is drawn from the trial's seed too.
- **Resumable.** Each finished trial is appended to ``DIR/trials.jsonl`` at once; a sweep run again with the
  same arguments skips the trials it already has. ``DIR/sweep.json`` records the arguments, and a
  different sweep in the same folder is refused.
- **Executors.** ``workers=1`` runs in this process; more use a process pool (spawned workers, each
  pinned to a core of its own with one native thread, ``init_worker``); ``executor="dask"`` sends the same trial function to an existing Dask cluster, whose workers it pins likewise
  (``sim.sweeps.dask_workers``). The rows do
  not depend on the executor or the worker count, except ``wall_s``.
- **Output.** ``DIR/trials.parquet`` (``trials.csv`` with ``csv=True``), one row per trial; ``summary.json``
  and ``summary.md`` per cell (medians, 10-90 % bands, refusals, and the share of trials whose true error at
  the working point lies within the calibrator's predicted 95 % bound); one PNG per varied factor.
"""

from __future__ import annotations

import itertools
import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from calib import InputError

from ..twin.scan_frames import NOISY_FRAMES, SCAN_FRAMES
from .trial import LATER_FACTORS, init_worker, run_trial, trial_key

__all__ = ["SweepSpec", "FACTORS", "build_trials", "executor_map", "run_sweep", "replot_sweep", "summarise", "load_config", "trial_seed"]

#: Factor name -> (type, default level). The defaults are the twin's.
FACTORS: dict[str, tuple[type, object]] = {
    "camera": (str, "zivid-one-plus-m"),
    "robot": (str, "lrmate200id"),
    "distance_mm": (float, None),
    "elevation_deg": (float, None),
    "noise_scale": (float, 1.0),
    "touch_sigma_mm": (float, 0.05),
    "repeatability_sigma_mm": (float, 0.0026586807763582737),
    "tcp_error_mm": (float, 0.0),
    "vertices": (int, 15),
    "target_x_mm": (float, None),
    "target_y_mm": (float, None),
    "target_yaw_deg": (float, None),
    "detect_voxel_mm": (float, None),
    "captures": (int, 1),
    "absolute_accuracy": (int, 0),
    "frames": (int, SCAN_FRAMES),  # rows written before the default became 12 frames ran 24 (trial.LATER_FACTORS)
    "noisy_frames": (int, NOISY_FRAMES),  # a scan whose first frame is noisy goes on to this many frames; 0: never (ScanOptions.noisy_frames)
    "estimator": (str, "model"),  # calib.DEFAULT_ESTIMATOR (a test checks they agree); rows written before issue 13 ran "intersect"
    "target": (str, None),
    "stacked_fit": (str, "auto"),  # several captures' fit (calib.STACKED_FITS; calib.DEFAULT_STACKED_FIT, a test checks they agree); rows before issue 29 ran "kabsch"
    "table_candidates": (int, 1),  # planes the calibrator may take for the table (calib.PlaneDetectionOptions.table_candidates)
    "arm": (str, None),  # "calibrated" or "uncalibrated" kinematics (RobotErrorModel.of_arm); None: as absolute_accuracy says
    "robot_accuracy_mm": (float, None),  # the arm's accuracy told to the calibrator; None: its description's (TwinConfig.robot_accuracy_mm)
    "scale_error_ppm": (float, 0.0),  # the camera's scale drift, every capture's cloud (TwinConfig.scale_error_ppm)
}
METRICS = ("work_volume_rms_mm", "unseen_pose_rms_mm", "rotation_error_deg", "translation_error_mm", "error_at_working_point_mm", "residual_rms_mm",
           "predicted_sigma_mm", "capture_s")


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs: the levels of each factor, the trials per cell and the seed.

    Attributes
    ----------
    levels : dict
        Factor name (a key of ``FACTORS``: ``camera``, ``touch_sigma_mm``, ``noise_scale``, ...; units in the names)
        -> list of levels. A factor left out takes its default. Check and convert them with :func:`check_levels`.
    trials : int
        Trials per cell. Trial t runs with the same seed in every cell (common random numbers).
    seed : int
        The sweep's seed; the same spec gives the same rows.
    """

    levels: dict = field(default_factory=dict)  # factor -> list of levels; a factor left out takes its default
    trials: int = 5
    seed: int = 0

    def cells(self) -> list[dict]:
        names = list(FACTORS)
        lists = [self.levels.get(n, [FACTORS[n][1]]) for n in names]
        return [dict(zip(names, combo)) for combo in itertools.product(*lists)]

    def varied(self) -> list[str]:
        return [n for n in FACTORS if len(self.levels.get(n, [])) > 1]

    def as_dict(self) -> dict:
        return asdict(self)


def check_levels(levels: dict) -> dict:
    """Check a sweep's factor levels and convert them to each factor's type.

    Parameters
    ----------
    levels : dict
        Factor name (a key of ``FACTORS``) -> non-empty list of levels, e.g. ``{"touch_sigma_mm": [0, 0.1]}``.

    Returns
    -------
    dict
        The same factors with their levels converted (floats, ints or names).

    Raises
    ------
    ValueError
        An unknown factor, an empty list, a level of the wrong type or given twice, an unknown camera, a level out of range,
        or a camera distance without an elevation.
    """
    from calib import ESTIMATORS, STACKED_FITS

    from ..sensors.camera import PROFILES

    out = {}
    for name, values in levels.items():
        if name not in FACTORS:
            raise InputError(f"unknown sweep factor {name!r}; 'cubecal sweep --help' lists the factors\nexpected one of {', '.join(FACTORS)}")
        typ = FACTORS[name][0]
        if not isinstance(values, (list, tuple)) or not values:
            raise InputError(f"factor {name}: expected a non-empty list of levels, got {values!r}")
        try:
            vals = [typ(v) for v in values]
        except (TypeError, ValueError):
            raise InputError(f"factor {name}: levels {values!r} are not all {typ.__name__}s") from None
        if len(set(vals)) != len(vals):
            raise InputError(f"factor {name}: a level is given twice in {values!r}")
        if name == "camera":
            bad = [v for v in vals if v not in PROFILES]
            if bad:
                raise InputError(f"factor camera: unknown camera {bad[0]!r}; expected one of {', '.join(sorted(PROFILES))}")
        if name == "estimator" and any(v not in ESTIMATORS for v in vals):
            raise InputError(f"factor estimator: levels are {', '.join(ESTIMATORS)}, got {vals}")
        if name == "stacked_fit" and any(v not in STACKED_FITS for v in vals):
            raise InputError(f"factor stacked_fit: levels are {', '.join(STACKED_FITS)}, got {vals}")
        if name == "table_candidates" and any(v < 1 for v in vals):
            raise InputError(f"factor table_candidates: levels must be at least 1, got {vals}")
        if name == "captures" and any(not 1 <= v <= 64 for v in vals):
            raise InputError(f"factor captures: levels must lie in 1..64, got {vals}")
        if name == "noisy_frames" and any(v != 0 and not 2 <= v <= 96 for v in vals):
            raise InputError(f"factor noisy_frames: levels must be 0 (a scan as long as frames says) or lie in 2..96 (frames of a scan whose first frame is noisy), got {vals}")
        if name == "frames" and any(not 2 <= v <= 96 for v in vals):
            raise InputError(f"factor frames: levels must lie in 2..96 (frames of a KinectFusion scan), got {vals}")
        if name == "absolute_accuracy" and any(v not in (0, 1) for v in vals):
            raise InputError(f"factor absolute_accuracy: levels are 0 (off) and 1 (on: the arm's kinematic errors), got {vals}")
        if name == "arm":
            from calib import ARM_KINEMATICS

            if any(v not in ARM_KINEMATICS for v in vals):
                raise InputError(f"factor arm: levels are {', '.join(ARM_KINEMATICS)}, got {vals}")
        if name == "scale_error_ppm" and any(not np.isfinite(v) or abs(v) >= 1e5 for v in vals):
            raise InputError(f"factor scale_error_ppm: levels must be finite and below 100000 ppm in size, got {vals}")
        if name == "target":
            from calib import load_target

            for v in vals:
                load_target(v)  # a missing or malformed file: its InputError names the file and what is wrong
        if name == "vertices" and any(not 9 <= v <= 15 for v in vals):
            raise InputError(f"factor vertices: levels must lie in 9..15 (the paper recommends at least 9), got {vals}")
        if typ is float and any(not np.isfinite(v) or (v < 0 and name not in ("target_x_mm", "target_y_mm", "target_yaw_deg", "elevation_deg", "scale_error_ppm")) for v in vals):
            raise InputError(f"factor {name}: levels must be finite and >= 0, got {vals}")
        out[name] = vals
    if ("distance_mm" in out) != ("elevation_deg" in out):
        raise InputError("a camera view needs both --distance-mm and --elevation-deg")
    return out


def load_config(path: str | Path) -> dict:
    """Read a sweep TOML file: ``[factors]`` with lists of levels, and optional ``trials``, ``seed``, ``workers``."""
    import tomllib

    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"sweep config {path}: file not found") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"sweep config {path}: not valid TOML ({str(exc).splitlines()[0]})") from None
    unknown = set(doc) - {"factors", "trials", "seed", "workers"}
    if unknown:
        raise InputError(f"sweep config {path}: unknown key {sorted(unknown)[0]!r}; expected [factors], trials, seed, workers")
    factors = doc.get("factors", {})
    if not isinstance(factors, dict):
        raise InputError(f"sweep config {path}: [factors] must be a table of lists")
    return {"levels": {k: (v if isinstance(v, list) else [v]) for k, v in factors.items()}, **{k: doc[k] for k in ("trials", "seed", "workers") if k in doc}}


def trial_seed(seed: int, trial: int) -> int:
    return int(np.random.SeedSequence((seed, trial)).generate_state(1, dtype=np.uint32)[0])


def build_trials(spec: SweepSpec) -> list[dict]:
    """Every trial's JSON-ready spec, cell by cell."""
    from calib import load_target

    counts: dict = {}
    out = []
    for cell in spec.cells():
        if cell.get("target") not in counts:
            counts[cell.get("target")] = load_target(cell.get("target")).n_vertices
        n_target = counts[cell.get("target")]
        if "vertices" not in spec.levels:  # not swept: every vertex of the cell's target (15 for the three cubes, as before)
            cell = {**cell, "vertices": n_target}
        for t in range(spec.trials):
            s = trial_seed(spec.seed, t)
            ids = None
            if cell["vertices"] < n_target:  # a subset of the target's vertices (a target with fewer: all of them)
                ids = sorted(int(i) for i in np.random.default_rng(s).choice(np.arange(1, n_target + 1), size=cell["vertices"], replace=False))
            out.append({"cell": cell, "trial": t, "seed": s, "vertex_ids": ids})
    return out


def _same_sweep_key(spec: dict | None) -> dict | None:
    """A sweep spec as stored, for "is this the same sweep": a factor added later (``LATER_FACTORS``) given at the one
    level its old rows ran at is the spec of a folder written before it existed (``--estimator intersect`` resumes a
    sweep made before the estimator was a factor, when intersection was the only one)."""
    if not spec:
        return spec
    levels = {k: v for k, v in spec.get("levels", {}).items() if not (k in LATER_FACTORS and v == [LATER_FACTORS[k]])}
    return {**spec, "levels": levels}


def _read_done(path: Path) -> dict[str, dict]:
    done: dict[str, dict] = {}
    if not path.exists():
        return done
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut by an interruption: the trial runs again
        for name, default in LATER_FACTORS.items():  # a row written before the factor existed ran at its default
            row.setdefault(name, default)
        done[row["_key"]] = row
    return done


def executor_map(specs: list[dict], *, workers: int, executor: str = "process", scheduler: str | None = None, pool_of_one: bool = False, fn=None):
    """Yield ``fn(spec)`` for every spec as the trials finish, with the chosen executor.

    Parameters
    ----------
    specs : list of dict
        JSON-ready trial specs.
    workers : int
        1: in this process (unless ``pool_of_one``); N > 1: a pool of N spawned workers, one pinned core each.
    executor : {"process", "dask"}
        ``"dask"``: the Dask cluster at ``scheduler`` (``tcp://HOST:8786``).
    scheduler : str or None
        The Dask scheduler's address.
    pool_of_one : bool
        Run ``workers=1`` in a pool worker like those of ``workers=N``.
    fn : callable(dict) -> dict, optional
        The trial function, a module-level one (a pool or a Dask worker imports it by name); default :func:`run_trial`.

    Yields
    ------
    dict
        Each trial's row, in the order they finish.
    """
    fn = run_trial if fn is None else fn
    if executor == "dask":
        from dask.distributed import Client, as_completed

        from .dask_workers import pin_cluster_workers

        with Client(scheduler) as client:
            pin_cluster_workers(client)  # as the pool's workers are: cores of their own (sim.sweeps.dask_workers)
            futures = client.map(fn, specs, pure=False)
            for fut in as_completed(futures):
                yield client.gather(fut)
        return
    if workers <= 1 and not pool_of_one:
        for s in specs:
            yield fn(s)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed as cf_completed

    context = mp.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=max(1, workers), mp_context=context, initializer=init_worker, initargs=(context.Value("i", 0),))
    try:
        futures = {pool.submit(fn, s): s for s in specs}
        for fut in cf_completed(futures):
            exc = fut.exception()
            if exc is not None:  # a programming error in a trial: stop now (not after every other trial), naming the trial
                raise RuntimeError(f"a trial raised {type(exc).__name__}; its spec: {futures[fut]}") from exc
            yield fut.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)  # also when the consumer stops early: the pending trials are not run


def run_sweep(spec: SweepSpec, out: Path, *, workers: int = 1, executor: str = "process", scheduler: str | None = None, csv: bool = False,
              progress: bool = True, force: bool = False, pool_of_one: bool = False) -> list[dict]:
    """Run (or resume) a sweep into ``out``; returns every row in cell-then-trial order.

    Parameters
    ----------
    spec : SweepSpec
    out : Path
        The sweep's folder: ``trials.jsonl`` (appended trial by trial, so an interrupted sweep resumes), ``sweep.json``,
        ``trials.parquet`` (or ``trials.csv`` with ``csv``), ``summary.md``, ``summary.json`` and one figure per varied factor.
    workers : int
        1: trials in this process; N > 1: a pool of N spawned workers, one pinned core each.
    executor : {"process", "dask"}
        ``"dask"`` sends the trials to the Dask cluster at ``scheduler`` (``tcp://HOST:8786``).
    csv, progress, force : bool
        Write CSV instead of Parquet; show a progress bar; replace a different sweep in ``out``.
    pool_of_one : bool
        Run ``workers=1`` in a pool worker like those of ``workers=N`` (for the benchmark).

    Returns
    -------
    list of dict
        One row per trial: the factor levels, ``seed``, ``status`` (``"ok"`` or why it was refused), the true errors
        (``work_volume_rms_mm``, ``rotation_error_deg``, ``translation_error_mm``, ``error_at_working_point_mm``), the
        calibrator's ``residual_rms_mm``, ``predicted_sigma_mm`` and ``predicted_bound95_mm``, ``within_bound95``,
        ``verdict`` and the wall time. Rows are identical whatever the executor and worker count, except the time.
    """
    out.mkdir(parents=True, exist_ok=True)
    meta_path, rows_path = out / "sweep.json", out / "trials.jsonl"
    meta = {"spec": spec.as_dict(), "format": 1}
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        if _same_sweep_key(old.get("spec")) != _same_sweep_key(meta["spec"]):
            if not force:
                raise InputError(f"{out} holds a different sweep ({meta_path}); use another --out, or --force to start this one afresh")
            rows_path.unlink(missing_ok=True)
    from calib import write_json

    write_json(meta_path, meta)
    specs = build_trials(spec)
    done = _read_done(rows_path)
    todo = [s for s in specs if trial_key(s["cell"], s["trial"]) not in done]
    if any(c["captures"] > 1 for c in spec.cells()):
        # Capture k of a seed is the same at every level of captures (the same poses and streams): keep each once, on disk,
        # and run the largest levels first so that the smaller ones find theirs.
        for s in todo:
            s["capture_cache"] = str(out / "capture-cache")
        todo.sort(key=lambda s: -s["cell"]["captures"])
    if progress:
        print(f"[cubecal] sweep: {len(spec.cells())} cells x {spec.trials} trials = {len(specs)}; {len(specs) - len(todo)} already done, {len(todo)} to run", file=sys.stderr)
    from tqdm import tqdm

    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), unit="trial", disable=not progress, file=sys.stderr, smoothing=0.1)
    from calib import append_output

    for row in executor_map(todo, workers=workers, executor=executor, scheduler=scheduler, pool_of_one=pool_of_one):
        key = trial_key({k: row[k] for k in FACTORS}, row["trial"])
        row["_key"] = key
        append_output(rows_path, json.dumps(row) + "\n")  # flushed to disk, and recorded in the folder's manifest under cubecal sweep
        done[key] = row
        bar.update(1)
    bar.close()
    rows = [done[trial_key(s["cell"], s["trial"])] for s in specs]
    clean = [{k: v for k, v in r.items() if k != "_key"} for r in rows]
    _write_table(out, clean, csv=csv)
    summary = summarise(spec, clean)
    write_json(out / "summary.json", summary)
    _write_summary_md(out / "summary.md", summary)
    _plot(out, spec, clean)
    return clean


def _write_table(out: Path, rows: list[dict], *, csv: bool) -> None:
    from calib import atomic_write

    # Every key of every row, in the order they first appear: rows resumed from a folder written before a key was added
    # lack it (an empty value), as the newer rows lack none.
    columns = list(dict.fromkeys(k for r in rows for k in r))
    if csv:
        import csv as csv_mod

        def write(tmp: Path) -> None:
            with open(tmp, "w", newline="") as fh:
                w = csv_mod.DictWriter(fh, fieldnames=columns, restval="")
                w.writeheader()
                w.writerows(rows)

        atomic_write(out / "trials.csv", write)
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({c: [r.get(c) for r in rows] for c in columns})
    atomic_write(out / "trials.parquet", lambda tmp: pq.write_table(table, tmp))


#: Fewer calibrated trials than this in a cell, and its 10-90 % band is not meaningful: summary.md shows min-max instead.
BAND_MIN_TRIALS = 10


#: Bootstrap resamples for the median's standard error (seeded: the same rows give the same figure).
MEDIAN_SE_RESAMPLES = 2000


def _band(values: np.ndarray) -> dict:
    """Median, 10-90 % band, min-max and the median's standard error (``median_se``: the sd of the medians of
    2000 bootstrap resamples, ``default_rng(0)``; None for fewer than 2 values) of the finite values."""
    v = values[np.isfinite(values)]
    if not len(v):
        return {"median": None, "p10": None, "p90": None, "min": None, "max": None, "n": 0, "median_se": None}
    p10, p50, p90 = np.percentile(v, [10, 50, 90])
    se = None
    if len(v) >= 2:
        resamples = np.random.default_rng(0).integers(0, len(v), size=(MEDIAN_SE_RESAMPLES, len(v)))
        se = float(np.median(v[resamples], axis=1).std())
    return {"median": float(p50), "p10": float(p10), "p90": float(p90), "min": float(v.min()), "max": float(v.max()), "n": int(len(v)), "median_se": se}


def fixed_factors(spec: SweepSpec) -> dict:
    """Every factor with one level, and that level (None: the robot's default cell decides it)."""
    return {n: spec.levels.get(n, [FACTORS[n][1]])[0] for n in FACTORS if n not in spec.varied()}


def summarise(spec: SweepSpec, rows: list[dict]) -> dict:
    """Per cell: trials, refusals, metric bands, and the share of trials within the predicted 95 % bound.

    Parameters
    ----------
    spec : SweepSpec
    rows : list of dict
        As :func:`run_sweep` returns them.

    Returns
    -------
    dict
        ``cells``: per cell, ``cell`` (its varied levels), ``trials``, ``refused``, ``within_bound95_share``,
        ``verdicts``, and for each metric (mm or degrees, as named) its ``median``, ``p10``, ``p90``, ``min``, ``max``
        and ``n``; beside them the fixed factors and the overall share within the bound.
    """
    cells = []
    for cell in spec.cells():
        # (an unswept vertices factor is each target's own count: build_trials)
        mine = [r for r in rows if all(r[k] == v for k, v in cell.items() if k != "vertices" or "vertices" in spec.levels)]
        ok = [r for r in mine if r["status"] == "ok"]
        entry = {"cell": {k: cell[k] for k in spec.varied()} or {"all": "defaults"}, "trials": len(mine), "refused": len(mine) - len(ok),
                 "within_bound95_share": float(np.mean([r["within_bound95"] for r in ok])) if ok else None,
                 "verdicts": {v: sum(r["verdict"] == v for r in mine) for v in ("ok", "poor", "fail")}}
        for m in METRICS:
            entry[m] = _band(np.array([r.get(m, np.nan) for r in ok], float))  # a metric newer than a resumed row: NaN
        cells.append(entry)
    ok_all = [r for r in rows if r["status"] == "ok"]
    return {"spec": spec.as_dict(), "varied": spec.varied(), "fixed": fixed_factors(spec), "cells": cells, "trials": len(rows), "refused": len(rows) - len(ok_all),
            "within_bound95_share": float(np.mean([r["within_bound95"] for r in ok_all])) if ok_all else None,
            "wall_s_median": float(np.median([r["wall_s"] for r in rows])) if rows else None}


def _few(cell: dict) -> bool:
    """Whether a cell's calibrated trials are too few for a 10-90 % band (but some)."""
    return 0 < cell["work_volume_rms_mm"].get("n", BAND_MIN_TRIALS) < BAND_MIN_TRIALS


def _band_text(b: dict, few: bool) -> str:
    """A metric's median and 10-90 % band (min-max when too few), or ``-``."""
    if b["median"] is None:
        return "-"
    if few:
        return f"{b['median']:.4f} (min-max {b['min']:.4f}-{b['max']:.4f})"
    return f"{b['median']:.4f} ({b['p10']:.4f}-{b['p90']:.4f})"


def _write_summary_md(path: Path, summary: dict) -> None:
    from calib import write_text

    spec = summary["spec"]
    fixed = summary.get("fixed", {})
    given = spec.get("levels", {})
    facts = [f"- {k}: " + ("as in the robot's default cell" if v is None else f"{v}{'' if k in given else ' (default)'}") for k, v in fixed.items()]
    intro = (f"{spec['trials']} trials per cell, seed {spec['seed']}.\n\nFixed factors (one level each):\n\n" + "\n".join(facts) + "\n\n") if fixed else ""
    few = any(_few(c) for c in summary["cells"])
    head = ("| cell | trials | refused | work-volume RMS mm (median, 10-90 %" + (" or min-max\\*" if few else "") + ") | unseen-pose RMS mm (median, 10-90 %) "
            "| rotation deg (median) | within predicted 95 % | capture s (median) |\n|---|---|---|---|---|---|---|---|\n")
    lines = []
    for c in summary["cells"]:
        w, r = c["work_volume_rms_mm"], c["rotation_error_deg"]
        name = ", ".join(f"{k}={v}" for k, v in c["cell"].items())
        if w["median"] is None:
            band = "-"
        elif _few(c):
            band = f"{w['median']:.4f} (min-max {w['min']:.4f}-{w['max']:.4f})\\*"
        else:
            band = f"{w['median']:.4f} ({w['p10']:.4f}-{w['p90']:.4f})"
        rot = "-" if r["median"] is None else f"{r['median']:.4f}"
        share = "-" if c["within_bound95_share"] is None else f"{100 * c['within_bound95_share']:.0f} %"
        capture = c.get("capture_s", {}).get("median")  # a summary of rows older than the column has none
        lines.append(f"| {name} | {c['trials']} | {c['refused']} | {band} | {_band_text(c['unseen_pose_rms_mm'], _few(c))} | {rot} | {share} | "
                     + ("-" if capture is None else f"{capture:.2f}") + " |")
    note = (f"\n\n\\* fewer than {BAND_MIN_TRIALS} calibrated trials in the cell: a 10-90 % band is not meaningful from so few, so the column shows "
            "their min-max, and the share within the predicted 95 % bound is as rough; run more --trials for a band.") if few else ""
    write_text(path, "# Sweep summary\n\n" + intro + head + "\n".join(lines) + note + "\n")


def print_summary(summary: dict) -> None:
    print(f"sweep: {summary['trials']} trials, {summary['refused']} refused; true error within the predicted 95 % bound in "
          + ("-" if summary["within_bound95_share"] is None else f"{100 * summary['within_bound95_share']:.1f} %") + " of the calibrated trials")
    print(f"  {'cell':<52} {'n':>3} {'ref':>3} {'work RMS mm: median +-se [10-90 %]':>42} {'unseen RMS mm: median [10-90 %]':>32} {'rot deg':>8} {'in 95 %':>8}")
    for c in summary["cells"]:
        w, r = c["work_volume_rms_mm"], c["rotation_error_deg"]
        name = ", ".join(f"{k}={v}" for k, v in c["cell"].items())
        se = "" if w.get("median_se") is None else f" +-{w['median_se']:.4f}"
        band = "-" if w["median"] is None else f"{w['median']:.4f}{se} [{w['p10']:.4f}-{w['p90']:.4f}]"
        share = "-" if c["within_bound95_share"] is None else f"{100 * c['within_bound95_share']:.0f} %"
        u = c["unseen_pose_rms_mm"]
        unseen = "-" if u["median"] is None else f"{u['median']:.4f} [{u['p10']:.4f}-{u['p90']:.4f}]"
        print(f"  {name[:52]:<52} {c['trials']:>3} {c['refused']:>3} {band:>42} {unseen:>32} {('-' if r['median'] is None else format(r['median'], '.4f')):>8} {share:>8}")
    if any(_few(c) for c in summary["cells"]):
        print(f"  (cells with fewer than {BAND_MIN_TRIALS} calibrated trials: their 10-90 % band is not meaningful; summary.md shows min-max)")


#: The metrics drawn against each varied factor, and their axis labels.
PLOTTED_METRICS = ("work_volume_rms_mm", "unseen_pose_rms_mm", "error_at_working_point_mm", "rotation_error_deg")
METRIC_LABELS = {"work_volume_rms_mm": "work-volume mapping error, RMS (mm)", "unseen_pose_rms_mm": "mapping error at unseen poses, RMS (mm)",
                 "error_at_working_point_mm": "true error at the working point (mm)", "rotation_error_deg": "rotation error of the estimate (deg)"}
#: The factors in words, on the figures (units as in the names).
FACTOR_LABELS = {"camera": "camera", "robot": "robot", "distance_mm": "camera distance (mm)", "elevation_deg": "camera elevation (deg)",
                 "noise_scale": "camera noise, times its datasheet's", "touch_sigma_mm": "touch error per axis, sigma (mm)",
                 "repeatability_sigma_mm": "robot repeatability per axis, sigma (mm)", "tcp_error_mm": "TCP error (mm)", "vertices": "touched vertices",
                 "target_x_mm": "target x (mm)", "target_y_mm": "target y (mm)", "target_yaw_deg": "target yaw (deg)",
                 "detect_voxel_mm": "detection voxel (mm)", "captures": "captures", "absolute_accuracy": "arm's absolute-accuracy errors (0 off, 1 on)",
                 "frames": "frames per KinectFusion scan", "noisy_frames": "frames of a scan whose first frame is noisy", "estimator": "vertex estimator", "target": "target", "stacked_fit": "fit of several captures",
                 "table_candidates": "table candidates"}


def _level_text(factor: str, value) -> str:
    if factor == "absolute_accuracy":
        return f"arm accuracy errors {'on' if value else 'off'}"
    return f"{FACTOR_LABELS.get(factor, factor).split(' (')[0]} {Path(value).stem if factor == 'target' and value else value}"


def replot_sweep(out: Path) -> list[str]:
    """Redraw a sweep's figures (``sweep_<factor>.png``) from ``out/sweep.json`` and ``out/trials.parquet`` (or ``trials.csv``), writing nothing else.

    Returns
    -------
    list of str
        The figures' file names.

    Raises
    ------
    InputError
        ``out`` lacks ``sweep.json`` or the trials table.
    """
    import calib

    table = next((out / n for n in ("trials.parquet", "trials.csv") if (out / n).is_file()), None)
    if table is None or not (out / "sweep.json").is_file():
        raise InputError(f"{out} holds no {'sweep.json' if table is not None else 'trials.parquet or trials.csv'}: nothing to redraw the figures from "
                         "(a folder written by cubecal sweep)")
    d = json.loads((out / "sweep.json").read_text())["spec"]
    spec = SweepSpec(levels=check_levels(d["levels"]), trials=int(d["trials"]), seed=int(d["seed"]))
    if table.suffix == ".parquet":
        import pyarrow.parquet as pq

        rows = pq.read_table(table).to_pylist()
    else:
        import csv as csv_mod

        with open(table, newline="") as fh:
            rows = list(csv_mod.DictReader(fh))
        for r in rows:  # the columns the figures read, typed as the sweep wrote them
            for k in spec.varied():
                r[k] = FACTORS[k][0](float(r[k])) if FACTORS[k][0] is int else FACTORS[k][0](r[k])
            for k in (*PLOTTED_METRICS, "predicted_bound95_mm"):
                r[k] = float(r[k]) if r.get(k) not in (None, "") else float("nan")
    if (out / calib.MANIFEST_NAME).is_file():
        with calib.output_folder(out, command="cubecal sweep", force_option=False):
            _plot(out, spec, rows)
    else:
        _plot(out, spec, rows)
    return [f"sweep_{f}.png" for f in spec.varied()]


#: More lines than this in a panel, and their 10-90 % bands would cover one another: the medians alone are drawn.
MAX_BANDED_LINES = 2


#: Each line of a sweep's figure has its own dash and marker (cycled), besides its colour.
LINE_STYLES = ("-", "--", "-.", ":")
LINE_MARKERS = ("o", "s", "^", "D", "P", "X")
#: The predicted bound's line, in every line's colour: thin, dotted, hollow triangles (no median line has that marker).
BOUND_STYLE = "v:"


def _plot(out: Path, spec: SweepSpec, rows: list[dict]) -> None:
    """One PNG per varied factor: each metric's median (and 10-90 % band, for up to ``MAX_BANDED_LINES`` lines) against the
    factor's levels, one line per combination of the other varied factors' levels (the legend below the panels)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from calib import atomic_write

    varied = spec.varied()
    for factor in varied:
        levels = spec.levels[factor]
        numeric = FACTORS[factor][0] is not str
        x = np.array(levels, float) if numeric else np.arange(len(levels))
        others = [f for f in varied if f != factor]
        groups = [dict(zip(others, combo)) for combo in itertools.product(*(spec.levels[f] for f in others))] or [{}]
        metrics = [m for m in PLOTTED_METRICS if any(np.isfinite(r.get(m, np.nan)) for r in rows if r["status"] == "ok")]
        fig, axes = plt.subplots(1, len(metrics), figsize=(4.4 * len(metrics), 4.6), squeeze=False, layout="constrained")
        for ax, metric in zip(axes[0], metrics):
            for g, group in enumerate(groups):
                mine = [r for r in rows if r["status"] == "ok" and all(r[k] == v for k, v in group.items())]
                bands = [_band(np.array([r.get(metric, np.nan) for r in mine if r[factor] == lev], float)) for lev in levels]
                med = [np.nan if b["median"] is None else b["median"] for b in bands]
                lo = [np.nan if b["p10"] is None else b["p10"] for b in bands]
                hi = [np.nan if b["p90"] is None else b["p90"] for b in bands]
                label = ", ".join(_level_text(k, v) for k, v in group.items()) or "median of the trials"
                color = f"C{g % 10}"
                if len(groups) <= MAX_BANDED_LINES:
                    ax.fill_between(x, lo, hi, alpha=0.15, color=color)
                # Lines drawn first are wider and each has its own dash and marker, so that two cells with the same
                # medians (a default level and the level it stands for) both stay visible, one over the other.
                width = 1.2 + 2.8 * (len(groups) - 1 - g) / max(len(groups) - 1, 1)
                ax.plot(x, med, color=color, label=label, lw=width, ls=LINE_STYLES[g % len(LINE_STYLES)], marker=LINE_MARKERS[g % len(LINE_MARKERS)],
                        ms=3.0 + width)
                if metric == "error_at_working_point_mm":
                    pred = [np.nanmedian([r["predicted_bound95_mm"] for r in mine if r[factor] == lev] or [np.nan]) for lev in levels]
                    ax.plot(x, pred, BOUND_STYLE, color=color, lw=1.0, ms=5, mfc="none")
            if metric == "error_at_working_point_mm":
                ax.plot([], [], BOUND_STYLE, color="0.4", lw=1.0, ms=5, mfc="none", label="thin dotted, hollow triangles: the predicted 95 % bound (median)")
            ax.set_xlabel(FACTOR_LABELS.get(factor, factor))
            ax.set_ylabel(METRIC_LABELS.get(metric, metric))
            if not numeric:
                ax.set_xticks(x, [str(v) for v in levels])
            elif factor == "captures":
                ax.set_xscale("log", base=2)
                ax.set_xticks(x, [str(v) for v in levels])
            elif factor in ("absolute_accuracy", "table_candidates", "vertices", "frames"):
                ax.set_xticks(x, [str(v) for v in levels])
            ax.grid(alpha=0.3)
        shown = {}
        for ax in axes[0]:
            shown.update(zip(*reversed(ax.get_legend_handles_labels())))
        fig.legend(list(shown.values()), list(shown), loc="outside lower center", ncol=min(len(shown), 3), fontsize=8)
        how = f"one line per {', '.join(FACTOR_LABELS.get(f, f).split(' (')[0] for f in others)}" if others else "median of the trials"
        bands = "bands: 10-90 % of the trials" if len(groups) <= MAX_BANDED_LINES else "medians; summary.md gives the 10-90 % bands"
        fig.suptitle(f"sweep: errors against {FACTOR_LABELS.get(factor, factor).split(' (')[0]} ({how}; {bands}; {spec.trials} trials per cell)", fontsize=11)
        atomic_write(out / f"sweep_{factor}.png", lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
        plt.close(fig)


def bench_throughput(workers: int, *, trials: int = 4, seed: int = 0, in_process: bool = False, scheduler: str | None = None) -> tuple[float, float]:
    """Sweep throughput: ``trials`` Zivid trials (default cell) with ``workers`` pool workers (pool start
    included), in this process with ``in_process`` (what ``--workers 1`` does), or on the running Dask cluster at
    ``scheduler`` (``--executor dask``; the cluster's start is not included, as a user's cluster is already up).

    Returns
    -------
    trials per minute, and the median wall time of one trial inside its worker (seconds)
    """
    import tempfile

    spec = SweepSpec(levels={"touch_sigma_mm": [0.05]}, trials=trials, seed=seed)
    with tempfile.TemporaryDirectory(prefix="cubecal-bench-sweep-") as tmp:
        t0 = time.perf_counter()
        if scheduler is not None:
            rows = run_sweep(spec, Path(tmp), executor="dask", scheduler=scheduler, progress=False)
        else:
            rows = run_sweep(spec, Path(tmp), workers=1 if in_process else workers, progress=False, pool_of_one=not in_process)
        per_min = trials / (time.perf_counter() - t0) * 60.0
    return per_min, float(np.median([r["wall_s"] for r in rows]))
