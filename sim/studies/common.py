"""Helpers the studies share: the progress bar, CSV tables and matplotlib (headless).

The arguments the studies share, documented here once (each study's docstring names those it takes):

- ``out_dir`` (str or Path, optional): where to write the study's CSV and plot (created if missing); None writes nothing.
- ``scan`` (``sim.twin.capture.ScanOptions``): the scan settings, for a fused camera.
- ``robot`` (str) and ``target_path`` (str or Path, optional): the cell, as :func:`study_cell` takes them (the studies
  of many cells place the target in every cell).
- ``show_progress`` (bool; ``progress`` in the studies of many cells): show a progress bar on stderr.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

__all__ = ["progress_bar", "write_csv", "read_csv", "plt", "save_figure", "replot_folder", "legend_outside", "plain_log_ticks", "study_cell",
           "BUDGET_TCP_ERROR_MM", "PAPER_ESTIMATOR"]

#: The error budget's TCP offset when that source is on (mm; light here, so that the CLI's parser needs none of the twin).
BUDGET_TCP_ERROR_MM = 0.2
#: The studies of the paper's figures (7, 8, 9), its camera comparison and the error budget run the paper's method,
#: plane intersection, whatever the calibrator's default (``calib.DEFAULT_ESTIMATOR``).
PAPER_ESTIMATOR = "intersect"


def study_cell(robot: str, target_path: str | Path | None = None):
    """The cell of a study: the arm, the target, its placement and the capture joints.

    Without ``target_path``, the robot's default cell and the three-cube target. With one, that target placed for the
    robot's default view and the capture joints solved for it, as ``cubecal demo --target`` does
    (:func:`sim.twin.views.resolve_cell`).

    Parameters
    ----------
    robot : str
        One of ``robots.available_robots()``.
    target_path : str or Path, optional
        A target description (``cubecal target --design`` writes one); default: the three-cube target.

    Returns
    -------
    robot : robots.Robot
    target : calib.Target
    placement : sim.cell.scene.TargetPlacement
        World frame (the robot's URDF root link), metres and degrees.
    capture_joints_rad : (6,) float array, radians, URDF joint angles

    Raises
    ------
    calib.InputError
        An unknown robot, or a target file that is missing or malformed.
    """
    from ..twin.run import TwinConfig
    from ..twin.views import resolve_cell

    cell = resolve_cell(TwinConfig(robot=robot, target_path=None if target_path is None else str(target_path)))
    return cell.robot, cell.target, cell.placement, cell.capture_joints_rad


def progress_bar(total: int, desc: str, unit: str = "capture"):
    """A tqdm bar of ``total`` steps (``unit`` each), left on screen when done."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, leave=True, dynamic_ncols=True)


def write_csv(path: Path, header: list[str], rows: list[tuple]) -> None:
    """Write ``rows`` under a ``header`` row to ``path`` as CSV, atomically (units are in the column names)."""
    from calib import atomic_write

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)

    atomic_write(path, write)


def plt():
    """``matplotlib.pyplot`` on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path, **savefig) -> None:
    """Lay out ``fig``, write it to ``path`` atomically and close it.

    ``savefig`` goes to ``fig.savefig``; without a ``format`` the suffix names it (the temporary file keeps the suffix).
    """
    from calib import atomic_write

    if fig.get_layout_engine() is None:  # (a figure made with layout="constrained" lays itself out, legends outside included)
        fig.tight_layout()
    atomic_write(Path(path), lambda tmp: fig.savefig(tmp, **savefig))
    plt().close(fig)


def read_csv(path: Path, *, numbers: tuple[str, ...] = (), flags: tuple[str, ...] = ()) -> list[dict]:
    """The rows of a study's CSV (as :func:`write_csv` wrote it), with the columns ``numbers`` as floats (empty: NaN) and
    ``flags`` as bools (``"True"``); the other columns stay text."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k in numbers:
            r[k] = float(r[k]) if r.get(k) not in (None, "") else float("nan")
        for k in flags:
            r[k] = r.get(k) == "True"
    return rows


def replot_folder(out: Path, *, command: str, needs: tuple[str, ...], draw) -> None:
    """Redraw a study's figures from the data it wrote into ``out``, writing nothing else.

    Parameters
    ----------
    out : Path
        The study's folder.
    command : str
        The study's command (``"cubecal study trust"``), for the refusal and the folder's manifest.
    needs : tuple of str
        The data files the figures are drawn from; a missing one is refused before anything is drawn.
    draw : callable
        ``draw()`` reads those files and writes the figures (atomically, :func:`save_figure`).

    Raises
    ------
    calib.InputError
        ``out`` lacks one of ``needs``.
    """
    import calib

    missing = [n for n in needs if not (out / n).is_file()]
    if missing:
        raise calib.InputError(f"{out} holds no {' or '.join(missing)}: nothing to redraw the figures from (a folder written by {command})")
    if (out / calib.MANIFEST_NAME).is_file():  # a folder cubecal keeps: the new figures are recorded in its manifest as the old were
        with calib.output_folder(out, command=command, force_option=False):
            draw()
    else:  # a folder without a manifest (the committed assets/): only the figures are replaced
        draw()


def legend_outside(ax, **kwargs) -> None:
    """The axes' legend to their right, outside the data (``kwargs`` go to ``ax.legend``)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **{"fontsize": 8, **kwargs})


def plain_log_ticks(axis) -> None:
    """Tick labels of a log ``axis`` (``ax.yaxis``, its data drawn) as plain numbers (0.2, 0.5, 1, 2) rather than powers of ten,
    at 1, 2, 5 per decade, or closer where the axis spans little more than one."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    lo, hi = sorted(axis.get_view_interval())
    span = np.log10(hi / lo) if lo > 0 and hi > 0 else 2.0
    subs = (1.0, 2.0, 5.0) if span > 1.3 else (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 7.0) if span > 0.6 else (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)
    axis.set_major_locator(LogLocator(subs=subs))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())
