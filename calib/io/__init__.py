"""Reading and writing a cell's files: clouds, points files, matrix files, and the output folder's manifest.

Units are converted here, at the edge: every reader returns metres (or says which unit the file holds), every
writer states its unit in a header line. Every write is atomic (:func:`atomic_write`) and recorded in its
folder's manifest; no file cubecal did not write is replaced.

:func:`load_cloud` is the one reading function for clouds (:class:`LoadedCloud`, metres, its unit decided);
:func:`read_cloud_file` is its first step (:class:`CloudData`, the file's numbers as stored), which ``cubecal transform``
also uses to keep a file's unit and colours.
"""

from ._text import LENGTH_UNITS, numbered_lines, write_text, write_json
from ._manifest import (
    MANIFEST_NAME, atomic_write, output_folder, check_output_folder, check_output_file, output_scope, append_output, replace_output,
    recording_into, manifest_entries, file_owner,
)
from ._points import POINTS_FILE_MAX_BYTES, DUPLICATE_POINT_TOL_M, PointsLayout, PointsTable, load_points_table, read_points, write_points
from ._clouds import read_cloud, write_cloud, MAX_CLOUD_POINTS, CloudData, read_cloud_file, detect_cloud_units, depth_scale_hint
from ._loaded import LoadedCloud, TouchedPoints, MIN_CLOUD_POINTS, MAX_SHARE_BEHIND_CAMERA, load_cloud, load_touched
from ._matrices import (
    MATRIX_KINDS, MatrixKind, MatrixFile, write_matrix, read_matrix, load_matrix, check_matrix_kind, written_by, PYTHON_PROGRAM,
    frames_line, kind_refusal, plausibility_warnings,
)

__all__ = [
    "LENGTH_UNITS", "write_text", "write_json", "numbered_lines", "MANIFEST_NAME", "atomic_write", "output_folder", "check_output_folder", "check_output_file",
    "output_scope", "append_output", "replace_output", "recording_into", "manifest_entries", "file_owner", "POINTS_FILE_MAX_BYTES", "DUPLICATE_POINT_TOL_M",
    "PointsLayout", "PointsTable", "load_points_table", "read_points", "write_points", "read_cloud", "write_cloud", "MAX_CLOUD_POINTS",
    "CloudData", "read_cloud_file", "detect_cloud_units", "depth_scale_hint", "LoadedCloud", "TouchedPoints", "MIN_CLOUD_POINTS", "MAX_SHARE_BEHIND_CAMERA",
    "load_cloud", "load_touched", "MATRIX_KINDS", "MatrixKind", "MatrixFile", "write_matrix", "read_matrix", "load_matrix",
    "check_matrix_kind", "written_by", "PYTHON_PROGRAM", "frames_line", "kind_refusal", "plausibility_warnings",
]
