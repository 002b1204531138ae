"""Calibration files for tests, fitted without the simulator: exact pairs of robot points and the
same points in a camera at a chosen pose, fitted by umeyama and written by app.calibration."""

from pathlib import Path

import numpy as np

from app.calibration import PairSet, estimate_umeyama, write_calibration
from app.sim import pinhole
from app.sim.config import CameraConfig

CAMERA = CameraConfig()
# A 3 x 3 x 2 grid of robot points around the default cell's pick point (1.0, 0.0, 0.8) [m].
GRID = np.array([[1.0 + dx, dy, 0.85 + dz] for dx in (-0.15, 0.0, 0.15) for dy in (-0.15, 0.0, 0.15)
                 for dz in (0.0, 0.2)])


def write_cell_calibration(path, eye=CAMERA.eye_m, target=CAMERA.target_m, points=GRID, scale: float = 1.0) -> Path:
    """A calibration of a camera at ``eye`` looking at ``target`` [m] (default: the cell camera's
    pose), fitted to ``points`` [m] and their exact camera coordinates, both multiplied by
    ``scale`` (1000: a pair file in millimetres)."""
    T_base_cam = pinhole.look_at(eye, target, CAMERA.up)
    points = np.asarray(points, dtype=float)
    cam = pinhole.transform_points(np.linalg.inv(T_base_cam), points)
    pairs = PairSet(points * scale, cam * scale, None, "test pairs")
    return write_calibration(path, estimate_umeyama(pairs.points_base, pairs.points_cam), pairs)
