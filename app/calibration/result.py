"""Result records returned by the estimators (frozen; arrays are made read-only)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# |R^T R - I| below which an estimate counts as a rigid transform (regression results need not be).
RIGID_ATOL = 1e-9


def _frozen(arr) -> np.ndarray:
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out


def point_residuals_mm(T_cam_base: np.ndarray, points_base: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    """Distances [mm] between mapped robot points and measured camera points, shape (N,)."""
    mapped = points_base @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
    return 1000.0 * np.linalg.norm(mapped - points_cam, axis=1)


@dataclass(frozen=True)
class DLTResult:
    """Camera model from the Direct Linear Transform (paper eqs. 4-13).

    K (3, 3) intrinsics [px], K[2, 2] = 1; R (3, 3) and t (3,) [m] map robot-base points into the
    camera frame (OpenCV axes: x right, y down, z forward); P (3, 4) = K [R | t];
    camera_center_base (3,) [m] is X_o of eq. 12; reprojection_error_px (N,) per point;
    residuals_mm (N,) distance of each mapped point from the viewing ray of its pixel.
    """

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    P: np.ndarray
    camera_center_base: np.ndarray
    reprojection_error_px: np.ndarray
    residuals_mm: np.ndarray

    def __post_init__(self) -> None:
        for name in ("K", "R", "t", "P", "camera_center_base", "reprojection_error_px", "residuals_mm"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    @property
    def T_cam_base(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = self.t
        return T

    @property
    def T_base_cam(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.R.T
        T[:3, 3] = self.camera_center_base
        return T

    @property
    def rms_reprojection_px(self) -> float:
        return float(np.sqrt(np.mean(self.reprojection_error_px**2)))


@dataclass(frozen=True)
class Calibration:
    """An extrinsic calibration: the camera <- robot transform and how well it fits its points.

    T_cam_base (4, 4) maps robot-base points [m] into the camera frame (the paper's aTb);
    T_base_cam (4, 4) is its inverse; residuals_mm (N,) per input pair; inliers (N,) bool marks
    the pairs the fit used (all True except for robust methods); dlt carries the DLT camera model
    when method is "dlt".
    """

    method: str
    T_cam_base: np.ndarray
    T_base_cam: np.ndarray
    residuals_mm: np.ndarray
    inliers: np.ndarray = field(default=None)
    dlt: DLTResult | None = None

    def __post_init__(self) -> None:
        for name in ("T_cam_base", "T_base_cam", "residuals_mm"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        inliers = (
            np.ones(self.residuals_mm.shape, bool) if self.inliers is None else np.array(self.inliers, bool)
        )
        inliers.setflags(write=False)
        object.__setattr__(self, "inliers", inliers)

    @property
    def n_points(self) -> int:
        return int(self.residuals_mm.size)

    @property
    def rms_mm(self) -> float:
        """Root-mean-square residual [mm] over the inliers."""
        return float(np.sqrt(np.mean(self.residuals_mm[self.inliers] ** 2)))

    @property
    def max_mm(self) -> float:
        """Largest residual [mm] over the inliers."""
        return float(self.residuals_mm[self.inliers].max())

    @property
    def rigid(self) -> bool:
        """True when the rotation block is orthonormal with det +1 (within RIGID_ATOL)."""
        R = self.T_cam_base[:3, :3]
        return bool(np.abs(R.T @ R - np.eye(3)).max() < RIGID_ATOL and np.linalg.det(R) > 0)
