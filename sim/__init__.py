"""cubecal's digital twin: a pybullet world with the arm, the forearm camera and the target, driving the calibrator.

The folders, from the bottom up:

- ``sim.cell``: the pybullet world (``Scene``, ``TargetPlacement``), the target's mesh, the touching program and
  the robot's error model (``RobotErrorModel``);
- ``sim.sensors``: the camera profiles (``PROFILES``, ``CameraProfile``), the structured-light sensor model, the
  ray caster and KinectFusion; it knows nothing of the cell, nor the cell of it;
- ``sim.twin``: one run (``run_twin(TwinConfig(...))``) composing the two: the views and default cells
  (``resolve_cell``), the sets of capture and unseen poses (``capture_pose_set``, ``unseen_pose_set``), the
  capture (``ScanOptions``), the metrics, the Rerun recording and the example set;
- ``sim.studies``, ``sim.sweeps``: the paper's studies, the error budget and the accuracy sweeps;
- ``sim.cli``: the ``cubecal`` command.

Heavy imports (pybullet, Open3D) happen when a name is first used, so that ``import sim`` and
``cubecal calibrate`` stay light. Frames: the world is the robot's URDF root link; ``base`` the robot's base;
camera optical frames are x right, y down, z forward. Units: SI inside, units stated in names elsewhere.
"""

_EXPORTS = {
    "TwinConfig": "twin.run", "TwinResult": "twin.run", "run_twin": "twin.run", "sensor_model": "twin.run",
    "SimulatedCell": "twin.run", "simulate_cell": "twin.run", "CellFiles": "twin.handover", "write_cell_files": "twin.handover",
    "ResolvedCell": "twin.views", "resolve_cell": "twin.views", "View": "twin.views", "RobotDefaults": "twin.views",
    "robot_defaults": "twin.views",
    "capture_pose_set": "twin.poses", "unseen_pose_set": "twin.poses",
    "ScanOptions": "twin.capture", "Capture": "twin.capture", "capture": "twin.capture",
    "calibration_errors": "twin.metrics", "mapping_errors": "twin.metrics", "work_volume_base": "twin.metrics",
    "write_examples": "twin.examples",
    "Scene": "cell.scene", "TargetPlacement": "cell.scene",
    "RobotErrorModel": "cell.robot_errors",
    "CameraProfile": "sensors.camera", "CameraIntrinsics": "sensors.camera", "PROFILES": "sensors.camera", "get_profile": "sensors.camera",
    "StructuredLightModel": "sensors.structured_light",
    "SweepSpec": "sweeps.sweep", "run_sweep": "sweeps.sweep", "summarise": "sweeps.sweep", "check_levels": "sweeps.sweep",
    "camera_repeatability": "studies.paper", "robot_repeatability": "studies.paper", "calibration_error": "studies.paper",
    "compare_cameras": "studies.compare", "error_budget": "studies.budget",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'sim' has no attribute {name!r}")
    from importlib import import_module

    value = getattr(import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
