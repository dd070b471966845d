"""What a real cell hands to its calibration code, made by the twin with the truth beside it.

:func:`write_cell_files` runs the twin's touching and capture for a configuration and a seed (no calibration)
and writes, into one folder:

- ``points.txt``: the touched vertices, robot ``base`` frame, mm, in touch order (``calib.read_points``);
- ``cloud.ply``: the capture, camera optical frame (x right, y down, z forward), metres (``calib.read_cloud``);
- ``joints.txt``: the capture pose, the robot's six URDF joint angles in degrees on one line (``numpy.loadtxt``),
  with the FANUC controller's J1-J6 in a comment for the LR Mate;
- ``truth.json``: ``base_from_camera`` (translation in mm), the vertices in the camera frame (metres), the joints.

Use it to test calibration code of your own against the truth: the same seed gives the same files, and
``sim.testing`` builds a pytest fixture on it. The files are written into a staging folder and moved in only
when all are written; files already in the folder are never replaced.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import calib

from .run import SimulatedCell, TwinConfig, simulate_cell
from .views import ResolvedCell

__all__ = ["CellFiles", "write_cell_files", "CELL_FILE_NAMES"]

#: The files :func:`write_cell_files` writes.
CELL_FILE_NAMES = ("points.txt", "cloud.ply", "joints.txt", "truth.json")


@dataclass(frozen=True, eq=False)
class CellFiles:
    """The files of one simulated cell, and the truth they were made from.

    Attributes
    ----------
    folder, points, cloud, joints, truth : Path
        The folder and its four files (see the module's docstring).
    base_from_camera_true : (4, 4) float array, metres
        The true camera optical frame (x right, y down, z forward) in the robot's ``base`` frame.
    vertices_camera_true : (V, 3) float array, metres, camera optical frame
        The target's true vertices in touch order.
    capture_joints_rad : (6,) float array, radians, URDF joint angles of the capture pose
    config : TwinConfig
    cell : ResolvedCell
    simulated : SimulatedCell
        The touches and the capture in memory (``touch.touched_base``, ``capture.cloud_camera``), metres.
    """

    folder: Path
    points: Path
    cloud: Path
    joints: Path
    truth: Path
    base_from_camera_true: np.ndarray
    vertices_camera_true: np.ndarray
    capture_joints_rad: np.ndarray
    config: TwinConfig
    cell: ResolvedCell
    simulated: SimulatedCell


def _truth(config: TwinConfig, cell: ResolvedCell, sim_cell: SimulatedCell) -> dict:
    m = sim_cell.base_from_camera_true.copy()
    m[:3, 3] *= 1e3
    return {
        "camera": cell.camera.name, "robot": cell.robot.name, "seed": config.seed, "noise": config.noise,
        "base_from_camera": m.tolist(), "base_from_camera_units": "translation in mm; camera optical frame (x right, y down, z forward) -> base",
        "vertices_camera_m": sim_cell.vertices_camera_true.tolist(), "capture_joints_rad": sim_cell.capture_joints_rad.tolist(),
        "capture_joints_convention": "URDF joint angles, radians",
        "files": {"points.txt": "touched vertices, base frame, mm, touch order", "cloud.ply": "the capture, camera optical frame, metres",
                  "joints.txt": "capture pose, URDF joint angles, degrees"},
    }


def _joints_text(cell: ResolvedCell, q_rad: np.ndarray) -> str:
    lines = [f"# capture pose of {cell.robot.name}: URDF joint angles joint_1 .. joint_6, degrees", "# joints: urdf, deg"]
    if cell.robot.name == "lrmate200id":
        from robots import fanuc_from_urdf_joints

        fanuc = np.degrees(fanuc_from_urdf_joints(q_rad))
        lines.append("# FANUC controller J1-J6, degrees (J3 = joint_3 - J2): " + " ".join(f"{v:.9f}" for v in fanuc))
    lines.append(" ".join(f"{v:.12f}" for v in np.degrees(q_rad)))
    return "\n".join(lines) + "\n"


def write_cell_files(config: TwinConfig, folder: str | Path, *, progress=None) -> CellFiles:
    """Simulate ``config``'s cell (touches and capture, no calibration) and write what it hands over, with the truth.

    Parameters
    ----------
    config : TwinConfig
        The cell, its error sources and the seed (``TwinConfig(seed=3, camera="kinect360")``).
    folder : str or Path
        Where to write; created if missing. It must not hold any of ``CELL_FILE_NAMES`` already.
    progress : callable, optional
        Called with a short message at each step.

    Returns
    -------
    CellFiles

    Raises
    ------
    FileExistsError
        The folder already holds one of the files (nothing is written).
    """
    folder = Path(folder)
    clash = [n for n in CELL_FILE_NAMES if (folder / n).exists()]
    if clash:
        raise FileExistsError(f"{folder} already holds {', '.join(clash)}; write the cell's files into a new folder")
    cell, sim_cell = simulate_cell(config, progress=progress)
    folder.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".cubecal-partial-", dir=folder))
    try:
        calib.write_points(staging / "points.txt", sim_cell.touch.touched_base, comment=f"cubecal twin cell, camera {cell.camera.name}, seed {config.seed}")
        calib.write_cloud(staging / "cloud.ply", sim_cell.capture.cloud_camera)
        calib.write_text(staging / "joints.txt", _joints_text(cell, sim_cell.capture_joints_rad))
        calib.write_json(staging / "truth.json", _truth(config, cell, sim_cell))
        for name in CELL_FILE_NAMES:
            calib.replace_output(staging / name, folder / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return CellFiles(folder, folder / "points.txt", folder / "cloud.ply", folder / "joints.txt", folder / "truth.json",
                     sim_cell.base_from_camera_true, sim_cell.vertices_camera_true, sim_cell.capture_joints_rad, config, cell, sim_cell)
