"""The calibration target: its description (cubes, faces, vertices) and generated designs of 2 to 5 cubes.

Target frame: the piece's own, metres. Imports nothing of calib but its errors and geometry.

`check_vertex_ids` checks vertex numbers against a target.
"""

from ._target import Cube, Target, load_target, default_target_path, check_vertex_ids
from ._design import ARRANGEMENTS, arrangement_cubes, design_from_cubes, design_target
from ._design_checks import design_checks, faces_visible, design_summary, symmetries

__all__ = [
    "Cube", "Target", "load_target", "default_target_path", "check_vertex_ids", "ARRANGEMENTS", "arrangement_cubes", "design_from_cubes",
    "design_target", "design_checks", "faces_visible", "design_summary", "symmetries",
]
