"""A pytest plugin for testing calibration code against the twin: the fixture ``twin_cell``.

Installed with cubecal, it is loaded by pytest (entry point ``pytest11``), so a test only names it::

    def test_my_calibrator_finds_the_camera(twin_cell):
        cell = twin_cell(seed=3, camera="zivid-one-plus-m")   # any TwinConfig field
        base_from_camera = my_calibrate(cell.points, cell.cloud, cell.joints)
        assert np.allclose(base_from_camera[:3, 3], cell.base_from_camera_true[:3, 3], atol=2e-3)

``twin_cell(**fields)`` runs :func:`sim.write_cell_files` for ``TwinConfig(**fields)`` into a fresh temporary
folder and returns its :class:`sim.CellFiles`: the paths of ``points.txt``, ``cloud.ply``, ``joints.txt`` and
``truth.json``, and the truth as arrays (metres). The same fields give the same files. Nothing of the twin
is imported until the fixture is used, so the plugin costs nothing where it is not.
"""

from __future__ import annotations

import pytest

__all__ = ["twin_cell"]


@pytest.fixture
def twin_cell(tmp_path_factory):
    """A factory of simulated cells: ``twin_cell(**TwinConfig fields) -> sim.CellFiles`` in a new temporary folder."""

    def make(**fields):
        from .twin.handover import write_cell_files
        from .twin.run import TwinConfig

        return write_cell_files(TwinConfig(**fields), tmp_path_factory.mktemp("twin-cell"))

    return make
