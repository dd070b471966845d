"""Exports of a calibration for ROS 2 (tf2 JSON, the static publisher), easy_handeye (YAML) and URDF, and their readers.

Each writes ``base_from_camera`` (a fixed camera) or ``mount_from_camera`` (a camera on the arm, parent the mount link).
Each format has one builder and one writer that take the kind and the frames (``export_json_dict`` /
``write_export_json``, ``export_yaml_text`` / ``write_export_yaml``, ``export_urdf_text`` / ``write_export_urdf``); the
base- and mount-parented names are made from them, with the kind fixed (``_api.kind_functions``), and every docstring's
parameter entries come from one text per parameter.
"""

from ._common import BASE_FROM_CAMERA, EXPORT_KINDS, MOUNT_FROM_CAMERA
from ._ros2 import (
    export_json_dict, write_export_json, static_transform_publisher_command, transform_json_dict, write_transform_json, mount_transform_json_dict, write_mount_transform_json,
    read_transform_json,
)
from ._easy_handeye import export_yaml_text, write_export_yaml, easy_handeye_yaml, write_easy_handeye_yaml, mount_easy_handeye_yaml, write_mount_easy_handeye_yaml, read_easy_handeye_yaml
from ._urdf import export_urdf_text, write_export_urdf, urdf_origin_snippet, write_urdf_snippet, mount_urdf_joint_snippet, write_mount_urdf_snippet, replace_urdf_joint

__all__ = [
    "BASE_FROM_CAMERA", "MOUNT_FROM_CAMERA", "EXPORT_KINDS", "export_json_dict", "write_export_json", "export_yaml_text", "write_export_yaml",
    "export_urdf_text", "write_export_urdf",
    "static_transform_publisher_command", "transform_json_dict", "write_transform_json", "mount_transform_json_dict", "write_mount_transform_json", "read_transform_json", "easy_handeye_yaml", "write_easy_handeye_yaml",
    "mount_easy_handeye_yaml", "write_mount_easy_handeye_yaml", "read_easy_handeye_yaml", "urdf_origin_snippet", "write_urdf_snippet", "mount_urdf_joint_snippet", "write_mount_urdf_snippet", "replace_urdf_joint",
]
