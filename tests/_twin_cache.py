"""One run per distinct twin case per test session, shared by every test that needs it.

The twin is deterministic from its configuration (``tests/test_twin.py::test_same_seed_same_numbers`` checks it on
the smallest case that shows it): equal ``TwinConfig`` values (a frozen dataclass, hashable) give equal runs, so a
run is made once and its result handed to every test that asks for the same case.

- :func:`twin_run` -- ``sim.run_twin(config)``, with its files if ``out_dir`` is given (copied there from the one run);
- :func:`cell_run` -- ``sim.simulate_cell(config)`` (the touches and captures alone);
- :func:`demo_run` -- ``cubecal demo ARGS`` into a session folder, which tests read and never write;
- :func:`study_run` -- ``cubecal study ARGS`` likewise (``study all`` runs once, for its golden figures and its checks);
- :func:`sweep_rows` -- ``sim.run_sweep(spec)``'s rows, likewise (the 48 default Zivid trials of the coverage check, which
  the check of the predicted uncertainty against the twin's scatter reads too).

Under pytest-xdist every worker has its own memory, so what can be shared on disk is shared between the workers of one
run: :func:`demo_run` and :func:`study_run` folders and the capture cache live in the run's shared folder
(``SHARED_ENV``, made by ``tests/conftest.py`` before the workers start), and a case is made under a file lock by the
first worker that asks for it; the others wait and read it. :func:`twin_run` and :func:`cell_run` results are objects in
memory, made once per worker.

What is shared is read-only: every array of a shared result is marked non-writeable, so a test that would change
it in place fails there instead of changing what the next test sees. A test that needs to change files copies
them (``twin_run(..., out_dir=...)`` copies; :func:`demo_run`'s folder is read, never written). No Rerun recording is
written unless the caller asks for it (``record=True``: the tests that read ``recording.rrd`` or ``summary.png``).
"""

from __future__ import annotations

import atexit
import dataclasses
import fcntl
import hashlib
import io
import json
import os
import shutil
import tempfile
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np

__all__ = ["twin_run", "twin_folder", "cell_run", "demo_run", "DemoRun", "study_run", "sweep_rows", "coverage_sweep_rows", "COVERAGE_TRIALS", "COVERAGE_SWEEP_GROUP", "STUDY_ALL_GROUP", "KINECT_CAPTURES_GROUP", "ZIVID_CAPTURES_GROUP", "RECORDING_FILES", "NOISE_FREE_KINECT_DEMO"]

#: The files a run writes only with ``record=True``.
RECORDING_FILES = ("recording.rrd", "summary.png")
#: The noise-free Kinect demo, with its recording, that the teaching tests read, the golden noise-free figures come from
#: and the recording's entities are checked on: one run for all of them (the recording's point count does not move a figure).
NOISE_FREE_KINECT_DEMO = ("--camera", "kinect360", "--no-noise", "--recording-points", "5000")

_RUNS: dict = {}
_CELLS: dict = {}
_DEMOS: dict = {}
_STUDIES: dict = {}
_SWEEPS: dict = {}
_ROOT: list[Path] = []
#: ``xdist_group`` names of tests that read one heavy case: one worker makes it, and its readers follow on that worker.
STUDY_ALL_GROUP = "study all"
KINECT_CAPTURES_GROUP = "kinect captures"
ZIVID_CAPTURES_GROUP = "zivid captures"
COVERAGE_SWEEP_GROUP = "coverage sweep"
#: The environment variable naming the folder the workers of one pytest run share (set by tests/conftest.py).
SHARED_ENV = "CUBECAL_TEST_SHARED_DIR"


def _session_folder(name: str) -> Path:
    if not _ROOT:
        root = Path(tempfile.mkdtemp(prefix="cct-"))  # short: refusals print these paths, in at most 200 characters
        atexit.register(shutil.rmtree, root, True)
        _ROOT.append(root)
    folder = _ROOT[0] / name
    return folder


def _shared_folder(name: str) -> Path:
    """``name`` in the folder every worker of this pytest run shares (a session folder of this process without one)."""
    root = os.environ.get(SHARED_ENV)
    return Path(root) / name if root else _session_folder(name)


