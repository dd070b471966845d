"""cubecal's digital twin: a pybullet world with the arm, the forearm camera and the target, driving the calibrator.

Heavy imports (pybullet, Open3D) happen when a function needs them, so that
``cubecal calibrate`` stays light.
"""

__all__ = ["TwinConfig", "run_twin", "TargetPlacement", "PROFILES", "get_profile"]


def __getattr__(name: str):
    if name in ("TwinConfig", "run_twin"):
        from .twin import run

        return getattr(run, name)
    if name == "TargetPlacement":
        from .cell.scene import TargetPlacement

        return TargetPlacement
    if name in ("PROFILES", "get_profile"):
        from .sensors import camera

        return getattr(camera, name)
    raise AttributeError(name)
