"""The URDF of a robot: the LR Mate's is a file of this package (no pinocchio needed), a zoo arm's is generated.

Above both :mod:`robots._descriptions` (the packaged files) and :mod:`robots._robot` (which generates a zoo arm's),
so that neither imports the other.
"""

from __future__ import annotations

from pathlib import Path

from robots._descriptions import PACKAGE_DIR, PACKAGED_URDFS

__all__ = ["robot_urdf_path"]


def robot_urdf_path(name: str) -> Path:
    """The URDF of robot ``name`` (one of :func:`robots.available_robots`).

    Parameters
    ----------
    name : str
        The LR Mate (``lrmate200id``, a file of this package, found without pinocchio) or a zoo arm (its
        generated URDF, which needs pinocchio and example-robot-data).

    Returns
    -------
    pathlib.Path
        The URDF file.

    Raises
    ------
    ValueError
        An unknown robot.
    ImportError
        A zoo arm without the twin's dependencies installed.
    """
    if name in PACKAGED_URDFS:
        return PACKAGE_DIR / PACKAGED_URDFS[name]
    from robots._robot import load_robot

    return load_robot(name).urdf_path
