"""The simulator layer: the only code that talks to PyBullet, always through a client id.

Public surface::

    World(CellConfig, rng)         the cell, a context manager: arm, gripper, conveyor, bins, camera
    CellConfig, BeltConfig, CameraConfig, BinLayout, ArmConfig, GripperConfig, SphereToolConfig,
    RobotConfig (model "irb4600" or "kuka_iiwa"), ROBOT_MODELS, robot_profile(model)
    CameraFrame                    rgb, depth_m, segmentation, K, T_base_cam (OpenCV axes)
    MoveResult, GripResult         what arm and gripper motions return; top_down_pose(point, yaw)
    OBJECT_CLASSES, SpawnSchedule, SpawnedObject
    BulletClient                   the raw connection (DIRECT mode, client id on every call)

Pure math with no PyBullet import: app.sim.pinhole (camera model), app.sim.trajectory (time
parametrisation), app.sim.sphere_fit (calibration-sphere detection), app.sim.icosphere.
"""

from importlib import import_module

from app.sim.client import BulletClient

# Name -> module; imported on first use so `from app.sim import BulletClient` stays light
# (the arm pulls in the numba-compiled IK).
_LAZY = {
    "Arm": "arm", "MoveResult": "arm", "top_down_pose": "arm", "CameraFrame": "camera", "RGBDCamera": "camera",
    "ArmConfig": "config", "BeltConfig": "config", "BinLayout": "config", "CameraConfig": "config",
    "CellConfig": "config", "GripperConfig": "config", "SphereToolConfig": "config", "RobotConfig": "config",
    "ROBOT_MODELS": "config", "RobotProfile": "config", "robot_profile": "config",
    "Gripper": "gripper", "GripResult": "gripper", "OBJECT_CLASSES": "objects", "ObjectClass": "objects",
    "SpawnedObject": "objects", "SpawnEvent": "objects", "SpawnSchedule": "objects", "World": "world",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(f"app.sim.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'app.sim' has no attribute {name!r}")


__all__ = ["BulletClient", *_LAZY]