@contextmanager
def _made_once(name: str):
    """Hold the run's lock of case ``name`` (a file lock in the shared folder) while it is made or read."""
    root = os.environ.get(SHARED_ENV)
    if not root:
        yield
        return
    with open(Path(root) / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _shared_command(name: str, argv: list[str], key: tuple, *, run_twin_kwargs: dict | None = None) -> DemoRun:
    """``cubecal ARGV`` (``--out`` the shared folder ``name``) made once per pytest run; ``run_twin_kwargs`` are passed
    to every ``sim.run_twin`` call the command makes."""
    import sim.twin.run as run_module
    from sim.cli import main

    folder = _shared_folder(name)
    done = folder.with_name(f"{name}.json")
    with _made_once(name):
        if done.is_file():
            saved = json.loads(done.read_text())
            return DemoRun(folder, saved["code"], saved["out"], saved["err"])
        original = run_module.run_twin
        if run_twin_kwargs:
            def with_kwargs(config, **kwargs):
                given = {**kwargs, **run_twin_kwargs}
                if kwargs.get("capture_cache") is not None:  # a run with a cache of its own (the peers study's trials) keeps it
                    given["capture_cache"] = kwargs["capture_cache"]
                return original(config, **given)

            run_module.run_twin = with_kwargs
        out, err = io.StringIO(), io.StringIO()
        try:
            with redirect_stdout(out), redirect_stderr(err):
                code = main([*argv, "--out", str(folder)])
        finally:
            run_module.run_twin = original
        run = DemoRun(folder, code, out.getvalue(), err.getvalue())
        tmp = done.with_suffix(".tmp")
        tmp.write_text(json.dumps({"code": run.code, "out": run.out, "err": run.err, "key": repr(key)}))
        tmp.replace(done)
        return run


def _key_name(key) -> str:
    return hashlib.sha256(repr(key).encode()).hexdigest()[:8]


def _freeze(obj, seen: set | None = None):
    """Mark every numpy array reachable through dataclasses, dicts, lists and tuples of ``obj`` non-writeable."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return obj
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        obj.flags.writeable = False
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            _freeze(getattr(obj, f.name, None), seen)
    elif isinstance(obj, dict):
        for v in obj.values():
            _freeze(v, seen)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            _freeze(v, seen)
    return obj


def twin_run(config, *, out_dir: str | Path | None = None, record: bool = False, files: bool = False):
    """``sim.run_twin(config)``, made once per session for equal ``(config, files written, record)``.

    With ``out_dir`` (or ``files``), the run writes its files once into a session folder (:func:`twin_folder`, to read)
    and, with ``out_dir``, they are copied there (created; the test owns the copy); without either, nothing is written
    (a run that writes reads its files back, so its numbers may differ in the last bits from one that does not: the two
    are separate cases). ``record`` also writes ``recording.rrd`` and ``summary.png``. The result is shared: its arrays
    are read-only. Its fused scans go through the session capture cache that the demos share (one scan per case in the
    whole run, whichever worker makes it).
    """
    from sim.twin.run import run_twin

    files = files or out_dir is not None or record
    key = (config, files, record)
    if not files and key not in _RUNS:
        _RUNS[key] = (_freeze(run_twin(config, capture_cache=_shared_folder("captures"))), None)
    folder = twin_folder(config, record=record) if files else None
    result = _RUNS[key][0]
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        for f in sorted(folder.iterdir()):
            shutil.copy2(f, out / f.name)
    return result


def twin_folder(config, *, record: bool = False) -> Path:
    """The session folder of ``twin_run(config, out_dir=..., record=record)``'s files, to read (never to write)."""
    key = (config, True, record)
    if key not in _RUNS:
        from sim.twin.run import run_twin

        folder = _session_folder(f"r{_key_name(key)}")
        _RUNS[key] = (_freeze(run_twin(config, out_dir=folder, record=record, capture_cache=_shared_folder("captures"))), folder)
    return _RUNS[key][1]


def cell_run(config):
    """``sim.simulate_cell(config)`` -> ``(cell, simulated)``, made once per session for an equal config; read-only."""
    from sim.twin.run import simulate_cell

    if config not in _CELLS:
        _CELLS[config] = _freeze(simulate_cell(config, capture_cache=_shared_folder("captures")))
    return _CELLS[config]


@dataclasses.dataclass(frozen=True)
class DemoRun:
    """One ``cubecal demo`` run: its folder (read it, never write it), exit code, printed text and ``report.json``."""

    folder: Path
    code: int
    out: str
    err: str

    @property
    def report(self) -> dict:
        return json.loads((self.folder / "report.json").read_text())


def demo_run(*args: str, record: bool = False) -> DemoRun:
    """``cubecal demo --out FOLDER ARGS`` in this process, once per session for equal ``(args, record)``.

    Without ``record`` the demo writes everything but its Rerun recording and summary picture (``run_twin`` is
    called with ``record=False``; the report and the matrices do not depend on them), and its fused Kinect scans go
    through one session capture cache (``run_twin(capture_cache=...)``, keyed by exactly what determines a scan), so
    demos that differ only in the calibrator's settings (``--stacked-fit``, ``--table-candidates``, ``--estimator``)
    scan once; the golden figures, made without the cache, show that a cached scan gives the same numbers. With
    ``record``, exactly what ``cubecal demo`` writes. Its stdout and stderr are captured and returned.
    """
    key = (tuple(str(a) for a in args), record)
    if key not in _DEMOS:
        kwargs = None if record else {"record": False, "capture_cache": _shared_folder("captures")}
        _DEMOS[key] = _shared_command(f"d{_key_name(key)}", ["demo", *key[0]], key, run_twin_kwargs=kwargs)
    return _DEMOS[key]


def study_run(*args: str) -> DemoRun:
    """``cubecal study ARGS --out FOLDER`` in this process, once per session for equal ``args``: its folder (to read,
    never to write), exit code and printed text. A heavy study is run once however many tests read it. Its twin runs
    (``run_twin``) go through the demos' session capture cache: ``study all``'s calibration error of the Kinect is the
    default Kinect demo's scan."""
    key = tuple(str(a) for a in args)
    if key not in _STUDIES:
        _STUDIES[key] = _shared_command(f"s{_key_name(key)}", ["study", *key], key, run_twin_kwargs={"capture_cache": _shared_folder("captures")})
    return _STUDIES[key]


def sweep_rows(spec, *, workers: int = 1) -> list[dict]:
    """``sim.sweeps.sweep.run_sweep(spec, FOLDER, workers=workers)``'s rows, made once per pytest run for equal
    ``(spec, workers)`` (in the run's shared folder, under its lock; the rows, as the sweep's ``trials.jsonl`` holds
    them, kept beside it). The sweep's rows do not depend on the workers (``tests/test_sweep.py`` checks it)."""
    from sim.sweeps.sweep import run_sweep

    key = (json.dumps(spec.as_dict(), sort_keys=True), workers)
    if key not in _SWEEPS:
        name = f"w{_key_name(key)}"
        folder = _shared_folder(name)
        done = folder.with_name(f"{name}.json")
        with _made_once(name):
            if not done.is_file():
                rows = run_sweep(spec, folder, workers=workers, progress=False)
                tmp = done.with_suffix(".tmp")
                tmp.write_text(json.dumps(rows))
                tmp.replace(done)
            _SWEEPS[key] = json.loads(done.read_text())
    return [dict(r) for r in _SWEEPS[key]]


#: The coverage check's sweep (``tests/test_sweep.py``): default Zivid trials, one seed each, over 2 worker processes.
COVERAGE_TRIALS = 48
COVERAGE_SEED = 21


def coverage_sweep_rows() -> list[dict]:
    """The rows of the coverage sweep (``COVERAGE_TRIALS`` default Zivid trials, seed ``COVERAGE_SEED``), made once a run.

    The twin's default arm is exact (its kinematics the controller's), and these trials state it so
    (``robot_accuracy_mm`` 0): the bound then holds exactly the errors the trials draw, which the scatter and the
    coverage checks compare it with. (By default the twin states an exact arm as a calibrated one, 0.11 mm per axis.)"""
    from sim.sweeps.sweep import SweepSpec

    return sweep_rows(SweepSpec(levels={"camera": ["zivid-one-plus-m"], "robot_accuracy_mm": [0.0]}, trials=COVERAGE_TRIALS, seed=COVERAGE_SEED), workers=2)
