"""Helpers the studies share: the progress bar, CSV tables and matplotlib (headless)."""

from __future__ import annotations

import csv
from pathlib import Path

__all__ = ["progress_bar", "write_csv", "plt", "study_cell", "BUDGET_TCP_ERROR_MM", "PAPER_ESTIMATOR"]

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
