"""One run per distinct twin case per test session, shared by every test that needs it.

The twin is deterministic from its configuration (``tests/test_twin.py::test_same_seed_same_numbers`` checks it on
the smallest case that shows it): equal ``TwinConfig`` values (a frozen dataclass, hashable) give equal runs, so a
run is made once and its result handed to every test that asks for the same case.

- :func:`twin_run` -- ``sim.run_twin(config)``, with its files if ``out_dir`` is given (copied there from the one run);
- :func:`cell_run` -- ``sim.simulate_cell(config)`` (the touches and captures alone);
- :func:`demo_run` -- ``cubecal demo ARGS`` into a session folder, which tests read and never write.

What is shared is read-only: every array of a shared result is marked non-writeable, so a test that would change
it in place fails there instead of changing what the next test sees. A test that needs to change files copies
them (``twin_run(..., out_dir=...)`` copies; :func:`demo_run`'s folder is read, never written). No Rerun recording is
written unless the caller asks for it (``record=True``: the tests that read ``recording.rrd`` or ``summary.png``).
"""

from __future__ import annotations

import atexit
import dataclasses
import hashlib
import io
import json
import shutil
import tempfile
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np

__all__ = ["twin_run", "twin_folder", "cell_run", "demo_run", "DemoRun", "RECORDING_FILES", "NOISE_FREE_KINECT_DEMO"]

#: The files a run writes only with ``record=True``.
RECORDING_FILES = ("recording.rrd", "summary.png")
#: The noise-free Kinect demo, with its recording, that the teaching tests read, the golden noise-free figures come from
#: and the recording's entities are checked on: one run for all of them (the recording's point count does not move a figure).
NOISE_FREE_KINECT_DEMO = ("--camera", "kinect360", "--no-noise", "--recording-points", "5000")

_RUNS: dict = {}
_CELLS: dict = {}
_DEMOS: dict = {}
_ROOT: list[Path] = []


def _session_folder(name: str) -> Path:
    if not _ROOT:
        root = Path(tempfile.mkdtemp(prefix="cct-"))  # short: refusals print these paths, in at most 200 characters
        atexit.register(shutil.rmtree, root, True)
        _ROOT.append(root)
    folder = _ROOT[0] / name
    return folder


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
    are read-only.
    """
    from sim.twin.run import run_twin

    files = files or out_dir is not None or record
    key = (config, files, record)
    if not files and key not in _RUNS:
        _RUNS[key] = (_freeze(run_twin(config)), None)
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
        _RUNS[key] = (_freeze(run_twin(config, out_dir=folder, record=record)), folder)
    return _RUNS[key][1]


def cell_run(config):
    """``sim.simulate_cell(config)`` -> ``(cell, simulated)``, made once per session for an equal config; read-only."""
    from sim.twin.run import simulate_cell

    if config not in _CELLS:
        _CELLS[config] = _freeze(simulate_cell(config))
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
    called with ``record=False``; the report and the matrices do not depend on them); with it, exactly what
    ``cubecal demo`` writes. Its stdout and stderr are captured and returned.
    """
    import sim.twin.run as run_module
    from sim.cli import main

    key = (tuple(str(a) for a in args), record)
    if key not in _DEMOS:
        folder = _session_folder(f"d{_key_name(key)}")
        original = run_module.run_twin
        if not record:
            def no_recording(config, **kwargs):
                return original(config, **{**kwargs, "record": False})

            run_module.run_twin = no_recording
        out, err = io.StringIO(), io.StringIO()
        try:
            with redirect_stdout(out), redirect_stderr(err):
                code = main(["demo", "--out", str(folder), *key[0]])
        finally:
            run_module.run_twin = original
        _DEMOS[key] = DemoRun(folder, code, out.getvalue(), err.getvalue())
    return _DEMOS[key]
