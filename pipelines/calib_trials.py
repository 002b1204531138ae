"""The synthetic data sets of `graspdemo calib-bench`: workspace points, a camera, noise, outliers.

A trial is a dict holding the ground truth (T_cam_base, the robot-frame points, their true
camera-frame images, 200 held-out pairs) and the perturbed measurements the estimators see
(points_cam, pixels). The geometry and noise model are described in pipelines/calib_bench.py.
"""

from __future__ import annotations

import numpy as np

from app.spatial import invert_transform

RADIUS_M = (0.2, 1.5)  # workspace points' distance from the robot base
CAMERA_DISTANCE_M = 3.0  # camera centre to the robot base
CAMERA_ELEVATION_DEG = (20.0, 70.0)
TARGET_JITTER_M = 0.3  # the camera looks at the base, offset uniformly within +-this per axis
MIN_DEPTH_M = 0.1  # a workspace point nearer the camera than this breaks the set-up
N_HELDOUT = 200
K_BENCH = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
OUTLIER_FRACTION = 0.10
OUTLIER_MM = 50.0


def workspace_points(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) robot-frame points [m]: upper-hemisphere directions, radius uniform in RADIUS_M."""
    z = rng.uniform(0.0, 1.0, n)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    s = np.sqrt(1.0 - z**2)
    r = rng.uniform(*RADIUS_M, n)
    return r[:, None] * np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


def random_camera(rng: np.random.Generator) -> np.ndarray:
    """A T_cam_base (4, 4) for a camera looking at the workspace (OpenCV axes: z forward)."""
    az = rng.uniform(0.0, 2.0 * np.pi)
    el = np.radians(rng.uniform(*CAMERA_ELEVATION_DEG))
    centre = CAMERA_DISTANCE_M * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    target = rng.uniform(-TARGET_JITTER_M, TARGET_JITTER_M, 3)
    z_axis = (target - centre) / np.linalg.norm(target - centre)
    x_axis = np.cross(z_axis, [0.0, 0.0, 1.0])
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    roll = rng.uniform(-np.pi, np.pi)
    c, s = np.cos(roll), np.sin(roll)
    x_axis, y_axis = c * x_axis + s * y_axis, -s * x_axis + c * y_axis
    T_base_cam = np.eye(4)
    T_base_cam[:3, :3] = np.column_stack([x_axis, y_axis, z_axis])
    T_base_cam[:3, 3] = centre
    return invert_transform(T_base_cam)


def make_trial(rng: np.random.Generator, n: int, sigma_mm: float) -> dict:
    """One synthetic data set without outliers: truth, noisy camera points, pixels, held-out points."""
    T_cam_base = random_camera(rng)
    base = workspace_points(rng, n)
    cam_true = base @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
    if cam_true[:, 2].min() <= MIN_DEPTH_M:
        raise RuntimeError("benchmark geometry put a point behind the camera")
    sigma = sigma_mm / 1000.0
    cam_noise = rng.normal(0.0, sigma, cam_true.shape)
    # Pixel noise in units of the lateral-equivalent sigma (fx * sigma / z) per axis.
    px_noise = rng.normal(size=(n, 2))
    held_base = workspace_points(rng, N_HELDOUT)
    trial = {
        "T_cam_base": T_cam_base,
        "points_base": base,
        "cam_true": cam_true,
        "cam_noise": cam_noise,
        "px_noise": px_noise,
        "sigma": sigma,
        "is_outlier": np.zeros(n, bool),
        "held_base": held_base,
        "held_cam": held_base @ T_cam_base[:3, :3].T + T_cam_base[:3, 3],
    }
    return _measurements(trial, np.zeros((n, 3)))


def _measurements(trial: dict, shift: np.ndarray) -> dict:
    """Fill in points_cam and pixels for camera points displaced by ``shift`` (N, 3) [m]."""
    moved = trial["cam_true"] + shift
    h = moved @ K_BENCH.T
    sigma_px = K_BENCH[0, 0] * trial["sigma"] / moved[:, 2]
    trial["points_cam"] = moved + trial["cam_noise"]
    trial["pixels"] = h[:, :2] / h[:, 2:3] + trial["px_noise"] * sigma_px[:, None]
    return trial


def with_outliers(trial: dict, rng: np.random.Generator) -> dict:
    """The same trial with max(1, round(10 % of N)) camera points moved OUTLIER_MM in random directions."""
    n = trial["points_base"].shape[0]
    k = max(1, round(OUTLIER_FRACTION * n))
    idx = rng.choice(n, size=k, replace=False)
    d = rng.normal(size=(k, 3))
    shift = np.zeros((n, 3))
    shift[idx] = OUTLIER_MM / 1000.0 * d / np.linalg.norm(d, axis=1, keepdims=True)
    out = dict(trial)
    out["is_outlier"] = np.zeros(n, bool)
    out["is_outlier"][idx] = True
    return _measurements(out, shift)
