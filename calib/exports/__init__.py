"""Exports of a calibration for ROS 2 (tf2 JSON, the static publisher), easy_handeye (YAML) and URDF, and their readers.

Each writes ``base_from_camera`` (a fixed camera) or ``mount_from_camera`` (a camera on the arm, parent the mount link).
"""

from ._ros2 import (
    static_transform_publisher_command, transform_json_dict, write_transform_json, mount_transform_json_dict, write_mount_transform_json,
    read_transform_json,
)
from ._easy_handeye import easy_handeye_yaml, write_easy_handeye_yaml, mount_easy_handeye_yaml, write_mount_easy_handeye_yaml, read_easy_handeye_yaml
from ._urdf import urdf_origin_snippet, write_urdf_snippet, mount_urdf_joint_snippet, write_mount_urdf_snippet, replace_urdf_joint

__all__ = [
    "static_transform_publisher_command", "transform_json_dict", "write_transform_json", "mount_transform_json_dict", "write_mount_transform_json", "read_transform_json", "easy_handeye_yaml", "write_easy_handeye_yaml",
    "mount_easy_handeye_yaml", "write_mount_easy_handeye_yaml", "read_easy_handeye_yaml", "urdf_origin_snippet", "write_urdf_snippet", "mount_urdf_joint_snippet", "write_mount_urdf_snippet", "replace_urdf_joint",
]
